"""The ``coopfdi`` command line: ``coopfdi demo``, ``coopfdi bench``.

Every subcommand is a function ``cmd_<name>(args)``; nothing is parsed at import.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def cmd_demo(args: argparse.Namespace) -> int:
    """One seeded episode: a wandering team, an injected fault, a summary and a rendered frame."""
    import numpy as np

    import coopfdi_env
    from agents.wander import WanderPolicy
    from coopfdi_env.render import save_png

    faults = [{"agent": "robot_1", "fault": args.fault, "onset_s": args.onset_s}]
    if args.magnitude is not None:
        faults[0]["magnitude"] = args.magnitude
    env = coopfdi_env.parallel_env(plant=args.plant, render_mode="rgb_array", max_cycles=args.steps)
    obs, infos = env.reset(seed=args.seed, options={"faults": faults})
    policy = WanderPolicy(n_agents=len(env.possible_agents), seed=args.seed)
    start = env.sim.plant.pose.copy()
    path = np.zeros(len(env.possible_agents))
    collisions = np.zeros(len(env.possible_agents), dtype=int)
    frame_step = min(args.steps, max(1, int(round((args.onset_s + 3.0) / env.sim.dt_s))))
    frame = None
    step = 0
    while env.agents:
        before = env.sim.plant.pose[:, :2].copy()
        obs, _, _, _, infos = env.step(policy(obs))
        step += 1
        path += np.hypot(*(env.sim.plant.pose[:, :2] - before).T)
        collisions += [infos[a]["truth"]["in_collision"] for a in env.possible_agents]
        if step == frame_step:
            frame = env.render()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_png(frame, out / "frame.png")
    summary = {
        "seed": args.seed,
        "plant": args.plant,
        "steps": step,
        "time_s": round(env.sim.time_s, 3),
        "frame": str(out / "frame.png"),
        "frame_time_s": round(frame_step * env.sim.dt_s, 3),
        "robots": {
            a: {
                "fault": infos[a]["truth"]["fault"],
                "onset_s": infos[a]["truth"]["onset_s"],
                "path_m": round(float(path[i]), 3),
                "net_displacement_m": round(float(np.hypot(*(env.sim.plant.pose[i, :2] - start[i, :2]))), 3),
                "steps_in_collision": int(collisions[i]),
                "last_observation": [round(float(v), 3) for v in obs[a]] if a in obs else None,
            }
            for i, a in enumerate(env.possible_agents)
        },
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    env.close()
    print(f"coopfdi demo: seed {args.seed}, {args.plant} plant, {step} steps ({summary['time_s']} s)")
    print(f"{'robot':8s} {'fault':20s} {'onset s':>8s} {'path m':>7s} {'net m':>6s} {'coll. steps':>11s}")
    for a, r in summary["robots"].items():
        onset = "-" if r["onset_s"] is None else f"{r['onset_s']:.1f}"
        print(f"{a:8s} {str(r['fault'] or 'healthy'):20s} {onset:>8s} {r['path_m']:7.2f} "
              f"{r['net_displacement_m']:6.2f} {r['steps_in_collision']:11d}")
    print(f"frame at t = {summary['frame_time_s']} s written to {summary['frame']}; summary in {out / 'summary.json'}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Throughput of the envs beside MPE2 (benchmarks/throughput.py)."""
    from coopfdi_env import bench

    extra = ["--json", args.json] if args.json else []
    return bench.main(["--steps", str(args.steps), "--repeats", str(args.repeats), *extra])


def build_parser() -> argparse.ArgumentParser:
    from coopfdi_env.faults import FAULTS

    parser = argparse.ArgumentParser(prog="coopfdi", description="coopfdi: FDI benchmark for teams of mobile robots")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help=cmd_demo.__doc__)
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--plant", choices=["pymunk", "kinematic"], default="pymunk")
    demo.add_argument("--fault", choices=FAULTS, default="right_wheel_stuck", help="fault injected on robot_1")
    demo.add_argument("--onset-s", type=float, default=5.0)
    demo.add_argument("--magnitude", type=float, default=None)
    demo.add_argument("--steps", type=int, default=300, help="episode length in steps of 0.1 s")
    demo.add_argument("--out", default="runs/demo", help="folder for frame.png and summary.json")
    demo.set_defaults(func=cmd_demo)
    bench = sub.add_parser("bench", help=cmd_bench.__doc__)
    bench.add_argument("--steps", type=int, default=20000)
    bench.add_argument("--repeats", type=int, default=3)
    bench.add_argument("--json", default=None, help="also write the figures to this JSON file")
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "steps", 1) < 1:
        parser.error(f"--steps: expected >= 1, got {args.steps}")
    if getattr(args, "onset_s", 0.0) < 0:
        parser.error(f"--onset-s: expected >= 0, got {args.onset_s}")
    try:
        return args.func(args)
    except (ValueError, TypeError) as err:
        print(f"coopfdi {args.command}: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
