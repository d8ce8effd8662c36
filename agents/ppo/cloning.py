"""Behaviour cloning of the scripted policy, and the cloning term kept during PPO (``coopfdi_task_clone``)."""

from __future__ import annotations

import time

import numpy as np
import torch

from agents.scripted import ScriptedPolicy
from coopfdi_env.task import make_task_parallel_env

from .config import training_seed
from .vec import FrameStack, scale_obs

__all__ = ["collect", "demo_tensors", "cloning_loss", "BCAnchoredAdam", "fit", "warm_start"]


def collect(env, model, seeds, gamma: float, learner: bool, low, high, frame_stack: int = 1):
    """Episodes on ``seeds`` labelled by the scripted policy: (policy input, scripted action, return).

    The policy input is the scaled observation, or the last ``frame_stack`` of them
    (:class:`FrameStack`).

    ``learner=False``: the scripted policy drives. ``learner=True`` (DAgger): the model's
    deterministic policy drives and a scripted policy rides along, its state following the
    observations the learner produces, to say what it would have done. Only its probe decision
    is kept as a label there (the wheel labels are NaN: no label): the probe rule depends on the
    last three steps' readings alone, which the stacked input shows, so its label is right in
    any state; the wheel commands come from the meeting state machine, whose state drifts from
    what the learner actually does (why the wheel labels are left out: docs/rl_baseline.md).
    """
    agents = list(env.possible_agents)
    xs, ys, gs = [], [], []
    frames = FrameStack(frame_stack, len(agents), len(low))
    for episode_seed in seeds:
        expert = ScriptedPolicy(len(agents), seed=episode_seed)
        obs, _ = env.reset(seed=episode_seed)
        frames.reset()
        ep_x, ep_y, ep_r = [], [], []
        while env.agents:
            label = expert(obs)
            x = frames.push(scale_obs(np.stack([obs[a] for a in agents]), low, high))
            ep_x.append(x)
            y = np.stack([label[a] for a in agents])
            if learner:
                y[:, :2] = np.nan
                with torch.no_grad():
                    act, _ = model.predict(x, deterministic=True)
                act = {a: np.clip(act[k], -1.0, 1.0).astype(np.float32) for k, a in enumerate(agents)}
            else:
                act = label
            ep_y.append(y)
            obs, rew, *_ = env.step(act)
            ep_r.append([rew[a] for a in agents])
        r = np.array(ep_r)
        g = np.zeros_like(r)
        acc = np.zeros(len(agents))
        for t in range(len(r) - 1, -1, -1):
            acc = r[t] + gamma * acc
            g[t] = acc
        xs.append(np.concatenate(ep_x))
        ys.append(np.concatenate(ep_y).astype(np.float32))
        gs.append(g.reshape(-1).astype(np.float32))
    return xs, ys, gs


def demo_tensors(xs, ys, probe_weight: float):
    """The demonstrations as tensors: inputs, scripted actions, and the per-component loss weights.

    Probe requests are rare (a few steps an episode): they weigh ``probe_weight`` times more in
    the probe component, or the fitted mean never crosses 0. A NaN label (none) weighs 0.
    """
    x, y = torch.as_tensor(np.concatenate(xs)), torch.as_tensor(np.concatenate(ys))
    w = torch.ones_like(y)
    w[:, 2] = torch.where(y[:, 2] > 0, float(probe_weight), 1.0)
    missing = torch.isnan(y)
    w[missing], y[missing] = 0.0, 0.0
    return x, y, w


def cloning_loss(policy, x, y, w):
    """The weighted MSE of the policy's action means to the demonstrated actions (a tensor)."""
    return torch.mean(w * (policy.get_distribution(x).distribution.mean - y) ** 2)


class BCAnchoredAdam(torch.optim.Adam):
    """The policy's Adam, with a behaviour-cloning term added to every PPO gradient step.

    Keeps what the cloning gave while PPO fine-tunes (why: docs/rl_baseline.md): as in DAPG
    (Rajeswaran et al., 2018), each optimiser step also descends ``coef``
    times the cloning loss (the warm start's weighted MSE) on a fresh minibatch of ``batch_size``
    demonstrations (``demos``: :func:`demo_tensors`), drawn from a generator seeded by ``seed``.
    SB3's PPO computes, clips and applies its own gradient as usual; this step adds the cloning
    gradient just before Adam's update. A saved model holds only the optimiser's state, so it
    loads as plain PPO. ``BCAnchoredAdam.for_policy`` builds one with the policy's own settings.
    """

    def __init__(self, params, *, policy, demos, coef: float, batch_size: int, seed: int, **adam_kwargs):
        super().__init__(params, **adam_kwargs)
        self.bc_policy, self.bc_demos = policy, demos
        self.bc_coef, self.bc_batch_size = float(coef), int(batch_size)
        self.bc_generator = torch.Generator().manual_seed(int(seed))

    @classmethod
    def for_policy(cls, policy, demos, coef: float, batch_size: int, seed: int) -> BCAnchoredAdam:
        """Replaces nothing itself: assign the result to ``policy.optimizer``."""
        lr = policy.optimizer.param_groups[0]["lr"]
        return cls(
            policy.parameters(),
            policy=policy,
            demos=demos,
            coef=coef,
            batch_size=batch_size,
            seed=seed,
            lr=lr,
            **policy.optimizer_kwargs,
        )

    def step(self, closure=None):
        x, y, w = self.bc_demos
        idx = torch.randint(len(x), (self.bc_batch_size,), generator=self.bc_generator)
        with torch.enable_grad():
            (self.bc_coef * cloning_loss(self.bc_policy, x[idx], y[idx], w[idx])).backward()
        return super().step(closure)


def fit(
    model, xs, ys, gs, epochs: int, batch_size: int, learning_rate: float, probe_weight: float, seed: int
) -> tuple[float, float]:
    """Adam on the actor's mean (weighted MSE to the labels) and the critic (MSE to the returns)."""
    x, y, w = demo_tensors(xs, ys, probe_weight)
    g = torch.as_tensor(np.concatenate(gs))
    pol = model.policy
    params = [p for name, p in pol.named_parameters() if name != "log_std"]
    opt = torch.optim.Adam(params, lr=float(learning_rate))
    gen = torch.Generator().manual_seed(int(seed))
    n = len(x)
    loss_pi = loss_v = torch.zeros(())
    for _ in range(int(epochs)):
        order = torch.randperm(n, generator=gen)
        for b in range(0, n, int(batch_size)):
            idx = order[b : b + int(batch_size)]
            values = pol.predict_values(x[idx]).squeeze(-1)
            loss_pi = cloning_loss(pol, x[idx], y[idx], w[idx])
            loss_v = torch.mean((values - g[idx]) ** 2)
            opt.zero_grad()
            (loss_pi + 0.5 * loss_v).backward()
            opt.step()
    return float(loss_pi.detach()), float(loss_v.detach())


def warm_start(
    model,
    env_kwargs: dict,
    seed: int,
    episodes: int,
    epochs: int,
    batch_size: int = 1024,
    learning_rate: float = 1e-3,
    probe_weight: float = 10.0,
    dagger_rounds: int = 0,
    dagger_episodes: int = 50,
    frame_stack: int = 1,
) -> tuple[dict, tuple]:
    """Fit the policy's action means to the scripted policy's actions, and its values to returns.

    ``episodes`` scripted team episodes on training-range seeds give (observation, action,
    discounted return) per robot-step; ``epochs`` passes of Adam fit the actor's mean (MSE to the
    action; the steps where it asks for a probe weigh ``probe_weight`` times more in the probe
    component) and the critic (MSE to the return). Then ``dagger_rounds`` rounds of DAgger: the
    fitted policy drives ``dagger_episodes`` episodes, the scripted policy riding along labels
    their probe decisions (see :func:`collect`), the data are pooled and fitted again
    (``epochs // 2`` passes), which teaches the policy when to probe in the states its own
    mistakes lead to. The log-std is left alone, so PPO still
    explores. ``frame_stack``: the policy's input is the last that many observations, as in
    training. Returns figures for the config (samples, final losses, seconds) and the
    demonstrations (:func:`demo_tensors`), for the cloning term during PPO.
    """
    start = time.perf_counter()
    env = make_task_parallel_env(**env_kwargs)
    space = env.observation_space(env.possible_agents[0])
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    gamma = float(model.gamma)
    base = training_seed(seed) + 500_000
    xs, ys, gs = collect(env, model, [base + k for k in range(int(episodes))], gamma, False, low, high, frame_stack)
    settings = dict(
        batch_size=int(batch_size), learning_rate=float(learning_rate), probe_weight=float(probe_weight), seed=int(seed)
    )
    loss_pi, loss_v = fit(model, xs, ys, gs, int(epochs), **settings)
    for r in range(int(dagger_rounds)):
        first = base + int(episodes) + r * int(dagger_episodes)
        more = collect(
            env, model, [first + k for k in range(int(dagger_episodes))], gamma, True, low, high, frame_stack
        )
        for pool, new in zip((xs, ys, gs), more):
            pool.extend(new)
        loss_pi, loss_v = fit(model, xs, ys, gs, max(1, int(epochs) // 2), **settings)
    env.close()
    figures = {
        "samples": int(sum(len(x) for x in xs)),
        "actor_mse": round(loss_pi, 4),
        "value_mse": round(loss_v, 4),
        "dagger_rounds": int(dagger_rounds),
        "seconds": round(time.perf_counter() - start, 1),
    }
    return figures, demo_tensors(xs, ys, probe_weight)
