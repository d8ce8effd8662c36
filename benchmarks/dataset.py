"""Time and size of the dataset's splits: ``coopfdi dataset --split SPLIT`` of each setting.

    PYTHONPATH=. python benchmarks/dataset.py [--split train] [--workers 2] [--episodes N]
        [--out runs/dataset-bench] [--settings layer1,team] [--score] [--json FILE]

Writes each setting's split (all its episodes unless ``--episodes``; default the train split) with
``--workers`` processes and prints its wall time, rows, bytes and sha256 (the figures go to
docs/dataset.md). With ``--check-workers N`` it also writes the first N episodes with 1 and 2
workers and compares the bytes; with ``--score`` it scores the bank's own columns (``l1_detected``,
``l1_isolated``) as ``coopfdi score`` does.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from coopfdi_env.runner.dataset import SPLITS, write_split
from coopfdi_env.runner.score import load_truth, score


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--split", default="train", choices=list(SPLITS))
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--episodes", type=int, default=None, help="default: the split's size")
    p.add_argument("--settings", default="layer1,team")
    p.add_argument("--out", default="runs/dataset-bench")
    p.add_argument("--check-workers", type=int, default=0, help="episodes for the 1-vs-2-workers byte check")
    p.add_argument("--score", action="store_true", help="score the bank's own columns")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    out = Path(args.out)
    figures = {"cpus": os.cpu_count(), "workers": args.workers, "split": args.split, "settings": {}}
    for setting in [s for s in args.settings.split(",") if s]:
        n = args.episodes or SPLITS[args.split][1]
        start = time.perf_counter()
        entry = write_split(setting, args.split, out, episodes=n, workers=args.workers)
        wall = time.perf_counter() - start
        row = {"episodes": n, "wall_s": round(wall, 1), "rows": entry["rows"], "bytes": entry["bytes"],
               "MB": round(entry["bytes"] / 1e6, 1), "sha256": entry["sha256"]}  # fmt: skip
        if args.check_workers:
            digests = []
            for w in (1, 2):
                with tempfile.TemporaryDirectory() as tmp:
                    digests.append(
                        write_split(setting, args.split, tmp, episodes=args.check_workers, workers=w)["sha256"]
                    )
            row["same_bytes_1_vs_2_workers"] = {"episodes": args.check_workers, "equal": digests[0] == digests[1]}
        if args.score:
            truth = load_truth(out, args.split, setting, reference=True)
            o = score(truth, truth["predictions"])["overall"]
            row["bank"] = {k: o[k] for k in ("false_alarm_runs", "false_alarms_per_hour", "missed_detection_rate",
                                             "isolation_accuracy", "correct_percent")}  # fmt: skip
            row["bank"]["runs"] = len(set(zip(truth["episode"].tolist(), truth["robot"].tolist())))
            row["bank"]["delay_median_s"] = o["detection_delay_s"]["median"]
        figures["settings"][setting] = row
        print(f"{setting}: {json.dumps(row)}", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
