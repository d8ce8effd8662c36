"""Parallel steps per second with random actions, ours beside MPE2 simple_spread in the same run.

    coopfdi bench [--steps 20000] [--repeats 3] [--json out.json]
    python benchmarks/throughput.py (the same)

Actions are drawn up front with numpy for every env alike, so what is
timed is the env's ``step`` (and its resets at episode ends), not ``Box.sample``. Each env runs
``--repeats`` times; the median rate is reported. These machines are shared and noisy: read the
ratios, which are measured in one process, rather than the absolute figures.

The reference is MPE2's ``simple_spread`` with N=3 continuous agents, the newest version the
installed mpe2 has (:data:`MPE2_SPREAD`: mpe2 1.2 ships ``simple_spread_v4``, 1.1
``simple_spread_v3``); its row is labelled with the name used. ``make bench`` installs mpe2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import statistics
import time
from types import ModuleType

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


MPE2_SPREAD = ("simple_spread_v4", "simple_spread_v3")
"""The versions of MPE2's simple_spread the bench can compare against, newest first."""
MPE2_MISSING = "(MPE2 is not installed: pip install mpe2, or make bench, to measure the reference in the same run)"


def mpe2_spread() -> tuple[str, ModuleType] | None:
    """``(name, module)`` of the newest ``mpe2.simple_spread_v*`` installed, or None without mpe2.

    An mpe2 that is installed but fails to import (a dependency missing) raises its ImportError:
    a broken reference is not a missing one.
    """
    for name in MPE2_SPREAD:
        try:
            return name, importlib.import_module(f"mpe2.{name}")
        except ModuleNotFoundError as err:
            if err.name not in ("mpe2", f"mpe2.{name}"):
                raise
    return None


def _mpe2_label(name: str) -> str:
    return f"MPE2 {name}, N=3"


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
    spread = mpe2_spread()
    if spread is not None:
        name, module = spread
        out.append(
            (
                _mpe2_label(name),
                lambda: module.parallel_env(N=3, max_cycles=25, continuous_actions=True),
                _time_parallel,
            )
        )
    return out


def measure(steps: int = 20000, repeats: int = 3, seed: int = 0) -> dict[str, float]:
    rates: dict[str, list[float]] = {}
    for _ in range(repeats):  # interleave the envs so drifts in machine load hit all alike
        for name, factory, timer in candidates():
            env = factory()
            rates.setdefault(name, []).append(timer(env, steps, seed))
            env.close()
    return {name: statistics.median(r) for name, r in rates.items()}


def reference(results: dict[str, float]) -> str | None:
    """The name of the MPE2 row in ``results``, or None."""
    return next((name for name in results if name in {_mpe2_label(n) for n in MPE2_SPREAD}), None)


def report(results: dict[str, float]) -> str:
    ref_name = reference(results)
    ref = results[ref_name] if ref_name is not None else None
    lines = [f"{'env':44s} {'steps/s':>10s} {'x MPE2':>8s}"]
    for name, rate in results.items():
        ratio = f"{rate / ref:8.2f}" if ref else "       -"
        lines.append(f"{name:44s} {rate:10.0f} {ratio}")
    if ref is None:
        lines.append(MPE2_MISSING)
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
            record = {"steps": args.steps, "repeats": args.repeats, "reference": reference(results)}
            json.dump({**record, "steps_per_s": results}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
