"""Time one Kalman-bank update (3 robots x 8 models): batched NumPy against filterpy, in one run.

    python benchmarks/fdi_bank.py [--steps 20000] [--repeats 3] [--json out.json] [--quick]

Each update is timed on its own with ``time.perf_counter_ns`` after a warm-up (past the Riccati
table, so the fixed point is in use), on measurements and commands drawn beforehand from a seeded
generator. Printed: the median microseconds per update of each backend (the median of the
per-repeat medians) and their ratio. The filterpy bank is the reference of the tests: 24
``KalmanFilter`` objects, predict + update + filterpy's log-likelihood, then the shared
probability code. For scale, its bare predict + update loop is timed as well. Absolute figures
drift from run to run on a shared machine; the ratio, measured in the same process, is the
number to compare.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np

from coopfdi_env.fdi.bank import KalmanBank
from coopfdi_env.fdi.models import RESIDUALS, BankParams, build_models
from coopfdi_env.sim.config import RobotParams, noise_preset

N_ROBOTS = 3
DT_S = 0.1


def _inputs(n_steps: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    y = rng.normal(0.0, 1.0, (n_steps, N_ROBOTS, 3)) * [0.4, 5.0, 5.0]
    u = rng.uniform(-10.0, 10.0, (n_steps, N_ROBOTS, 2))
    return y, u


def _time_updates(update, y: np.ndarray, u: np.ndarray, warmup: int) -> float:
    """Median nanoseconds of ``update(y[k], u[k])`` over the steps after ``warmup`` untimed ones."""
    clock = time.perf_counter_ns
    for k in range(warmup):
        update(y[k], u[k])
    samples = []
    for k in range(warmup, len(y)):
        yk, uk = y[k], u[k]
        t0 = clock()
        update(yk, uk)
        samples.append(clock() - t0)
    return statistics.median(samples)


def _bare_filterpy(bank) -> callable:
    """predict + update of the filterpy bank's 24 filters, nothing else."""
    filters = [kf for row in bank._filters for kf in row]

    def update(y: np.ndarray, u: np.ndarray) -> None:
        for r in range(N_ROBOTS):
            u_r = u[r].reshape(2, 1)
            y_r = y[r].reshape(3, 1)
            for kf in filters[8 * r : 8 * (r + 1)]:
                kf.predict(u=u_r)
                kf.update(y_r)

    return update


def run(steps: int, repeats: int, filterpy_steps: int, seed: int = 0) -> dict:
    robot = RobotParams()
    noise = noise_preset("paper_layer1", robot)
    results: dict = {
        "n_robots": N_ROBOTS,
        "n_models": 8,
        "steps": steps,
        "filterpy_steps": filterpy_steps,
        "repeats": repeats,
        "median_us": {},
    }
    timings: dict[str, list[float]] = {}
    for rep in range(repeats):
        for residual in RESIDUALS:
            models = build_models(robot, DT_S, noise, BankParams(residual=residual))
            fast = KalmanBank(models, N_ROBOTS, backend="numpy")
            warmup = max(200, 2 * fast.riccati_steps)
            y, u = _inputs(steps + warmup, seed + rep)
            timings.setdefault(f"numpy_{residual}", []).append(_time_updates(fast.update, y, u, warmup))
            ref = KalmanBank(models, N_ROBOTS, backend="filterpy")
            y, u = _inputs(filterpy_steps + 20, seed + rep)
            timings.setdefault(f"filterpy_{residual}", []).append(_time_updates(ref.update, y, u, 20))
            if residual == "innovation":
                timings.setdefault("filterpy_predict_update_only", []).append(
                    _time_updates(_bare_filterpy(ref), y, u, 20)
                )
    for name, values in timings.items():
        results["median_us"][name] = statistics.median(values) / 1e3
    med = results["median_us"]
    results["ratio"] = {r: med[f"filterpy_{r}"] / med[f"numpy_{r}"] for r in RESIDUALS}
    results["ratio_vs_bare_filterpy"] = med["filterpy_predict_update_only"] / med["numpy_innovation"]
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20000, help="timed NumPy updates per repeat (default 20000)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats; medians of the per-repeat medians (default 3)")
    parser.add_argument(
        "--filterpy-steps",
        type=int,
        default=None,
        help="timed filterpy updates per repeat (default steps / 40, at least 100)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    parser.add_argument("--quick", action="store_true", help="a short run for CI: 2000 steps, 1 repeat")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.repeats = 2000, 1
    if args.steps < 1 or args.repeats < 1:
        parser.error(f"expected --steps >= 1 and --repeats >= 1, got {args.steps} and {args.repeats}")
    filterpy_steps = args.filterpy_steps if args.filterpy_steps is not None else max(100, args.steps // 40)

    res = run(args.steps, args.repeats, filterpy_steps, args.seed)
    med = res["median_us"]
    print(f"Kalman bank update, {N_ROBOTS} robots x 8 models, median over {args.repeats} repeat(s)")
    for r in RESIDUALS:
        print(
            f"  residual={r:10s}  numpy {med[f'numpy_{r}']:8.1f} us   filterpy {med[f'filterpy_{r}']:9.1f} us"
            f"   ratio {res['ratio'][r]:6.1f}x"
        )
    print(
        f"  filterpy predict + update alone (no log-likelihood, no probabilities): "
        f"{med['filterpy_predict_update_only']:.1f} us, {res['ratio_vs_bare_filterpy']:.1f}x the numpy update"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
