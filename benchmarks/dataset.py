"""Time and size of the dataset's train splits: ``coopfdi dataset --split train`` of each setting.

    PYTHONPATH=. python benchmarks/dataset.py [--workers 2] [--episodes N] [--out runs/dataset-bench]
        [--settings layer1,team] [--json FILE]

Writes each setting's train split (all 2,000 episodes unless ``--episodes``) with ``--workers``
processes and prints its wall time, rows, bytes and sha256 (the figures go to docs/dataset.md).
With ``--check-workers N`` it also writes the first N episodes with 1 and 2 workers and compares
the bytes.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from coopfdi_env.runner.dataset import SPLITS, write_split


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--episodes", type=int, default=None, help="default: the train split's size")
    p.add_argument("--settings", default="layer1,team")
    p.add_argument("--out", default="runs/dataset-bench")
    p.add_argument("--check-workers", type=int, default=0, help="episodes for the 1-vs-2-workers byte check")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    out = Path(args.out)
    figures = {"cpus": os.cpu_count(), "workers": args.workers, "settings": {}}
    for setting in [s for s in args.settings.split(",") if s]:
        n = args.episodes or SPLITS["train"][1]
        start = time.perf_counter()
        entry = write_split(setting, "train", out, episodes=n, workers=args.workers)
        wall = time.perf_counter() - start
        row = {"episodes": n, "wall_s": round(wall, 1), "rows": entry["rows"], "bytes": entry["bytes"],
               "MB": round(entry["bytes"] / 1e6, 1), "sha256": entry["sha256"]}  # fmt: skip
        if args.check_workers:
            digests = []
            for w in (1, 2):
                with tempfile.TemporaryDirectory() as tmp:
                    digests.append(write_split(setting, "train", tmp, episodes=args.check_workers, workers=w)["sha256"])
            row["same_bytes_1_vs_2_workers"] = {"episodes": args.check_workers, "equal": digests[0] == digests[1]}
        figures["settings"][setting] = row
        print(f"{setting}: {json.dumps(row)}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
