"""Steps per second of ``gymnasium.make_vec`` on coopfdi's gym ids: the batch
(``vectorization_mode="vector_entry_point"``) against Gymnasium's ``SyncVectorEnv`` of the scalar envs.

    python benchmarks/vector.py [--envs 64] [--steps 200] [--rounds 3] [--ids task options ...]

For each id, both vector envs are built with the same keywords, reset with seed 0 and stepped
with the same random actions (uniform in the action space, seed 0; legal options on the option
layer, drawn from ``action_masks()``, which ``SyncVectorEnv`` reaches through ``call``). Episode
ends and autoresets fall inside the timed steps (NEXT_STEP, the default). Each round times
``--steps`` steps of each mode, in turn (vector entry point, then sync), by the wall clock after
a warm-up; the script prints every round's sub-env steps per second and the ratio of the two
in that round, then the median ratio. Both run in this one process, one after the other, so a
busy machine moves both.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np

import coopfdi_env  # noqa: F401  (registers the ids)

IDS = {
    "single": "coopfdi_env/SingleRobot-v0",
    "core": "coopfdi_env/CoopRobots-v0",
    "task": "coopfdi_env/TeamDiagnosis-v0",
    "single_task": "coopfdi_env/SingleDiagnosis-v0",
    "options": "coopfdi_env/TeamOptions-v1",
}


def _masks(env, mode: str) -> np.ndarray:
    if mode == "vector_entry_point":
        return env.action_masks()
    return np.stack(env.call("action_masks"))


def _actions(env, mode: str, options: bool, rng: np.random.Generator, steps: int):
    if not options:
        low, high = env.action_space.low, env.action_space.high
        for _ in range(steps):
            yield rng.uniform(low, high).astype(np.float32)
        return
    n_opt = int(env.single_action_space.nvec[0])
    for _ in range(steps):
        masks = _masks(env, mode).reshape(env.num_envs, -1, n_opt).astype(float)
        u = rng.random(masks.shape) * masks
        yield u.argmax(axis=2)


def _time(env_id: str, mode: str, envs: int, steps: int) -> float:
    env = gym.make_vec(env_id, envs, vectorization_mode=mode)
    options = isinstance(env.single_action_space, gym.spaces.MultiDiscrete)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for a in _actions(env, mode, options, rng, 5):  # warm-up (compiled kernels, first allocations)
        env.step(a)
    t = time.perf_counter()
    for a in _actions(env, mode, options, rng, steps):
        env.step(a)
    elapsed = time.perf_counter() - t
    env.close()
    return envs * steps / elapsed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--ids", nargs="+", choices=list(IDS), default=["task", "options"])
    args = ap.parse_args()
    for name in args.ids:
        env_id = IDS[name]
        steps = max(1, args.steps // 10) if name == "options" else args.steps  # a decision is 10 control steps
        ratios = []
        for r in range(args.rounds):
            fast = _time(env_id, "vector_entry_point", args.envs, steps)
            slow = _time(env_id, "sync", args.envs, steps)
            ratios.append(fast / slow)
            print(
                f"{env_id} round {r}: vector_entry_point {fast:,.0f} steps/s, sync {slow:,.0f}, ratio {fast / slow:.2f}x"
            )
        print(f"{env_id}: median ratio {statistics.median(ratios):.2f}x over {args.rounds} rounds, {args.envs} envs")


if __name__ == "__main__":
    main()
