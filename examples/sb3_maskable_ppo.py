"""sb3-contrib's MaskablePPO on the option layer, ``coopfdi_env/TeamOptions-v1``, with no wrapper.

``gymnasium.make("coopfdi_env/TeamOptions-v1")`` is one centralised controller of the three robots
(``MultiDiscrete([7, 7, 7])``: an option per robot, one decision every 10 control steps; the
robots' decision-level observations concatenated; the team's reward, summed over the robots;
docs/options.md). The env has ``action_masks()`` (sb3-contrib's flat layout, ``(3 * 7,)``), which
MaskablePPO finds by itself during training; the evaluation passes the masks to ``predict``
explicitly and checks that every option chosen was allowed.

Training prints, after each rollout, the mean reward of the training episodes that ended so far
(SB3's last 100, from its Monitor); the evaluation prints each episode's reward and their mean::

    PYTHONPATH=. python examples/sb3_maskable_ppo.py --timesteps 2048
    PYTHONPATH=. python examples/sb3_maskable_ppo.py --timesteps 2048 --save runs/maskable_ppo

See docs/examples.md for the options and quick-run commands.
"""

from __future__ import annotations

import argparse
import math
import time

import gymnasium
import numpy as np
import torch
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.utils import get_action_masks
from stable_baselines3.common.callbacks import BaseCallback

import coopfdi_env  # noqa: F401  (registers the coopfdi_env/* gym ids)
from coopfdi_env.task.options import OptionParams

ENV_ID = "coopfdi_env/TeamOptions-v1"


class PrintRollouts(BaseCallback):
    """After each rollout: the timesteps so far and the mean reward of the last (up to 100) finished episodes."""

    def __init__(self):
        super().__init__()
        self.rollouts = 0
        self.start = time.perf_counter()

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.rollouts += 1
        infos = self.model.ep_info_buffer
        mean = float(np.mean([e["r"] for e in infos])) if infos else float("nan")
        print(
            f"rollout {self.rollouts}  timesteps {self.num_timesteps}  episodes {len(infos)}  "
            f"mean_episode_reward {mean:.4f}  elapsed_s {time.perf_counter() - self.start:.1f}",
            flush=True,
        )


def evaluate(model: MaskablePPO, env: gymnasium.Env, episodes: int, seed: int) -> list[float]:
    """Deterministic episodes with the env's masks; raises if the policy chose a masked-out option."""
    n_options = int(env.action_space.nvec[0])
    rewards = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, done = 0.0, False
        while not done:
            masks = get_action_masks(env)  # env.action_masks(), found through the gym.make wrappers
            action, _ = model.predict(obs, action_masks=masks, deterministic=True)
            if not all(masks[i * n_options + int(a)] for i, a in enumerate(action)):
                raise RuntimeError(f"the policy chose a masked-out option: {action.tolist()}")
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        rewards.append(total)
        print(f"eval episode {k + 1}/{episodes}  seed {seed + k}  reward {total:.4f}", flush=True)
    return rewards


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--timesteps", type=int, default=2048, help="training decisions (env steps)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-cycles", type=int, default=300, help="control steps per episode (the task's default)")
    p.add_argument("--n-steps", type=int, default=256, help="decisions per rollout")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--n-epochs", type=int, default=4)
    p.add_argument("--eval-episodes", type=int, default=3)
    p.add_argument("--eval-seed", type=int, default=10_000, help="first seed of the evaluation episodes")
    p.add_argument("--save", default=None, help="save the model to this path (SB3 adds .zip)")
    p.add_argument(
        "--torch-threads",
        type=int,
        default=1,
        help="torch's CPU threads; 1 by default: with networks this small, more threads only add overhead",
    )
    args = p.parse_args(argv)
    for name in ("timesteps", "max_cycles", "n_steps", "batch_size", "n_epochs", "eval_episodes", "torch_threads"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    return args


def main(argv=None) -> None:
    args = parse_args(argv)
    torch.set_num_threads(args.torch_threads)
    env = gymnasium.make(ENV_ID, max_cycles=args.max_cycles)
    model = MaskablePPO(
        "MlpPolicy",
        env,
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    decisions = math.ceil(args.max_cycles / OptionParams().decision_steps)
    print(
        f"sb3_maskable_ppo: {ENV_ID}, {args.timesteps} timesteps, {decisions} decisions per episode, "
        f"n_steps {args.n_steps}, seed {args.seed}",
        flush=True,
    )
    model.learn(args.timesteps, callback=PrintRollouts())
    rewards = evaluate(model, gymnasium.make(ENV_ID, max_cycles=args.max_cycles), args.eval_episodes, args.eval_seed)
    print(f"eval mean_episode_reward {np.mean(rewards):.4f} over {len(rewards)} episodes", flush=True)
    if args.save:
        path = args.save if args.save.endswith(".zip") else f"{args.save}.zip"  # SB3 adds the suffix
        model.save(path)
        print(f"saved {path}", flush=True)


if __name__ == "__main__":
    main()
