"""What a copy of a mid-episode task env costs: pickle, unpickle (a replay of the episode) and deepcopy.

    python benchmarks/copy_cost.py [--steps 300] [--repeats 5] [--plant pymunk]

Builds ``make_task_parallel_env()``, runs ``--steps`` steps of random actions (300 = a whole task
episode), then times ``pickle.dumps``, ``pickle.loads`` and ``copy.deepcopy`` of it (best of
``--repeats``), and one env step for scale. ``TeamSim`` pickles its episode's inputs and replays
them (pymunk cannot pickle its solver's warm-start state exactly), so unpickling and deepcopy
grow with the episode's length; the ratios to one step of the full stack are printed beside the
seconds, and the replay's cost per episode step (the core env's steps only: the layers' state is
copied, not replayed).
"""

from __future__ import annotations

import argparse
import copy
import pickle
import time

import numpy as np

import coopfdi_env


def best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--plant", default="pymunk")
    args = parser.parse_args()

    env = coopfdi_env.make_task_parallel_env(max_cycles=max(args.steps, 1) + 1, plant=args.plant)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    for _ in range(args.steps):
        env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
    step_s = (time.perf_counter() - t) / max(args.steps, 1)

    blob = pickle.dumps(env)
    dumps_s = best(lambda: pickle.dumps(env), args.repeats)
    loads_s = best(lambda: pickle.loads(blob), args.repeats)
    deepcopy_s = best(lambda: copy.deepcopy(env), args.repeats)
    print(f"task env ({args.plant}), {args.steps} steps into the episode; pickle {len(blob) / 1e3:.0f} kB")
    print(f"  one step      {step_s * 1e3:8.2f} ms")
    for name, s in (("pickle.dumps", dumps_s), ("pickle.loads", loads_s), ("copy.deepcopy", deepcopy_s)):
        print(f"  {name:13s} {s * 1e3:8.2f} ms  = {s / step_s:6.1f} steps")
    print(f"  replay: {loads_s / max(args.steps, 1) * 1e3:.3f} ms per episode step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
