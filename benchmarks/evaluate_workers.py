"""Wall time of ``coopfdi evaluate`` in one process against a pool of worker processes, in one run.

    python benchmarks/evaluate_workers.py [--policy scripted-huddle] [--episodes 200] [--seed 100000]
                                          [--workers 2] [--json out.json]

Runs the same seeds with ``workers=1`` and with ``--workers`` (``coopfdi_env.cli.rl.evaluate``,
the pool's start-up included), checks that both give the same records, and prints both wall
times and their ratio. Absolute times drift on a shared machine; the ratio, measured in the
same run, is the number to compare.
"""

from __future__ import annotations

import argparse
import json
import time

from coopfdi_env.cli.rl import evaluate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="scripted-huddle")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=100000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    times, records = {}, {}
    for workers in (1, args.workers):
        start = time.perf_counter()
        records[workers] = evaluate(args.policy, args.episodes, args.seed, workers=workers)["records"]
        times[workers] = time.perf_counter() - start
    if records[1] != records[args.workers]:
        raise SystemExit("the pooled evaluation gave other records than the serial one")
    ratio = times[1] / times[args.workers]
    print(
        f"{args.policy}, {args.episodes} episodes: 1 process {times[1]:.1f} s, {args.workers} workers "
        f"{times[args.workers]:.1f} s, speed-up x{ratio:.2f} (same records)"
    )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"policy": args.policy, "episodes": args.episodes, "seconds": times, "speedup": ratio}, f)


if __name__ == "__main__":
    main()
