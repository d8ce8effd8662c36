"""PPO (stable-baselines3) on the active-diagnosis task, one policy shared by the three robots.

In the manner of CleanRL's single-file scripts: :class:`TrainArgs` holds the arguments (one
docstring per field), :func:`train` seeds once, builds the env, trains and saves. The
hyperparameters live in ``agents/hyperparams/ppo.yml`` (rl-baselines3-zoo style); the section
used, with the arguments, is saved as ``config.yml`` beside the model. ``coopfdi train --algo
ppo`` and ``python -m agents.ppo`` are the ways in.

Parameter sharing: every robot of every parallel env is one sub-env of a
:class:`~coopfdi_env.vec.ParallelVecEnv`, so one network drives the three robots from each
robot's own observation. Observations are scaled to [-1, 1] by the observation space's bounds
(:func:`scale_obs`; fixed, so no statistics to save), and the last ``frame_stack`` of them are
stacked (SB3's ``VecFrameStack``; :class:`FrameStack` does the same at evaluation): the scripted
policy's probe rule counts three steps of alarm, which one observation cannot show. Training
episodes are seeded from ``coopfdi_env.task.DRAWN_SEED_LOW`` up, a range disjoint from
evaluation seeds.

Ways to start from the scripted policy, one per YAML section:

* ``coopfdi_task`` (the shipped baseline): **residual** PPO (``residual: {base:
  scripted-huddle}``; ``agents.residual``). The policy's action is added to that scripted
  variant's (``agents.scripted.VARIANTS``), which it also sees; the action mean's last layer
  starts at zero, so training starts exactly at the base behaviour, and for the first
  ``critic_warmup`` robot-steps only the critic learns (:func:`_critic_warmup`), so the first
  actor updates follow a fitted critic. It explores with gSDE (SB3's ``use_sde``), whose noise
  columns ``residual.log_std`` sets per action component. The base's name is saved in the model
  (``residual_base``), for :class:`PPOPolicy`.
* ``coopfdi_task_plain_base``: the same over the plain scripted policy (shipped until 2026-12-13).
* ``coopfdi_task_step_noise``: the same over the plain scripted policy with per-step Gaussian
  noise (``residual.log_std``: one log-std per action component) and rollouts of 256 steps.
* ``coopfdi_task_clone``: behaviour cloning of the scripted policy (:func:`warm_start`), then
  PPO with the cloning loss kept in every gradient step (``warm_start.bc_coef``;
  :func:`_bc_anchored_adam`); the policy acts from observations alone.

A run folder holds ``model.zip`` (the final policy), ``warm_start.zip`` (the policy cloned from
the scripted one before PPO, when the YAML asks for a warm start), ``config.yml``, ``checkpoints/``,
``progress.csv`` (SB3's logger: rollout/ep_rew_mean is the mean return per robot over the last
100 episodes), ``learning_curve.png`` (from that CSV, when matplotlib is installed),
``tensorboard/`` when tensorboard is installed, and ``train.json`` (wall time, steps).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams" / "ppo.yml"
SECTION = "coopfdi_task"
PPO_KEYS = {"policy", "n_steps", "batch_size", "n_epochs", "learning_rate", "gamma", "gae_lambda", "clip_range",
            "ent_coef", "vf_coef", "max_grad_norm", "policy_kwargs", "target_kl", "normalize_advantage",
            "use_sde", "sde_sample_freq"}
CONFIG_KEYS = PPO_KEYS | {"n_envs", "env_kwargs", "warm_start", "frame_stack", "residual"}
RESIDUAL_KEYS = {"base", "log_std", "critic_warmup"}
WARM_START_KEYS = {"episodes", "epochs", "batch_size", "learning_rate", "probe_weight", "dagger_rounds",
                   "dagger_episodes", "bc_coef"}


@dataclass
class TrainArgs:
    """Arguments of one training run."""

    timesteps: int = 1_000_000
    """Robot-steps to train for (each team step is three: one per robot)."""
    seed: int = 0
    """Seeds torch, numpy and the training envs (their episodes: DRAWN_SEED_LOW + 1000 seed + k, then drawn)."""
    out: str = "runs/ppo"
    """The run folder (created; a run there is overwritten)."""
    hyperparams: str = str(HYPERPARAMS)
    """The YAML file of hyperparameters."""
    section: str = SECTION
    """Its section to use."""
    checkpoint_every: int = 200_000
    """Save a checkpoint every this many robot-steps (0: none)."""
    progress_bar: bool = True
    """Show a tqdm progress bar on stderr."""
    n_envs: int | None = None
    """Parallel team envs, overriding the YAML's n_envs."""
    threads: int = 1
    """torch threads (the machine is shared: 1)."""
    run_name: str = field(default="", init=False)
    """Set by train(): env, seed and start time."""


def load_hyperparams(path: str | Path = HYPERPARAMS, section: str = SECTION) -> dict:
    """The section of the YAML file, checked against the keys this script knows."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"hyperparams: expected a YAML file, got {str(path)!r} (not found)")
    data = yaml.safe_load(path.read_text()) or {}
    if section not in data:
        raise ValueError(f"hyperparams: {path} has no section {section!r}; it has {sorted(data)}")
    config = dict(data[section])
    unknown = set(config) - CONFIG_KEYS
    if unknown:
        raise ValueError(f"hyperparams [{section}]: unknown key(s) {sorted(unknown)}; expected some of {sorted(CONFIG_KEYS)}")
    return config


def env_kwargs_from(config: dict) -> dict:
    """``make_task_parallel_env`` keywords from a config's ``env_kwargs`` (rewards as a RewardParams)."""
    from coopfdi_env.task import RewardParams, TaskFaults

    kw = dict(config.get("env_kwargs") or {})
    if "rewards" in kw:
        kw["rewards"] = RewardParams(**(kw["rewards"] or {}))
    if "faults" in kw:
        kw["faults"] = TaskFaults(**(kw["faults"] or {}))
    return kw


# --------------------------------------------------------------------------------------------
# Observation scaling
# --------------------------------------------------------------------------------------------


def scale_obs(obs: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Affine map of the observation space's box onto [-1, 1] (float32)."""
    return ((2.0 * (obs - low) / (high - low)) - 1.0).astype(np.float32)


class FrameStack:
    """The last ``k`` scaled observations of each robot, oldest first, zeros before the episode's first.

    The same layout as SB3's ``VecFrameStack`` over the training VecEnv (which pads with zeros at a
    reset), so a policy trained there sees the same input here: in the warm start's data and at
    evaluation.
    """

    def __init__(self, k: int, n_robots: int, dim: int):
        self.k, self.n, self.dim = int(k), int(n_robots), int(dim)
        self.reset()

    def reset(self) -> None:
        self.frames = np.zeros((self.n, self.k, self.dim), np.float32)

    def push(self, scaled: np.ndarray) -> np.ndarray:
        """Add one (n_robots, dim) observation; the stacked (n_robots, k * dim) input."""
        self.frames[:, :-1] = self.frames[:, 1:]
        self.frames[:, -1] = scaled
        return self.frames.reshape(self.n, -1).copy()


def _vec_scale_class():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class VecScaleObs(VecEnvWrapper):
        """Observations scaled to [-1, 1] by the wrapped VecEnv's observation bounds."""

        def __init__(self, venv):
            from gymnasium import spaces

            space = venv.observation_space
            self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
            super().__init__(venv, observation_space=spaces.Box(-1.0, 1.0, space.shape, np.float32))

        def reset(self):
            return scale_obs(self.venv.reset(), self.low, self.high)

        def step_wait(self):
            obs, rewards, dones, infos = self.venv.step_wait()
            for info in infos:
                if "terminal_observation" in info:
                    info["terminal_observation"] = scale_obs(info["terminal_observation"], self.low, self.high)
            return scale_obs(obs, self.low, self.high), rewards, dones, infos

    return VecScaleObs


def make_vec_env(n_envs: int, seed: int | None, env_kwargs: dict | None = None, frame_stack: int = 1,
                 residual: str | None = None):
    """The training VecEnv: ``n_envs`` task envs, one sub-env per robot, scaled, monitored, and
    the last ``frame_stack`` observations stacked (SB3's ``VecFrameStack``) when that is > 1.
    ``residual`` (a scripted variant's name, ``agents.scripted.VARIANTS``): each task env wrapped
    in ``agents.residual.ScriptedResidual`` over that base."""
    from stable_baselines3.common.vec_env import VecFrameStack, VecMonitor

    from agents.residual import ScriptedResidual
    from coopfdi_env.task import make_task_parallel_env
    from coopfdi_env.vec import ParallelVecEnv

    kw = dict(env_kwargs or {})

    def make():
        env = make_task_parallel_env(**kw)
        return ScriptedResidual(env, residual) if residual else env

    venv = ParallelVecEnv([make for _ in range(int(n_envs))])
    if seed is not None:
        venv.seed(training_seed(seed))
    venv = VecMonitor(_vec_scale_class()(venv))
    return VecFrameStack(venv, int(frame_stack)) if int(frame_stack) > 1 else venv


def training_seed(seed: int) -> int:
    """The first training episode's seed for run seed ``seed``, in the training range."""
    from coopfdi_env.task import DRAWN_SEED_LOW

    return DRAWN_SEED_LOW + 1000 * int(seed)


# --------------------------------------------------------------------------------------------
# Warm start: behaviour cloning of the scripted policy
# --------------------------------------------------------------------------------------------


def _collect(env, model, seeds, gamma: float, learner: bool, low, high, frame_stack: int = 1):
    """Episodes on ``seeds`` labelled by the scripted policy: (policy input, scripted action, return).

    The policy input is the scaled observation, or the last ``frame_stack`` of them
    (:class:`FrameStack`).

    ``learner=False``: the scripted policy drives. ``learner=True`` (DAgger): the model's
    deterministic policy drives and a scripted policy rides along, its state following the
    observations the learner produces, to say what it would have done. Only its probe decision
    is kept as a label there (the wheel labels are NaN: no label): the probe rule depends on the
    last three steps' readings alone, which the stacked input shows, so its label is right in
    any state; the wheel commands come from the meeting state machine, whose state drifts from
    what the learner actually does (measured: DAgger with wheel labels lowered the accuracy).
    """
    import torch

    from agents.scripted import ScriptedPolicy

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


def _demo_tensors(xs, ys, probe_weight: float):
    """The demonstrations as tensors: inputs, scripted actions, and the per-component loss weights.

    Probe requests are rare (a few steps an episode): they weigh ``probe_weight`` times more in
    the probe component, or the fitted mean never crosses 0. A NaN label (none) weighs 0.
    """
    import torch

    x, y = torch.as_tensor(np.concatenate(xs)), torch.as_tensor(np.concatenate(ys))
    w = torch.ones_like(y)
    w[:, 2] = torch.where(y[:, 2] > 0, float(probe_weight), 1.0)
    missing = torch.isnan(y)
    w[missing], y[missing] = 0.0, 0.0
    return x, y, w


def cloning_loss(policy, x, y, w):
    """The weighted MSE of the policy's action means to the demonstrated actions (a tensor)."""
    import torch

    return torch.mean(w * (policy.get_distribution(x).distribution.mean - y) ** 2)


def _bc_anchored_adam(policy, demos, coef: float, batch_size: int, seed: int):
    """The policy's Adam, with a behaviour-cloning term added to every PPO gradient step.

    Fine-tuning the cloned policy by PPO alone loses what the cloning gave (measured: the
    deterministic policy's accuracy and return both fall within 200k steps, the advantages being
    noisy), so, as in DAPG (Rajeswaran et al., 2018), each optimiser step also descends ``coef``
    times the cloning loss (the warm start's weighted MSE) on a fresh minibatch of the
    demonstrations. SB3's PPO computes, clips and applies its own gradient as usual; this step
    adds the cloning gradient just before Adam's update. A saved model holds only the optimiser's
    state, so it loads as plain PPO.
    """
    import torch

    x, y, w = demos
    gen = torch.Generator().manual_seed(int(seed))
    lr = policy.optimizer.param_groups[0]["lr"]

    class BCAnchoredAdam(torch.optim.Adam):
        def step(self, closure=None):
            idx = torch.randint(len(x), (int(batch_size),), generator=gen)
            with torch.enable_grad():
                (float(coef) * cloning_loss(policy, x[idx], y[idx], w[idx])).backward()
            return super().step(closure)

    return BCAnchoredAdam(policy.parameters(), lr=lr, **policy.optimizer_kwargs)


def _fit(model, xs, ys, gs, epochs: int, batch_size: int, learning_rate: float, probe_weight: float,
         seed: int) -> tuple[float, float]:
    """Adam on the actor's mean (weighted MSE to the labels) and the critic (MSE to the returns)."""
    import torch

    x, y, w = _demo_tensors(xs, ys, probe_weight)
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
            idx = order[b:b + int(batch_size)]
            values = pol.predict_values(x[idx]).squeeze(-1)
            loss_pi = cloning_loss(pol, x[idx], y[idx], w[idx])
            loss_v = torch.mean((values - g[idx]) ** 2)
            opt.zero_grad()
            (loss_pi + 0.5 * loss_v).backward()
            opt.step()
    return float(loss_pi.detach()), float(loss_v.detach())


def warm_start(model, env_kwargs: dict, seed: int, episodes: int, epochs: int, batch_size: int = 1024,
               learning_rate: float = 1e-3, probe_weight: float = 10.0, dagger_rounds: int = 0,
               dagger_episodes: int = 50, frame_stack: int = 1) -> tuple[dict, tuple]:
    """Fit the policy's action means to the scripted policy's actions, and its values to returns.

    ``episodes`` scripted team episodes on training-range seeds give (observation, action,
    discounted return) per robot-step; ``epochs`` passes of Adam fit the actor's mean (MSE to the
    action; the steps where it asks for a probe weigh ``probe_weight`` times more in the probe
    component) and the critic (MSE to the return). Then ``dagger_rounds`` rounds of DAgger: the
    fitted policy drives ``dagger_episodes`` episodes, the scripted policy riding along labels
    their probe decisions (see :func:`_collect`), the data are pooled and fitted again
    (``epochs // 2`` passes), which teaches the policy when to probe in the states its own
    mistakes lead to. The log-std is left alone, so PPO still
    explores. ``frame_stack``: the policy's input is the last that many observations, as in
    training. Returns figures for the config (samples, final losses, seconds) and the
    demonstrations (:func:`_demo_tensors`), for the cloning term during PPO.
    """
    from coopfdi_env.task import make_task_parallel_env

    start = time.perf_counter()
    env = make_task_parallel_env(**env_kwargs)
    space = env.observation_space(env.possible_agents[0])
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    gamma = float(model.gamma)
    base = training_seed(seed) + 500_000
    xs, ys, gs = _collect(env, model, [base + k for k in range(int(episodes))], gamma, False, low, high, frame_stack)
    fit = dict(batch_size=int(batch_size), learning_rate=float(learning_rate), probe_weight=float(probe_weight),
               seed=int(seed))
    loss_pi, loss_v = _fit(model, xs, ys, gs, int(epochs), **fit)
    for r in range(int(dagger_rounds)):
        first = base + int(episodes) + r * int(dagger_episodes)
        more = _collect(env, model, [first + k for k in range(int(dagger_episodes))], gamma, True, low, high,
                        frame_stack)
        for pool, new in zip((xs, ys, gs), more):
            pool.extend(new)
        loss_pi, loss_v = _fit(model, xs, ys, gs, max(1, int(epochs) // 2), **fit)
    env.close()
    figures = {"samples": int(sum(len(x) for x in xs)), "actor_mse": round(loss_pi, 4),
               "value_mse": round(loss_v, 4), "dagger_rounds": int(dagger_rounds),
               "seconds": round(time.perf_counter() - start, 1)}
    return figures, _demo_tensors(xs, ys, probe_weight)


# --------------------------------------------------------------------------------------------
# Training
# --------------------------------------------------------------------------------------------


def _residual_config(value, section: str) -> dict | None:
    """The YAML's ``residual`` mapping, checked: ``{base: a scripted variant, log_std: [3 numbers],
    critic_warmup: robot-steps}`` or None."""
    from agents.scripted import VARIANTS

    if value is None:
        return None
    if not isinstance(value, dict) or set(value) - RESIDUAL_KEYS or value.get("base") not in VARIANTS:
        raise ValueError(f"hyperparams [{section}] residual: expected a mapping with base: one of "
                         f"{', '.join(VARIANTS)}, and optionally log_std: [right, left, probe] and "
                         f"critic_warmup: robot-steps, got {value!r}")
    log_std = value.get("log_std")
    if log_std is not None and (not isinstance(log_std, list) or len(log_std) != 3
                                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in log_std)):
        raise ValueError(f"hyperparams [{section}] residual.log_std: expected 3 numbers (per action component), "
                         f"got {log_std!r}")
    warmup = value.get("critic_warmup", 0)
    if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < 0:
        raise ValueError(f"hyperparams [{section}] residual.critic_warmup: expected an int >= 0 (robot-steps), "
                         f"got {warmup!r}")
    return dict(value)


def _actor_parameters(policy) -> list:
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]


def _critic_warmup(steps: int):
    """A callback that freezes the actor for the first ``steps`` robot-steps: PPO's updates then fit
    only the critic, to the returns of the starting policy, so that the first actor updates follow
    advantages from a fitted critic rather than from a random one."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CriticWarmup(BaseCallback):
        def _set(self, trainable: bool) -> None:
            for p in _actor_parameters(self.model.policy):
                p.requires_grad_(trainable)

        def _on_training_start(self) -> None:
            self._set(self.model.num_timesteps >= steps)

        def _on_rollout_end(self) -> None:
            self._set(self.model.num_timesteps >= steps)

        def _on_step(self) -> bool:
            return True

        def _on_training_end(self) -> None:
            self._set(True)

    return CriticWarmup()


def _start_residual(policy, log_std) -> None:
    """A residual policy starts as the scripted one: the action mean's layer zeroed (mean 0 everywhere);
    ``log_std`` per component (exploration: small on the wheels, larger on the probe request).

    With gSDE (``use_sde``) the noise is ``latent(s) @ W``, W drawn per rollout (or every
    ``sde_sample_freq`` steps) with one log-std per entry: ``log_std`` then sets W's columns (needs
    ``policy_kwargs.full_std``, the default), and the action noise's std is exp(log_std) x |latent(s)|."""
    import torch

    with torch.no_grad():
        policy.action_net.weight.zero_()
        policy.action_net.bias.zero_()
        if log_std is not None:
            if policy.log_std.shape[-1] != len(log_std):
                raise ValueError(f"residual.log_std: expected one log-std column per action component "
                                 f"(gSDE needs policy_kwargs.full_std: true), got log-std shape "
                                 f"{tuple(policy.log_std.shape)}")
            policy.log_std.copy_(torch.as_tensor(log_std, dtype=policy.log_std.dtype).expand_as(policy.log_std))


def _progress_callback(total: int):
    from stable_baselines3.common.callbacks import BaseCallback

    class TqdmProgress(BaseCallback):
        """A plain tqdm bar (SB3's own needs rich as well)."""

        def _on_training_start(self) -> None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="step", smoothing=0.05, mininterval=2.0)

        def _on_step(self) -> bool:
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self) -> None:
            self.bar.close()

    return TqdmProgress()


def _FirstSeeds():
    from stable_baselines3.common.callbacks import BaseCallback

    class FirstSeeds(BaseCallback):
        """Records the seeds of the first training episodes (to show they lie in the training range)."""

        seeds: list[int] = []

        def _on_training_start(self) -> None:
            infos = self.training_env.unwrapped.reset_infos
            self.seeds = sorted({int(i["task"]["episode_seed"]) for i in infos if "task" in i})

        def _on_step(self) -> bool:
            return True

    return FirstSeeds()


def _tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def train(args: TrainArgs) -> Path:
    """Train PPO as ``args`` and the YAML say; returns the run folder."""
    import torch
    import yaml
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed

    if isinstance(args.timesteps, bool) or not isinstance(args.timesteps, int) or args.timesteps < 1:
        raise ValueError(f"timesteps: expected an int >= 1, got {args.timesteps!r}")
    if isinstance(args.seed, bool) or not isinstance(args.seed, int) or not 0 <= args.seed < 10**6:
        raise ValueError(f"seed: expected an int in [0, 1000000), got {args.seed!r}")
    config = load_hyperparams(args.hyperparams, args.section)
    n_envs = int(args.n_envs if args.n_envs is not None else config.get("n_envs", 8))
    if n_envs < 1:
        raise ValueError(f"n_envs: expected an int >= 1, got {n_envs!r}")
    frame_stack = config.get("frame_stack", 1)
    if isinstance(frame_stack, bool) or not isinstance(frame_stack, int) or frame_stack < 1:
        raise ValueError(f"hyperparams [{args.section}] frame_stack: expected an int >= 1, got {frame_stack!r}")
    env_kwargs = env_kwargs_from(config)
    warm = dict(config.get("warm_start") or {})
    if set(warm) - WARM_START_KEYS:
        raise ValueError(f"hyperparams [{args.section}] warm_start: unknown key(s) {sorted(set(warm) - WARM_START_KEYS)}; "
                         f"expected some of {sorted(WARM_START_KEYS)}")
    residual = _residual_config(config.get("residual"), args.section)
    if residual and warm.get("episodes"):
        raise ValueError(f"hyperparams [{args.section}]: residual and warm_start.episodes exclude each other "
                         "(a residual policy starts as the scripted one; there is nothing to clone)")
    ppo_kwargs = {k: v for k, v in config.items() if k in PPO_KEYS}
    policy = ppo_kwargs.pop("policy", "MlpPolicy")
    pk = dict(ppo_kwargs.pop("policy_kwargs", {}) or {})
    if isinstance(pk.get("activation_fn"), str):
        pk["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[pk["activation_fn"]]

    # --- seeding: one block ---
    torch.set_num_threads(int(args.threads))
    set_random_seed(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    args.run_name = f"coopfdi_task__ppo__s{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    saved = {"args": dataclasses.asdict(args), "algo": "ppo", "section": args.section, "hyperparams": config,
             "n_envs": n_envs}
    (out / "config.yml").write_text(yaml.safe_dump(saved, sort_keys=False))

    venv = make_vec_env(n_envs, args.seed, env_kwargs, frame_stack, residual=residual and residual["base"])
    formats = ["csv"] + (["tensorboard"] if _tensorboard_available() else [])
    logger = configure(str(out / "tensorboard" / args.run_name) if "tensorboard" in formats else str(out), formats)
    model = PPO(policy, venv, seed=args.seed, device="cpu", verbose=0, policy_kwargs=pk, **ppo_kwargs)
    venv.seed(training_seed(args.seed))  # after PPO(seed=...), which seeds the env with the bare seed
    if residual:
        _start_residual(model.policy, residual.get("log_std"))
        model.residual_base = residual["base"]  # saved in model.zip: PPOPolicy runs the same base
    model.set_logger(logger)
    first_seeds = _FirstSeeds()
    callbacks = [first_seeds]
    if args.checkpoint_every:
        callbacks.append(CheckpointCallback(max(1, args.checkpoint_every // venv.num_envs), str(out / "checkpoints"),
                                            name_prefix="ppo"))
    if args.progress_bar:
        callbacks.append(_progress_callback(args.timesteps))
    if residual and residual.get("critic_warmup"):
        callbacks.append(_critic_warmup(residual["critic_warmup"]))
    start = time.perf_counter()
    warm_figures = None
    if warm.get("episodes"):
        warm_figures, demos = warm_start(model, env_kwargs, args.seed, warm["episodes"], warm.get("epochs", 10),
                                         warm.get("batch_size", 1024), warm.get("learning_rate", 1e-3),
                                         warm.get("probe_weight", 10.0), warm.get("dagger_rounds", 0),
                                         warm.get("dagger_episodes", 50), frame_stack)
        model.save(out / "warm_start.zip")  # the cloned policy before PPO, for comparison
        if warm.get("bc_coef"):
            model.policy.optimizer = _bc_anchored_adam(model.policy, demos, warm["bc_coef"],
                                                       warm.get("batch_size", 1024), args.seed)
    model.learn(total_timesteps=args.timesteps, callback=CallbackList(callbacks))
    wall = time.perf_counter() - start
    model.save(out / "model.zip")
    venv.close()
    csv = out / "progress.csv"
    if not csv.exists():  # with tensorboard on, the csv sits in the run's log folder
        found = sorted((out / "tensorboard").glob("*/progress.csv"))
        if found:
            csv.write_text(found[-1].read_text())
    (out / "train.json").write_text(json.dumps({"run_name": args.run_name, "wall_time_s": round(wall, 1),
                                                "timesteps": int(model.num_timesteps), "seed": args.seed,
                                                "first_episode_seeds": first_seeds.seeds,
                                                "warm_start": warm_figures}, indent=2))
    plot_learning_curve(csv, out / "learning_curve.png")
    return out


def plot_learning_curve(csv: Path, png: Path) -> bool:
    """Mean episode return per robot against robot-steps, from SB3's progress.csv; False without matplotlib."""
    import csv as csvlib

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    if not Path(csv).exists():
        return False
    with open(csv) as fh:
        rows = [r for r in csvlib.DictReader(fh) if r.get("rollout/ep_rew_mean")]
    if not rows:
        return False
    steps = [float(r["time/total_timesteps"]) for r in rows]
    ret = [float(r["rollout/ep_rew_mean"]) for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, ret)
    ax.set_xlabel("robot-steps")
    ax.set_ylabel("training return per robot")
    ax.set_title("PPO on the active-diagnosis task: training reward\n(the training env's reward; mean of the last 100 episodes)",
                 fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return True


# --------------------------------------------------------------------------------------------
# The trained policy, for evaluation
# --------------------------------------------------------------------------------------------


class PPOPolicy:
    """A saved model as ``policy(observations) -> actions`` (deterministic) for the task's parallel env.

    A model trained on stacked observations (``frame_stack`` in the YAML) gets them here too: the
    stack depth follows from the model's input size, and ``reset`` empties it at each episode. A
    residual model (its action space is ``agents.residual.RESIDUAL_ACTION_SPACE``) gets the
    scripted policy beside it (the variant it was trained over, which training saves in the zip as
    ``residual_base``), reset with the episode's seed, as the training wrapper does.
    """

    name = "ppo"

    def __init__(self, path: str | Path, observation_space=None):
        import torch
        from stable_baselines3 import PPO

        from agents.residual import RESIDUAL_ACTION_SPACE, ScriptedBase, residual_observation_space

        path = Path(path)
        model_file = path / "model.zip" if path.is_dir() else path
        if not model_file.is_file():
            raise ValueError(f"policy: expected a model .zip or a run folder holding model.zip, got {str(path)!r}")
        torch.set_num_threads(1)
        self.model = PPO.load(model_file, device="cpu")
        self.path = model_file
        if observation_space is None:
            from coopfdi_env.task import make_task_parallel_env

            env = make_task_parallel_env()
            observation_space = env.observation_space(env.possible_agents[0])
            env.close()
        # A residual model (agents.residual) acts in the residual's box and sees the scripted action too.
        self.base = None
        if self.model.action_space == RESIDUAL_ACTION_SPACE:
            # models saved before the base was named (2026-12-13) ran over the plain scripted policy
            self.base = ScriptedBase(base=getattr(self.model, "residual_base", "scripted"))
            observation_space = residual_observation_space(observation_space)
        self.low = observation_space.low.astype(np.float64)
        self.high = observation_space.high.astype(np.float64)
        dim, size = observation_space.shape[0], int(np.prod(self.model.observation_space.shape))
        if len(self.model.observation_space.shape) != 1 or size < dim or size % dim:
            raise ValueError(f"policy {str(model_file)!r}: trained on observations of shape "
                             f"{self.model.observation_space.shape}, the task has {observation_space.shape}")
        self.frame_stack = size // dim
        self.frames: FrameStack | None = None

    def reset(self, seed: int) -> None:
        """A new episode: the frame stack starts empty (the policy itself is deterministic); a
        residual model's scripted base restarts from the episode's seed, as in training."""
        self.frames = None
        if self.base is not None:
            self.base.reset(seed)

    def __call__(self, observations: dict) -> dict:
        agents = sorted(observations)
        if self.base is not None:
            observations = self.base.observe(observations)
        obs = scale_obs(np.stack([observations[a] for a in agents]), self.low, self.high)
        if self.frames is None:
            self.frames = FrameStack(self.frame_stack, len(agents), obs.shape[1])
        actions, _ = self.model.predict(self.frames.push(obs), deterministic=True)
        actions = dict(zip(agents, actions))
        if self.base is not None:
            return self.base.compose(actions)
        return {a: np.clip(act, -1.0, 1.0).astype(np.float32) for a, act in actions.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.ppo", description=__doc__.splitlines()[0])
    for f in dataclasses.fields(TrainArgs):
        if not f.init:
            continue
        kind = type(f.default) if f.default is not None else int
        if kind is bool:
            parser.add_argument(f"--{f.name.replace('_', '-')}", action=argparse.BooleanOptionalAction, default=f.default)
        else:
            parser.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=f.default)
    ns = parser.parse_args(argv)
    out = train(TrainArgs(**vars(ns)))
    print(f"model saved to {out / 'model.zip'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
