"""Compiled kernels: their first-run compile cost, and the one candidate not adopted (layer 1's posterior).

    python benchmarks/compiled_kernels.py [--batches 300] [--json out.json]

The kinematic plant's step and the sensor model are numba kernels in the library
(:mod:`coopfdi_env.sim.kernels`), as are the FDI layers' products (:mod:`coopfdi_env.fdi.kernels`).
This script measures:

1. **The compile cost.** Importing the package and building, resetting and stepping the scalar
   env with both layers for 20 steps, in a fresh process with an empty numba cache (every kernel
   compiles for its argument types), then in a second process that loads the cache.
2. **The posterior kernel** (layer 1's posterior with its probability floor,
   ``coopfdi_env.fdi.posterior.posterior_probabilities``, written as a loop in the array code's
   order), which stays out of the library because it is not byte-identical:
   * equal? on ``--batches`` random inputs of 768 robots (log-likelihoods from -1e4 to +10, most
     hypotheses on the floor, as in a fault; log-priors from the floor's log to 0), byte for byte;
   * faster? ``timeit`` at one team (3 robots) and at E = 256 and 1,024 teams;
   * in the env? the scalar env with both layers (kinematic plant) with the library's posterior
     and with the kernel patched in (this process only), beside MPE2 ``simple_spread``, timed as
     ``benchmarks/batched.py`` times them, and whether their 1,500-step traces are byte-identical.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import timeit

import numba
import numpy as np

import coopfdi_env
import coopfdi_env.fdi.bank as bank
from coopfdi_env.cli.bench import _time_parallel, mpe2_spread
from coopfdi_env.fdi.posterior import posterior_probabilities


@numba.njit(cache=True)
def _posterior(log_prior, log_likelihood, floor):
    n, m = log_prior.shape
    p, log_p = np.empty((n, m)), np.empty((n, m))
    w, ws = np.empty(m), np.empty(m)
    for r in range(n):
        top = -np.inf
        for k in range(m):
            w[k] = log_prior[r, k] + log_likelihood[r, k]
            top = max(top, w[k])  # as np.maximum.reduce: no NaN here
        for k in range(m):
            w[k] = math.exp(w[k] - top)
            ws[k] = w[k]
        ws.sort()
        scale, acc = np.inf, 0.0
        for k in range(m - 1, -1, -1):  # the running sum from the largest weight down, as the array code's
            acc += ws[k]
            scale = min(scale, (1.0 - k * floor) / acc)
        for k in range(m):
            p[r, k] = max(w[k] * scale, floor)
            log_p[r, k] = math.log(p[r, k])
    return p, log_p


def compiled_posterior(log_prior, log_likelihood, floor):
    """``posterior_probabilities``'s signature over the kernel."""
    return _posterior(np.asarray(log_prior, dtype=np.float64), np.asarray(log_likelihood, dtype=np.float64), floor)


def random_posterior(rng: np.random.Generator, n: int) -> tuple:
    floor = 1e-4
    log_prior = rng.uniform(math.log(floor), 0.0, (n, 8))
    log_likelihood = np.where(
        rng.random((n, 8)) < 0.5, rng.uniform(-1e4, 10.0, (n, 8)), rng.uniform(-5.0, 10.0, (n, 8))
    )
    return log_prior, log_likelihood, floor


def equal(batches: int) -> dict:
    """The kernel's outputs against the library's on ``batches`` random inputs of 768 robots, byte for byte."""
    rng = np.random.default_rng(0)
    differ = floored = 0
    for _ in range(batches):
        args = random_posterior(rng, 768)
        ours, theirs = posterior_probabilities(*args), compiled_posterior(*args)
        differ += sum(a.dtype != b.dtype or a.tobytes() != b.tobytes() for a, b in zip(ours, theirs))
        floored += int((ours[0] == args[2]).sum())
    return {"batches": batches, "outputs_differing": differ, "floored_entries": floored}


def _best_us(f, args) -> float:
    return min(timeit.repeat(lambda: f(*args), number=200, repeat=3)) / 200 * 1e6


def speed() -> dict:
    rng = np.random.default_rng(1)
    out = {}
    for n_env in (1, 256, 1024):
        args = random_posterior(rng, 3 * n_env)
        t = _best_us(posterior_probabilities, args), _best_us(compiled_posterior, args)
        out[n_env] = {"numpy_us": t[0], "numba_us": t[1], "ratio": t[0] / t[1]}
    return out


def in_env() -> dict:
    """The scalar env with both layers with the library's posterior and with the kernel (patched in
    this process only), beside MPE2, interleaved, medians of 3; and whether the traces are equal."""

    def both_layers():
        base = coopfdi_env.parallel_env(plant="kinematic")
        return coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(base, probe="auto"))

    spread = mpe2_spread()
    variants = {"library": posterior_probabilities, "posterior kernel": compiled_posterior}
    rates: dict[str, list[float]] = {name: [] for name in [*variants, "mpe2"]}
    traces = {}
    try:
        for _ in range(3):
            for name, posterior in variants.items():
                bank.posterior_probabilities = posterior
                rates[name].append(_time_parallel(both_layers(), 6000, 0))
            bank.posterior_probabilities = posterior_probabilities
            if spread is not None:
                rates["mpe2"].append(_time_parallel(spread[1].parallel_env(N=3, continuous_actions=True), 6000, 0))
        for name, posterior in variants.items():
            bank.posterior_probabilities = posterior
            traces[name] = _trace(both_layers(), 1500)
    finally:
        bank.posterior_probabilities = posterior_probabilities
    med = {k: statistics.median(v) for k, v in rates.items() if v}
    out = {k: {"steps_per_s": v, "x_mpe2": v / med["mpe2"] if "mpe2" in med else None} for k, v in med.items()}
    return {"rates": out, "same_trace": traces["library"] == traces["posterior kernel"]}


def _trace(env, steps: int) -> bytes:
    """The bytes of every observation, probability and diagnosis of ``steps`` seeded random steps."""
    rng = np.random.default_rng(5)
    obs, infos = env.reset(seed=11)
    parts = []
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
        obs, _, _, _, infos = env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})
        for a in obs:
            parts += [obs[a].tobytes(), repr(infos[a]).encode()]
    return b"".join(parts)


def compile_cost() -> dict:
    """Seconds to import the package and build, reset and step the scalar env with both layers, in a fresh
    process with an empty numba cache (every kernel compiles), then again in a second process (from the cache)."""
    code = (
        "import time; t = time.perf_counter(); import coopfdi_env; "
        "env = coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(coopfdi_env.parallel_env(plant='kinematic')));"
        "env.reset(seed=0); [env.step({a: env.action_space(a).sample() for a in env.agents}) for _ in range(20)];"
        "print(time.perf_counter() - t)"
    )
    with tempfile.TemporaryDirectory() as cache:
        environ = dict(os.environ, NUMBA_CACHE_DIR=cache)

        def run() -> float:
            argv = [sys.executable, "-c", code]
            return float(subprocess.run(argv, env=environ, capture_output=True, text=True, check=True).stdout)

        return {"first_run_s": run(), "cached_run_s": run()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batches", type=int, default=300)
    parser.add_argument("--json")
    args = parser.parse_args()
    compiled_posterior(*random_posterior(np.random.default_rng(2), 3))  # compile (or load the cache) before timing
    result = {"compile": compile_cost(), "equal": equal(args.batches), "speed": speed(), "env": in_env()}
    c, p = result["compile"], result["equal"]
    print(
        f"import + build + 20 steps, empty numba cache: {c['first_run_s']:.1f} s; from the cache: {c['cached_run_s']:.1f} s"
    )
    print(f"posterior: {p['outputs_differing']} outputs differ over {p['batches']} batches of 768 robots", end=" ")
    print(f"({p['floored_entries']} entries on the floor)")
    for n_env, t in result["speed"].items():
        print(
            f"posterior E = {n_env:4d}: array code {t['numpy_us']:8.1f} us, numba {t['numba_us']:7.1f} us, x{t['ratio']:.1f}"
        )
    print("the env with the posterior kernel gives the library's 1,500 steps:", result["env"]["same_trace"])
    for name, t in result["env"]["rates"].items():
        label = "MPE2 simple_spread, N=3" if name == "mpe2" else f"scalar env, both layers, {name}"
        ratio = "" if t["x_mpe2"] is None else f"  {t['x_mpe2']:.2f} x MPE2"
        print(f"{label:44s} {t['steps_per_s']:7.0f} steps/s{ratio}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
