"""What compiled kernels would give: three parts of the step as numba loops, against the array code.

    python benchmarks/compiled_kernels.py [--batches 300] [--json out.json]

Issue 20's last two bars (3x VMAS at E = 256, the scalar env with both layers at 1.5x MPE2) are
out of reach of NumPy array code: at E = 1 a NumPy call costs 1-2 us whatever it computes, and the
step makes about 300 of them (docs/batched.md). This script writes three parts of the step as
loops that numba compiles, with the array code's arithmetic in the array code's order: the
kinematic plant's step (``coopfdi_env.sim.arrays.kinematic_step``), layer 1's posterior with its
probability floor (``coopfdi_env.fdi.posterior.posterior_probabilities``) and the sensor model
(``coopfdi_env.sim.arrays.SensorModel.read``), and measures:

1. **Equal?** On ``--batches`` random inputs each, the kernels' outputs against the library's,
   byte for byte. The kinematic step: batches of 64 teams, poses anywhere in the arena, wheels
   at random with some locked or slipping, pillars masked at random, so that many robots are
   blocked. The posterior: 768 robots, log-likelihoods from -1e4 to +10 (most hypotheses end
   on the floor, as in a fault), log-priors from the floor's log to 0. The sensor model: 64
   teams, half the robots with a fault of any kind (started or not), with and without a last
   compass reading and fresh teams.
2. **Faster?** ``timeit`` of each at one team (3 robots) and at E = 256 and 1,024 teams (the
   sensor model on a fresh copy of its noise buffer each call, for both, as it reads it in place).
3. **In the env?** The scalar env with both layers (kinematic plant) beside MPE2
   ``simple_spread``, timed as ``benchmarks/batched.py`` times them: with the library's code, then
   with the kernels in its place one after another (patched in this process only); and whether
   the env with all three kernels gives the library's 1,500-step trace byte for byte.

The kernels here are a measurement, not second implementations for the library: using them would
mean replacing the array code with them (one implementation). numba itself is a dependency (the
FDI layers' products, :mod:`coopfdi_env.fdi.kernels`).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import timeit

import numba
import numpy as np

import coopfdi_env
import coopfdi_env.fdi.bank as bank
import coopfdi_env.sim.batched as sim_batched
import coopfdi_env.sim.plants as plants
from coopfdi_env.cli.bench import _time_parallel, mpe2_spread
from coopfdi_env.fdi.posterior import posterior_probabilities
from coopfdi_env.sim.arrays import FaultTable, Measurements, SensorModel, kinematic_step, pillar_limits
from coopfdi_env.sim.config import ArenaParams, RobotParams, noise_preset
from coopfdi_env.sim.dynamics import motor_pole
from coopfdi_env.sim.faults import FAULTS

ROBOT, ARENA, DT_S = RobotParams(), ArenaParams(), 0.1
POLE = motor_pole(DT_S, ROBOT.motor_time_constant_s)


@numba.njit(cache=True)
def _kernel(pose, wheel, u, transmit, locked, pole, wheel_r, axle, rad, width, height, dt, pillars):
    n_env, n, n_pillars = pose.shape[0], pose.shape[1], pillars.shape[3]
    new, w = np.empty_like(pose), np.empty_like(wheel)
    blocked = np.empty((n_env, n), np.bool_)
    lag, top_x, top_y = 1.0 - pole, width - rad, height - rad
    free, clear, placed = np.empty(n, np.bool_), np.empty(n, np.bool_), np.empty((n, 2))
    for e in range(n_env):
        for i in range(n):
            for k in range(2):
                w[e, i, k] = 0.0 if locked[e, i, k] else pole * wheel[e, i, k] + lag * u[e, i, k]
            rim_r = wheel_r * w[e, i, 0] * transmit[e, i, 0]
            rim_l = wheel_r * w[e, i, 1] * transmit[e, i, 1]
            v, dphi = 0.5 * (rim_r + rim_l), (rim_r - rim_l) / axle * dt
            half = 0.5 * dphi
            chord = math.sin(half) / half if abs(half) > 1e-9 else 1.0 - half * half / 6
            mid, step = pose[e, i, 2] + half, v * dt * chord
            x, y = pose[e, i, 0] + step * math.cos(mid), pose[e, i, 1] + step * math.sin(mid)
            new[e, i, 0], new[e, i, 1], new[e, i, 2] = x, y, pose[e, i, 2] + dphi
            ok = x >= rad and y >= rad and x <= top_x and y <= top_y
            for p in range(n_pillars):
                if math.hypot(x - pillars[0, e, 0, p], y - pillars[1, e, 0, p]) < pillars[2, e, 0, p]:
                    ok = False  # pillar_limits: the distance to keep, -inf for a padding entry
            free[i] = ok
        every = True  # the array test: those before i at their new places, those after at their old
        for i in range(n):
            ok = free[i]
            for j in range(n):
                if j != i:
                    ox, oy = (new[e, j, 0], new[e, j, 1]) if j < i else (pose[e, j, 0], pose[e, j, 1])
                    if not math.hypot(new[e, i, 0] - ox, new[e, i, 1] - oy) >= 2 * rad:
                        ok = False
            clear[i] = ok
            every = every and ok
        if not every:  # a blocked robot: the moves one by one in index order
            placed[:, 0], placed[:, 1] = pose[e, :, 0], pose[e, :, 1]
            for i in range(n):
                ok = free[i]
                for j in range(n):
                    if j != i and not math.hypot(new[e, i, 0] - placed[j, 0], new[e, i, 1] - placed[j, 1]) >= 2 * rad:
                        ok = False
                clear[i] = ok
                if ok:
                    placed[i, 0], placed[i, 1] = new[e, i, 0], new[e, i, 1]
        for i in range(n):
            if not clear[i]:
                new[e, i, 0], new[e, i, 1] = pose[e, i, 0], pose[e, i, 1]
            blocked[e, i] = not clear[i]
    return new, w, blocked


def compiled_step(pose, wheel, u, transmit, locked, pole, robot, arena, dt_s, pillars):
    """``kinematic_step``'s signature over the kernel."""
    return _kernel(
        pose, wheel, u, transmit, locked, pole, robot.wheel_radius_m, robot.axle_length_m, robot.body_radius_m,
        arena.width_m, arena.height_m, dt_s, pillars,
    )  # fmt: skip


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


@numba.njit(cache=True)
def _sensors(time_s, pose, wheel, sonar_m, visible, bearing_rad, code, onset, magnitude, v, z, prev, fresh, c, limits):
    """``SensorModel.read``'s arithmetic in its order; ``c`` = (deg, range_per_m, range_limit, rate_gain),
    ``limits`` (3, size) = the buffer's noise scale, low and high; ``prev`` with a NaN first entry
    stands for None; ``v`` (E, size) becomes the readings, as there."""
    n_env, n = pose.shape[0], pose.shape[1]
    deg, range_per_m, range_limit, rate_gain = c[0], c[1], c[2], c[3]
    rng_m = np.empty((n_env, n, n))
    for e in range(n_env):
        for k in range(v.shape[1]):
            v[e, k] *= limits[0, k]
        for i in range(n):
            v[e, 2 * i] += wheel[e, i, 0]
            v[e, 2 * i + 1] += wheel[e, i, 1]
            v[e, 3 * n + i] += pose[e, i, 2] * deg
            v[e, 4 * n + i] += sonar_m[e, i]
        for i in range(n):
            for j in range(n):
                d = math.hypot(pose[e, i, 0] - pose[e, j, 0], pose[e, i, 1] - pose[e, j, 1])
                r = range_per_m * d * z[e, i, j]
                r = min(max((r + 1.0) * d, 0.0), range_limit)
                seen = 1.0 if visible[e, i, j] else 0.0
                rng_m[e, i, j] = r * seen
                b = 5 * n + i * n + j
                v[e, b] = (v[e, b] + bearing_rad[e, i, j] * deg) * seen
        for i in range(n):
            if onset[e, i] <= time_s[e]:  # the fault has started
                f = code[e, i]
                if f == 5 or f == 6:  # an encoder reading zero keeps its noise
                    v[e, 2 * i + f - 5] = v[e, 2 * i + f - 5] - wheel[e, i, f - 5]
                elif f == 7:
                    v[e, 4 * n + i] = v[e, 4 * n + i] + magnitude[e, i]
                elif f == 8:
                    v[e, 4 * n + i] = magnitude[e, i]
                elif f == 9:
                    v[e, 3 * n + i] = v[e, 3 * n + i] + magnitude[e, i]
                elif f == 10:
                    v[e, 3 * n + i] = magnitude[e, i]
        for i in range(n):
            h = v[e, 3 * n + i] % 360.0
            v[e, 3 * n + i] = 0.0 if h >= 360.0 else h
            if not math.isnan(prev[0, 0]) and not fresh[e]:
                turned = (v[e, 3 * n + i] - prev[e, i] + 180.0) % 360.0 - 180.0
                v[e, 2 * n + i] = v[e, 2 * n + i] + turned * rate_gain
        for k in range(v.shape[1]):
            v[e, k] = max(min(v[e, k], limits[2, k]), limits[1, k])
    return rng_m


def compiled_read(model, time_s, pose, wheel, sonar_m, visible, bearing_rad, faults, v, z, prev_compass, fresh=None):
    """``SensorModel.read``'s signature over the kernel."""
    n_env, n, sl = pose.shape[0], model.n, model.slices
    prev = np.full((1, 1), np.nan) if prev_compass is None else np.asarray(prev_compass, dtype=np.float64)
    fresh = np.zeros(n_env, bool) if fresh is None else fresh
    c = np.array([180.0 / math.pi, model._range_per_m, model.range_limit, model._rate_gain])
    limits = np.stack([model._scale, model._low, model._high])
    rng_m = _sensors(
        np.asarray(time_s, dtype=np.float64), pose, wheel, sonar_m, visible, bearing_rad,
        faults.code, faults.onset_s, faults.magnitude, v, z, prev, fresh, c, limits,
    )  # fmt: skip
    return Measurements(
        v[:, sl["enc"]].reshape(n_env, n, 2), v[:, sl["rate"]], v[:, sl["compass"]], v[:, sl["sonar"]],
        visible, v[:, sl["bearing"]].reshape(n_env, n, n), rng_m,
    )  # fmt: skip


def random_posterior(rng: np.random.Generator, n: int) -> tuple:
    floor = 1e-4
    log_prior = rng.uniform(math.log(floor), 0.0, (n, 8))
    log_likelihood = np.where(
        rng.random((n, 8)) < 0.5, rng.uniform(-1e4, 10.0, (n, 8)), rng.uniform(-5.0, 10.0, (n, 8))
    )
    return log_prior, log_likelihood, floor


def random_sensor_inputs(rng: np.random.Generator, model: SensorModel, n_env: int) -> tuple:
    """Readings' inputs for ``n_env`` teams, with a sensor or wheel fault on some robots, some started."""
    n, uniform = model.n, rng.uniform
    pose = np.stack([uniform(0, 4, (n_env, n)), uniform(0, 4, (n_env, n)), uniform(-7, 7, (n_env, n))], -1)
    visible = rng.random((n_env, n, n)) < 0.5
    code = np.where(rng.random((n_env, n)) < 0.5, rng.integers(0, len(FAULTS), (n_env, n)), -1).astype(np.int16)
    faults = FaultTable(code, np.where(code >= 0, uniform(0, 30, (n_env, n)), np.inf), uniform(-5, 360, (n_env, n)))
    prev = None if rng.random() < 0.1 else uniform(0, 360, (n_env, n))
    fresh = None if rng.random() < 0.5 else rng.random(n_env) < 0.2
    return (
        uniform(0, 30, n_env), pose, uniform(-25, 25, (n_env, n, 2)), uniform(0, 3, (n_env, n)), visible,
        np.where(visible, uniform(-0.6, 0.6, (n_env, n, n)), 0.0), faults,
        rng.standard_normal((n_env, model.size)), rng.standard_normal((n_env, n, n)), prev, fresh,
    )  # fmt: skip


def _copied(args: tuple) -> tuple:
    return tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args)


def random_state(rng: np.random.Generator, n_env: int) -> tuple:
    uniform = rng.uniform
    pose = np.stack([uniform(0.05, 3.95, (n_env, 3)), uniform(0.05, 3.95, (n_env, 3)), uniform(-4, 4, (n_env, 3))], -1)
    wheel = uniform(-10, 10, (n_env, 3, 2))
    u = np.where(rng.random((n_env, 3, 2)) < 0.1, 0.0, uniform(-10, 10, (n_env, 3, 2)))
    transmit = np.where(rng.random((n_env, 3, 2)) < 0.1, 0.4, 1.0)
    locked = rng.random((n_env, 3, 2)) < 0.05
    pillars = np.stack(
        [uniform(0.3, 3.7, (n_env, 3)), uniform(0.3, 3.7, (n_env, 3)), uniform(0.1, 0.3, (n_env, 3))], -1
    )
    mask = rng.random((n_env, 3)) < 0.9
    return pose, wheel, u, transmit, locked, POLE, ROBOT, ARENA, DT_S, pillar_limits(pillars, mask, ROBOT)


def equal(batches: int) -> dict:
    rng = np.random.default_rng(0)
    differ = blocked = 0
    for _ in range(batches):
        args = random_state(rng, 64)
        ours, theirs = kinematic_step(*args), compiled_step(*args)
        differ += sum(a.dtype != b.dtype or a.tobytes() != b.tobytes() for a, b in zip(ours, theirs))
        blocked += int(ours[2].sum())
    p_differ = floored = 0
    for _ in range(batches):
        args = random_posterior(rng, 768)
        ours, theirs = posterior_probabilities(*args), compiled_posterior(*args)
        p_differ += sum(a.dtype != b.dtype or a.tobytes() != b.tobytes() for a, b in zip(ours, theirs))
        floored += int((ours[0] == args[2]).sum())
    model = SensorModel(ROBOT, noise_preset("paper_layer1"), DT_S, 3)
    s_differ = faulty = 0
    for _ in range(batches):
        args = random_sensor_inputs(rng, model, 64)
        ours, theirs = model.read(*_copied(args)), compiled_read(model, *_copied(args))
        s_differ += sum(
            getattr(ours, f).tobytes() != getattr(theirs, f).tobytes()
            or getattr(ours, f).dtype != getattr(theirs, f).dtype
            for f in Measurements.__dataclass_fields__
        )
        faulty += int((args[6].code >= 0).sum())
    return {
        "kinematic": {"batches": batches, "outputs_differing": differ, "blocked_robots": blocked},
        "posterior": {"batches": batches, "outputs_differing": p_differ, "floored_entries": floored},
        "sensors": {"batches": batches, "outputs_differing": s_differ, "faulty_robots": faulty},
    }


def _best_us(f, args) -> float:
    return min(timeit.repeat(lambda: f(*args), number=200, repeat=3)) / 200 * 1e6


def speed() -> dict:
    rng = np.random.default_rng(1)
    out: dict = {"kinematic": {}, "posterior": {}, "sensors": {}}
    model = SensorModel(ROBOT, noise_preset("paper_layer1"), DT_S, 3)
    for n_env in (1, 256, 1024):
        args = random_sensor_inputs(rng, model, n_env)
        fresh_v = lambda f: lambda *a: f(*a[:7], a[7].copy(), *a[8:])  # noqa: E731 (v is read and written in place)
        t = _best_us(fresh_v(model.read), args), _best_us(fresh_v(lambda *a: compiled_read(model, *a)), args)
        out["sensors"][n_env] = {"numpy_us": t[0], "numba_us": t[1], "ratio": t[0] / t[1]}
        args = random_state(rng, n_env)
        t = _best_us(kinematic_step, args), _best_us(compiled_step, args)
        out["kinematic"][n_env] = {"numpy_us": t[0], "numba_us": t[1], "ratio": t[0] / t[1]}
        args = random_posterior(rng, 3 * n_env)
        t = _best_us(posterior_probabilities, args), _best_us(compiled_posterior, args)
        out["posterior"][n_env] = {"numpy_us": t[0], "numba_us": t[1], "ratio": t[0] / t[1]}
    return out


_LIBRARY_READ = SensorModel.read


def _kernel_read(self, *args, **kwargs):
    return compiled_read(self, *args, **kwargs)


def _patch(kinematic, posterior, read=_LIBRARY_READ) -> None:
    plants.kinematic_step = sim_batched.kinematic_step = kinematic
    bank.posterior_probabilities = posterior
    SensorModel.read = read


def in_env() -> dict:
    def both_layers():
        base = coopfdi_env.parallel_env(plant="kinematic")
        return coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(base, probe="auto"))

    spread = mpe2_spread()
    variants = {
        "library": (kinematic_step, posterior_probabilities),
        "kinematic kernel": (compiled_step, posterior_probabilities),
        "kinematic + posterior": (compiled_step, compiled_posterior),
        "all three kernels": (compiled_step, compiled_posterior, _kernel_read),
    }
    rates: dict[str, list[float]] = {name: [] for name in [*variants, "mpe2"]}
    try:
        for _ in range(3):  # interleaved, medians
            for name, parts in variants.items():
                _patch(*parts)
                rates[name].append(_time_parallel(both_layers(), 6000, 0))
            _patch(kinematic_step, posterior_probabilities)
            if spread is not None:
                rates["mpe2"].append(_time_parallel(spread[1].parallel_env(N=3, continuous_actions=True), 6000, 0))
    finally:
        _patch(kinematic_step, posterior_probabilities)
    med = {k: statistics.median(v) for k, v in rates.items() if v}
    traces = []  # the env with all three kernels is the library's env, step for step
    for parts in (variants["library"], variants["all three kernels"]):
        _patch(*parts)
        traces.append(_trace(both_layers(), 1500))
    _patch(kinematic_step, posterior_probabilities)
    med["same_trace"] = traces[0] == traces[1]
    same = med.pop("same_trace")
    out = {k: {"steps_per_s": v, "x_mpe2": v / med["mpe2"] if "mpe2" in med else None} for k, v in med.items()}
    return {"rates": out, "same_trace_with_all_kernels": bool(same)}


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batches", type=int, default=300)
    parser.add_argument("--json")
    args = parser.parse_args()
    compiled_step(*random_state(np.random.default_rng(2), 1))  # compile (or load the cache) before timing
    compiled_posterior(*random_posterior(np.random.default_rng(2), 3))
    warm = SensorModel(ROBOT, noise_preset("paper_layer1"), DT_S, 3)
    compiled_read(warm, *random_sensor_inputs(np.random.default_rng(2), warm, 1))
    result = {"equal": equal(args.batches), "speed": speed(), "env": in_env()}
    k, p = result["equal"]["kinematic"], result["equal"]["posterior"]
    print(f"kinematic step: {k['outputs_differing']} outputs differ over {k['batches']} batches of 64 teams", end=" ")
    print(f"({k['blocked_robots']} blocked robots)")
    print(f"posterior: {p['outputs_differing']} outputs differ over {p['batches']} batches of 768 robots", end=" ")
    print(f"({p['floored_entries']} entries on the floor)")
    for part, rows in result["speed"].items():
        for n_env, t in rows.items():
            print(
                f"{part:9s} E = {n_env:4d}: array code {t['numpy_us']:8.1f} us, numba {t['numba_us']:7.1f} us, x{t['ratio']:.1f}"
            )
    z = result["equal"]["sensors"]
    print(f"sensor model: {z['outputs_differing']} outputs differ over {z['batches']} batches of 64 teams", end=" ")
    print(f"({z['faulty_robots']} robots with a fault)")
    print(
        "the env with all three kernels gives the library's 1,500 steps:", result["env"]["same_trace_with_all_kernels"]
    )
    for name, t in result["env"]["rates"].items():
        label = "MPE2 simple_spread, N=3" if name == "mpe2" else f"scalar env, both layers, {name}"
        ratio = "" if t["x_mpe2"] is None else f"  {t['x_mpe2']:.2f} x MPE2"
        print(f"{label:44s} {t['steps_per_s']:7.0f} steps/s{ratio}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
