"""CPU cost of each ``coopfdi reproduce`` campaign, per run, in this process (one core).

    python benchmarks/reproduce_time.py [--runs 100]

Prints ms per run and the projected single-core seconds for 1,000 runs per campaign and plant,
so the wall time of ``coopfdi reproduce`` on W cores can be judged apart from other load on the
machine (the full run's own wall time is in ``results.json["execution"]``).
"""

from __future__ import annotations

import argparse
import time

from coopfdi_env.runner.config import ReproduceConfig
from coopfdi_env.runner.reproduce import plan
from coopfdi_env.runner.tasks import run_task


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100, help="runs timed per campaign and plant")
    args = parser.parse_args(argv)
    config = ReproduceConfig(runs=args.runs, pairwise_draws=1_000_000)
    cfg = config.as_dict()
    groups: dict[tuple, list] = {}
    for task in plan(config):
        groups.setdefault(task[:3], []).append(task)
    total = 0.0
    print(f"{'campaign':9s} {'plant':10s} {'variant':8s} {'ms/run':>8s} {'s per 1000':>11s}")
    for (campaign, plant, variant), tasks in groups.items():
        t0 = time.perf_counter()
        for task in tasks:
            run_task(cfg, task)
        per_run = (time.perf_counter() - t0) / len(tasks)
        projected = per_run * (1 if campaign == "pairwise" else 1000)
        total += projected
        print(f"{campaign:9s} {plant:10s} {variant or '-':8s} {1e3 * per_run:8.1f} {projected:11.1f}")
    print(f"single-core total for the default run: {total:.1f} s (divide by the worker count for the ideal wall time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
