"""What a compiled kernel would give: ``kinematic_step`` as one numba loop, against the array code.

    pip install numba     # not a dependency of coopfdi: this script measures whether it should be
    python benchmarks/compiled_kinematic.py [--batches 300] [--json out.json]

Issue 20's last two bars (3x VMAS at E = 256, the scalar env with both layers at 1.5x MPE2) are
out of reach of NumPy array code: at E = 1 a NumPy call costs 1-2 us whatever it computes, and the
step makes about 300 of them (docs/batched.md). This script measures one part, the kinematic
plant's step, written as a loop over teams and robots that numba compiles, with the array code's
arithmetic in the array code's order:

1. **Equal?** On ``--batches`` random batches of 64 teams (poses anywhere in the arena, wheels
   at random with some locked or slipping, pillars masked at random, so that many robots are
   blocked), the kernel's pose, wheel speeds and blocked flags against
   ``coopfdi_env.sim.arrays.kinematic_step``'s, byte for byte.
2. **Faster?** ``timeit`` of both at E = 1, 256 and 1,024 (best of 3 x 200 calls).
3. **In the env?** The scalar env with both layers (kinematic plant) and MPE2 ``simple_spread``,
   timed as ``benchmarks/batched.py`` times them, with the library's ``kinematic_step`` and then
   with the kernel in its place (patched in this process only).

The kernel here is a measurement, not a second implementation for the library: adopting numba
would mean replacing the array code with it (one implementation), a decision for the team.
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
import coopfdi_env.sim.batched as sim_batched
import coopfdi_env.sim.plants as plants
from coopfdi_env.cli.bench import _time_parallel, mpe2_spread
from coopfdi_env.sim.arrays import kinematic_step
from coopfdi_env.sim.config import ArenaParams, RobotParams
from coopfdi_env.sim.dynamics import motor_pole

ROBOT, ARENA, DT_S = RobotParams(), ArenaParams(), 0.1
POLE = motor_pole(DT_S, ROBOT.motor_time_constant_s)


@numba.njit(cache=True)
def _kernel(pose, wheel, u, transmit, locked, pole, wheel_r, axle, rad, width, height, dt, pillars, pillar_mask):
    n_env, n, n_pillars = pose.shape[0], pose.shape[1], pillars.shape[1]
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
                if (
                    pillar_mask[e, p]
                    and math.hypot(x - pillars[e, p, 0], y - pillars[e, p, 1]) < rad + pillars[e, p, 2]
                ):
                    ok = False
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


def compiled_step(pose, wheel, u, transmit, locked, pole, robot, arena, dt_s, pillars, pillar_mask):
    """``kinematic_step``'s signature over the kernel."""
    return _kernel(
        pose, wheel, u, transmit, locked, pole, robot.wheel_radius_m, robot.axle_length_m, robot.body_radius_m,
        arena.width_m, arena.height_m, dt_s, pillars, pillar_mask,
    )  # fmt: skip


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
    return pose, wheel, u, transmit, locked, POLE, ROBOT, ARENA, DT_S, pillars, mask


def equal(batches: int) -> dict:
    rng = np.random.default_rng(0)
    differ = blocked = 0
    for _ in range(batches):
        args = random_state(rng, 64)
        ours, theirs = kinematic_step(*args), compiled_step(*args)
        differ += sum(a.dtype != b.dtype or a.tobytes() != b.tobytes() for a, b in zip(ours, theirs))
        blocked += int(ours[2].sum())
    return {"batches": batches, "outputs_differing": differ, "blocked_robots": blocked}


def speed() -> dict:
    rng = np.random.default_rng(1)
    out = {}
    for n_env in (1, 256, 1024):
        args = random_state(rng, n_env)
        t = [
            min(timeit.repeat(lambda f=f, a=args: f(*a), number=200, repeat=3)) / 200 * 1e6
            for f in (kinematic_step, compiled_step)
        ]
        out[n_env] = {"numpy_us": t[0], "numba_us": t[1], "ratio": t[0] / t[1]}
    return out


def in_env() -> dict:
    def both_layers():
        base = coopfdi_env.parallel_env(plant="kinematic")
        return coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(base, probe="auto"))

    spread = mpe2_spread()
    rates: dict[str, list[float]] = {"library": [], "compiled": [], "mpe2": []}
    for _ in range(3):  # interleaved, medians
        for name, step in (("library", kinematic_step), ("compiled", compiled_step)):
            plants.kinematic_step = sim_batched.kinematic_step = step
            rates[name].append(_time_parallel(both_layers(), 6000, 0))
        plants.kinematic_step = sim_batched.kinematic_step = kinematic_step
        if spread is not None:
            rates["mpe2"].append(_time_parallel(spread[1].parallel_env(N=3, continuous_actions=True), 6000, 0))
    med = {k: statistics.median(v) for k, v in rates.items() if v}
    return {k: {"steps_per_s": v, "x_mpe2": v / med["mpe2"] if "mpe2" in med else None} for k, v in med.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batches", type=int, default=300)
    parser.add_argument("--json")
    args = parser.parse_args()
    compiled_step(*random_state(np.random.default_rng(2), 1))  # compile (or load the cache) before timing
    result = {"equal": equal(args.batches), "speed": speed(), "env": in_env()}
    e = result["equal"]
    print(
        f"equal: {e['outputs_differing']} outputs differ over {e['batches']} batches of 64 teams ({e['blocked_robots']} blocked robots)"
    )
    for n_env, s in result["speed"].items():
        print(f"E = {n_env:5d}: array code {s['numpy_us']:8.1f} us, numba {s['numba_us']:7.1f} us, x{s['ratio']:.1f}")
    labels = {"library": "scalar env, both layers, the array code", "compiled": "scalar env, both layers, the kernel"}
    for name, s in result["env"].items():
        ratio = "" if s["x_mpe2"] is None else f"  {s['x_mpe2']:.2f} x MPE2"
        print(f"{labels.get(name, 'MPE2 simple_spread, N=3'):42s} {s['steps_per_s']:7.0f} steps/s{ratio}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
