"""Parallel steps per second with random actions, ours beside MPE2 simple_spread in the same run.

    coopfdi bench [--steps 20000] [--repeats 3] [--json out.json]
    python benchmarks/throughput.py (the same)

Actions are drawn up front with numpy for every env alike, so what is
timed is the env's ``step`` (and its resets at episode ends), not ``Box.sample``. Each env runs
``--repeats`` times; the median rate is reported. These machines are shared and noisy: read the
ratios, which are measured in one process, rather than the absolute figures.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np


def _uniform(rng: np.random.Generator, box, steps: int) -> np.ndarray:
    """steps uniform draws from a Box action space."""
    return rng.uniform(box.low, box.high, (steps,) + box.shape).astype(box.dtype)


def _time_parallel(env, steps: int, seed: int) -> float:
    obs, _ = env.reset(seed=seed)
    agents = list(env.possible_agents)
    rng = np.random.default_rng(seed)
    pools = {a: _uniform(rng, env.action_space(a), steps) for a in agents}
    start = time.perf_counter()
    for k in range(steps):
        if not env.agents:
            env.reset()
        env.step({a: pools[a][k] for a in env.agents})
    return steps / (time.perf_counter() - start)


def _time_gym(env, steps: int, seed: int) -> float:
    env.reset(seed=seed)
    actions = _uniform(np.random.default_rng(seed), env.action_space, steps)
    start = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = env.step(actions[k])
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - start)


def candidates():
    """(name, factory, timer) for everything to measure; MPE2 only when it is installed."""
    import gymnasium as gym

    import coopfdi_env

    out = [
        ("coopfdi parallel, pymunk plant", lambda: coopfdi_env.parallel_env(plant="pymunk"), _time_parallel),
        ("coopfdi parallel, kinematic plant", lambda: coopfdi_env.parallel_env(plant="kinematic"), _time_parallel),
        ("coopfdi SingleRobot-v0 (gym)", lambda: gym.make("coopfdi_env/SingleRobot-v0"), _time_gym),
    ]
    try:
        from coopfdi_env.wrappers import ContinuousFDI

        out.append(
            (
                "coopfdi parallel + ContinuousFDI, pymunk",
                lambda: ContinuousFDI(coopfdi_env.parallel_env(plant="pymunk")),
                _time_parallel,
            )
        )
    except ImportError:
        pass
    try:
        from mpe2 import simple_spread_v3

        out.append(
            (
                "MPE2 simple_spread_v3, N=3",
                lambda: simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True),
                _time_parallel,
            )
        )
    except ImportError:
        pass
    return out


def measure(steps: int = 20000, repeats: int = 3, seed: int = 0) -> dict[str, float]:
    rates: dict[str, list[float]] = {}
    for _ in range(repeats):  # interleave the envs so drifts in machine load hit all alike
        for name, factory, timer in candidates():
            env = factory()
            rates.setdefault(name, []).append(timer(env, steps, seed))
            env.close()
    return {name: statistics.median(r) for name, r in rates.items()}


def report(results: dict[str, float]) -> str:
    ref = results.get("MPE2 simple_spread_v3, N=3")
    lines = [f"{'env':44s} {'steps/s':>10s} {'x MPE2':>8s}"]
    for name, rate in results.items():
        ratio = f"{rate / ref:8.2f}" if ref else "       -"
        lines.append(f"{name:44s} {rate:10.0f} {ratio}")
    if ref is None:
        lines.append("(MPE2 is not installed: pip install mpe2 to measure the reference in the same run)")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="steps per measurement (default 20000)")
    parser.add_argument("--repeats", type=int, default=3, help="measurements per env; the median is kept")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        parser.error("--steps and --repeats must be >= 1")
    results = measure(args.steps, args.repeats, args.seed)
    print(report(results))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"steps": args.steps, "repeats": args.repeats, "steps_per_s": results}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
