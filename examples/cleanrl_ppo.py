"""CleanRL-style PPO (one file, continuous actions) on coopfdi's batched vector env.

    python examples/cleanrl_ppo.py [--env-id coopfdi_env/TeamDiagnosis-v0] [--num-envs 64]
        [--num-steps 100] [--iterations 20] [--seed 1]

``gymnasium.make_vec(env_id, num_envs)`` gives coopfdi's batch (its ``vector_entry_point``, all
teams in one array step) in Gymnasium's default ``NEXT_STEP`` autoreset mode, wrapped in
Gymnasium's own vector wrappers as CleanRL's ``ppo_continuous_action.py`` wraps each env: episode
statistics, action clipping, observation and reward normalisation. One controller per team
(``TeamDiagnosis-v0``: 3 robots' observations concatenated, 3 x (wheels, probe request)).

Autoreset in ``NEXT_STEP`` mode: the step that truncates returns the episode's last observation,
and the next step ignores its action and returns the new episode's first. So the value of that
last observation bootstraps the truncated episode (the envs never terminate), and the reset
steps are left out of the loss. Prints one line per iteration: steps per second and the mean
return of the episodes that ended in it.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.distributions.normal import Normal

import coopfdi_env  # noqa: F401  (registers the ids)


def layer(i: int, o: int, std: float = np.sqrt(2)) -> nn.Linear:
    lin = nn.Linear(i, o)
    nn.init.orthogonal_(lin.weight, std)
    nn.init.constant_(lin.bias, 0.0)
    return lin


class Agent(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int):
        super().__init__()
        self.critic = nn.Sequential(layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, 1, 1.0))
        self.actor_mean = nn.Sequential(
            layer(obs_dim, 64), nn.Tanh(), layer(64, 64), nn.Tanh(), layer(64, act_dim, 0.01)
        )
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

    def value(self, x: torch.Tensor) -> torch.Tensor:
        return self.critic(x).squeeze(-1)

    def act(self, x: torch.Tensor, action: torch.Tensor | None = None):
        mean = self.actor_mean(x)
        dist = Normal(mean, self.actor_logstd.expand_as(mean).exp())
        if action is None:
            action = dist.sample()
        return action, dist.log_prob(action).sum(-1), dist.entropy().sum(-1), self.value(x)


def make_env(env_id: str, num_envs: int, gamma: float, **kwargs) -> gym.vector.VectorEnv:
    env = gym.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point", **kwargs)
    env = gym.wrappers.vector.RecordEpisodeStatistics(env)
    env = gym.wrappers.vector.ClipAction(env)
    env = gym.wrappers.vector.NormalizeObservation(env)
    env = gym.wrappers.vector.TransformObservation(env, lambda o: np.clip(o, -10, 10))
    env = gym.wrappers.vector.NormalizeReward(env, gamma=gamma)
    return gym.wrappers.vector.TransformReward(env, lambda r: np.clip(r, -10, 10))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env-id", default="coopfdi_env/TeamDiagnosis-v0")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--num-steps", type=int, default=100, help="steps per env per iteration")
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--max-cycles", type=int, default=None, help="the task's episode length (default: the id's)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--gamma", type=float, default=0.99)
    ap.add_argument("--gae-lambda", type=float, default=0.95)
    ap.add_argument("--minibatches", type=int, default=8)
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--clip", type=float, default=0.2)
    ap.add_argument("--ent-coef", type=float, default=0.0)
    ap.add_argument("--vf-coef", type=float, default=0.5)
    args = ap.parse_args()

    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    extra = {} if args.max_cycles is None else {"max_cycles": args.max_cycles, "max_episode_steps": args.max_cycles}
    env = make_env(args.env_id, args.num_envs, args.gamma, **extra)
    if not isinstance(env.single_action_space, gym.spaces.Box):
        raise SystemExit(
            f"{args.env_id}: this example is for Box actions; see examples/sb3_maskable_ppo.py for options"
        )
    obs_dim, act_dim = env.single_observation_space.shape[0], env.single_action_space.shape[0]
    agent = Agent(obs_dim, act_dim)
    optim = torch.optim.Adam(agent.parameters(), lr=args.lr, eps=1e-5)

    T, E = args.num_steps, args.num_envs
    obs_b = torch.zeros((T, E, obs_dim))
    act_b = torch.zeros((T, E, act_dim))
    logp_b, rew_b, val_b = torch.zeros((T, E)), torch.zeros((T, E)), torch.zeros((T, E))
    ended_b, term_b, valid_b = torch.zeros((T, E)), torch.zeros((T, E)), torch.zeros((T, E), dtype=torch.bool)

    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    obs = torch.as_tensor(obs, dtype=torch.float32)
    was_ended = np.zeros(E, dtype=bool)  # the last step ended the episode: this step is a reset step
    for it in range(1, args.iterations + 1):
        t0, returns = time.perf_counter(), []
        for t in range(T):
            with torch.no_grad():
                action, logp, _, value = agent.act(obs)
            obs_b[t], act_b[t], logp_b[t], val_b[t] = obs, action, logp, value
            valid_b[t] = torch.as_tensor(~was_ended)
            nxt, reward, term, trunc, infos = env.step(action.numpy())
            rew_b[t] = torch.as_tensor(reward, dtype=torch.float32)
            ended = term | trunc
            ended_b[t], term_b[t] = (
                torch.as_tensor(ended, dtype=torch.float32),
                torch.as_tensor(term, dtype=torch.float32),
            )
            if "episode" in infos:
                returns += infos["episode"]["r"][infos["_episode"]].tolist()
            was_ended = ended
            obs = torch.as_tensor(nxt, dtype=torch.float32)
        with torch.no_grad():  # GAE; the value of the step after t bootstraps it unless t terminated
            next_value = agent.value(obs)
            adv = torch.zeros((T, E))
            last = torch.zeros(E)
            for t in reversed(range(T)):
                v_next = next_value if t == T - 1 else val_b[t + 1]
                delta = rew_b[t] + args.gamma * (1.0 - term_b[t]) * v_next - val_b[t]
                last = delta + args.gamma * args.gae_lambda * (1.0 - ended_b[t]) * last
                last = torch.where(valid_b[t], last, torch.zeros(E))  # a reset step starts no chain
                adv[t] = last
            ret = adv + val_b
        keep = valid_b.reshape(-1)
        b_obs, b_act = obs_b.reshape(-1, obs_dim)[keep], act_b.reshape(-1, act_dim)[keep]
        b_logp, b_adv, b_ret = logp_b.reshape(-1)[keep], adv.reshape(-1)[keep], ret.reshape(-1)[keep]
        n = b_obs.shape[0]
        size = max(1, n // args.minibatches)
        for _ in range(args.epochs):
            order = torch.as_tensor(rng.permutation(n))
            for start in range(0, n, size):
                mb = order[start : start + size]
                _, logp, entropy, value = agent.act(b_obs[mb], b_act[mb])
                ratio = (logp - b_logp[mb]).exp()
                a = b_adv[mb]
                a = (a - a.mean()) / (a.std() + 1e-8)
                pg = torch.max(-a * ratio, -a * ratio.clamp(1 - args.clip, 1 + args.clip)).mean()
                loss = pg - args.ent_coef * entropy.mean() + args.vf_coef * 0.5 * ((value - b_ret[mb]) ** 2).mean()
                optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
                optim.step()
        sps = T * E / (time.perf_counter() - t0)
        mean = f"{np.mean(returns):.3f}" if returns else "nan"
        print(f"iteration {it}: {sps:,.0f} steps/s, {len(returns)} episodes ended, mean return {mean}", flush=True)
    env.close()


if __name__ == "__main__":
    main()
