"""The campaign tables of the batched env's fast seed mode against its exact mode (= the scalar env's).

    python benchmarks/batched_fast_tables.py [--runs 1000] [--json out.json]

Exact mode gives the scalar runner's records bit for bit (``tests/runner/test_batched_runner.py``),
so its tables are the scalar env's. Fast mode draws the whole batch's sensor noise from one
generator: its records differ run by run, and this script checks that its tables agree with
exact mode's in distribution. For ``--runs`` runs of each campaign of the kinematic plant (the
reproduce config's seeds; layer 1, and layer 2 for each sample count), it prints each table
figure that is a share of runs (or of tests) in both modes with its 95 % Clopper-Pearson
interval, and whether the two intervals overlap; the mean isolation time of layer 1 as well.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.stats import binomtest

from coopfdi_env.runner.batched import layer1_batch, layer2_batch
from coopfdi_env.runner.config import SAMPLE_COUNTS, ReproduceConfig


def _share(k: int, n: int) -> dict:
    ci = binomtest(int(k), int(n)).proportion_ci(0.95, method="exact")
    return {"count": int(k), "n": int(n), "percent": 100.0 * k / n, "ci": [100.0 * ci.low, 100.0 * ci.high]}


def _layer1(records: list[dict]) -> dict:
    out = {}
    for name in records[0]["detectors"]:
        right = false = 0
        times = []
        for r in records:
            o = r["detectors"][name]
            right += o["isolated"] == r["fault"] and not o["false_alarm"]
            false += bool(o["false_alarm"])
            if o["isolation_s"] is not None:
                times.append(o["isolation_s"])
        n = len(records)
        out[name] = {
            "isolated exactly right": _share(right, n),
            "false alarms": _share(false, n),
            "mean isolation time s": float(np.mean(times)) if times else None,
        }
    return out


def _layer2(records: list[dict]) -> dict:
    n = len(records)
    offsets = [r for r in records if r["fault"] in ("sonar_offset", "compass_offset")]
    within = sum(r["magnitude_error_percent"] is not None and r["magnitude_error_percent"] <= 4.0 for r in offsets)
    tests = sum(r["healthy_tests"] for r in records)
    return {
        "correct": _share(sum(bool(r["correct"]) for r in records), n),
        "false alarms": _share(sum(bool(r["false_alarm"]) for r in records), n),
        "offsets within 4 %": _share(within, len(offsets)),
        "healthy pair tests failed": _share(sum(r["healthy_test_failures"] for r in records), tests),
    }


def _overlap(a: dict, b: dict) -> bool:
    return a["ci"][0] <= b["ci"][1] and b["ci"][0] <= a["ci"][1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    config = ReproduceConfig().as_dict()
    tables, walls = {}, {}
    campaigns = [("layer1", "", layer1_batch, _layer1)] + [
        ("layer2", sc, layer2_batch, _layer2) for sc in SAMPLE_COUNTS
    ]
    for campaign, variant, run, table in campaigns:
        tasks = [(campaign, "kinematic", variant, k) for k in range(args.runs)]
        for mode in ("exact", "fast"):
            t = time.perf_counter()
            tables[(campaign, variant, mode)] = table(run(config, tasks, mode))
            walls[(campaign, variant, mode)] = time.perf_counter() - t
    rows, disagree = [], 0
    print(f"{args.runs} runs a campaign, kinematic plant; 95 % Clopper-Pearson intervals, %")
    print(f"{'campaign':<16} {'figure':<34} {'exact':>24} {'fast':>24}  overlap")
    for campaign, variant, _, _ in campaigns:
        exact, fast = tables[(campaign, variant, "exact")], tables[(campaign, variant, "fast")]
        groups = exact.items() if campaign == "layer1" else [("", exact)]
        for group, figures in groups:
            other = fast[group] if campaign == "layer1" else fast
            for figure, e in figures.items():
                f = other[figure]
                label = f"{campaign} {variant or group}"
                if not isinstance(e, dict):
                    print(f"{label:<16} {figure:<34} {e:>24.3f} {f:>24.3f}")
                    rows.append({"campaign": label, "figure": figure, "exact": e, "fast": f})
                    continue
                ok = _overlap(e, f)
                disagree += not ok
                show = [f"{x['count']}/{x['n']} [{x['ci'][0]:.1f}, {x['ci'][1]:.1f}]" for x in (e, f)]
                print(f"{label:<16} {figure:<34} {show[0]:>24} {show[1]:>24}  {'yes' if ok else 'NO'}")
                rows.append({"campaign": label, "figure": figure, "exact": e, "fast": f, "overlap": ok})
    print(f"intervals that do not overlap: {disagree}")
    print("wall time s: " + ", ".join(f"{c} {v} {m} {w:.1f}" for (c, v, m), w in walls.items()))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"runs": args.runs, "rows": rows, "disagree": disagree}, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
