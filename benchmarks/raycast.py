"""Time the sonar and the camera: raycast's numba kernels against chipmunk's queries team by team, in one run.

    python benchmarks/raycast.py [--sizes 1 16 256 1024] [--repeats 7] [--json out.json] [--quick]

For each batch size E: E teams of 3 robots in the default arena (4 m x 4 m, 3 pillars), each its
own drawn pillars and collision-free poses with random headings. Timed with ``timeit`` (the number
of calls from ``Timer.autorange``, best of ``--repeats``): ``raycast.sonar`` + ``raycast.camera``
on the batch, against ``Geometry.sonar`` + ``Geometry.camera`` (chipmunk's
``cpSpaceSegmentQueryFirst``) for each team in turn, each team's pymunk space built beforehand as
``tests/sim/test_raycast.py`` builds it. Both read the same bytes (checked here too); the ratio,
measured in the same process, is the number to compare, since absolute figures drift on a shared
machine.

Then the kernels' start-up in fresh processes: the first with an empty numba cache
(``NUMBA_CACHE_DIR`` a new temporary folder), the second on that cache. The kernels compile at
their first call, so the figure is the first ``raycast.sonar`` + ``raycast.camera`` call after
importing ``coopfdi_env`` (whose FDI kernels, compiled or loaded at import, have started numba's
compiler by then): compiled in the first process, loaded from the cache in the second; the second
call, for scale.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import timeit

import numpy as np
import pymunk

from coopfdi_env.sim import raycast
from coopfdi_env.sim.config import ArenaParams, RobotParams
from coopfdi_env.sim.world import Geometry, build_space, make_layout, sample_poses

ROBOT, ARENA = RobotParams(), ArenaParams()
N_ROBOTS = 3

_STARTUP = r"""
import json, sys, time
import numpy
import coopfdi_env.sim.raycast as raycast
from coopfdi_env.sim.config import ArenaParams, RobotParams
pose = numpy.array([[[1.0, 1.0, 0.3], [2.0, 1.5, 2.0], [3.0, 3.0, -1.0]]])
pillars, mask = numpy.array([[[2.0, 3.0, 0.2]]]), numpy.array([[True]])
out = {}
for call in ("first_call_s", "second_call_s"):
    t = time.perf_counter()
    raycast.sonar(pose, pillars, mask, ArenaParams(), RobotParams())
    raycast.camera(pose, pillars, mask, RobotParams())
    out[call] = time.perf_counter() - t
sys.stdout.write(json.dumps(out))
"""


def _geometry(layout, poses: np.ndarray) -> Geometry:
    """Chipmunk's geometry of one team: the arena's space and one kinematic disc per robot (group i + 1)."""
    space = build_space(ARENA, layout)
    shapes = []
    for i, (x, y, phi) in enumerate(poses.tolist()):
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position, body.angle = (x, y), phi
        shape = pymunk.Circle(body, ROBOT.body_radius_m)
        shape.filter = pymunk.ShapeFilter(group=i + 1)
        space.add(body, shape)
        shapes.append(shape)
    return Geometry(space, shapes, ROBOT)


def _best_us(fn, repeats: int) -> float:
    """Best of ``repeats`` timeit repeats, microseconds per call."""
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    return min(timer.repeat(repeat=repeats, number=number)) / number * 1e6


def time_size(n_env: int, repeats: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    layouts = [make_layout(ARENA, rng) for _ in range(n_env)]
    pose = np.stack([sample_poses(rng, N_ROBOTS, layout, ARENA, ROBOT) for layout in layouts])
    pillars, mask = raycast.pillar_arrays(layouts)
    teams = [(_geometry(layout, p), p) for layout, p in zip(layouts, pose)]

    def kernels():
        return raycast.sonar(pose, pillars, mask, ARENA, ROBOT), *raycast.camera(pose, pillars, mask, ROBOT)

    def chipmunk():
        sonar = [g.sonar(p) for g, p in teams]
        views = [g.camera(p) for g, p in teams]
        return np.stack(sonar), np.stack([v[0] for v in views]), np.stack([v[1] for v in views])

    identical = all(a.tobytes() == b.tobytes() and a.dtype == b.dtype for a, b in zip(kernels(), chipmunk()))
    k_us, c_us = _best_us(kernels, repeats), _best_us(chipmunk, repeats)
    return {"teams": n_env, "kernels_us": k_us, "chipmunk_us": c_us, "ratio": c_us / k_us, "identical": identical}


def _startup(cache_dir: str) -> dict:
    """One fresh process on ``cache_dir``: raycast's first and second sonar + camera calls, seconds."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    env.pop("NUMBA_DISABLE_JIT", None)
    run = subprocess.run([sys.executable, "-c", _STARTUP], env=env, capture_output=True, text=True)
    if run.returncode:
        raise RuntimeError(run.stderr)
    return json.loads(run.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 256, 1024], help="batch sizes E (teams)")
    parser.add_argument("--repeats", type=int, default=7, help="timeit repeats; the best is kept (default 7)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    parser.add_argument("--quick", action="store_true", help="a short run: E = 1 and 16, 2 repeats")
    args = parser.parse_args()
    sizes, repeats = ([1, 16], 2) if args.quick else (args.sizes, args.repeats)

    res: dict = {"sizes": [], "command": " ".join(["python", "benchmarks/raycast.py", *sys.argv[1:]])}
    print(f"{'E':>6} {'kernels us':>12} {'chipmunk us':>12} {'ratio':>7}  identical")
    for n_env in sizes:
        row = time_size(n_env, repeats, args.seed)
        res["sizes"].append(row)
        print(
            f"{n_env:>6} {row['kernels_us']:>12.1f} {row['chipmunk_us']:>12.1f} {row['ratio']:>6.1f}x  {row['identical']}"
        )
    with tempfile.TemporaryDirectory() as cache_dir:
        res["compile"], res["from_cache"] = _startup(cache_dir), _startup(cache_dir)
        res["cache_files"] = sorted(os.listdir(cache_dir))  # one folder per source tree (numba's layout)
    for key, what in (("compile", "empty cache, compiled"), ("from_cache", "loaded from the cache")):
        r = res[key]
        print(f"start-up, {what}: first call {r['first_call_s']:.3f} s, second {r['second_call_s'] * 1e6:.0f} us")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(res, fh, indent=2)


if __name__ == "__main__":
    main()
