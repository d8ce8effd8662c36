"""Wall time of `coopfdi train` on the batched envs against the scalar envs, and whether the models are the same.

    python benchmarks/train_batched.py [--section coopfdi_options] [--timesteps N] [--seed 0]
        [--variants scalar,batched] [--together] [--reference agents/baselines/ppo-baseline] [--json out.json]

Each variant is one `coopfdi train` run in its own process, with the same section, timesteps and
seed: ``scalar`` (``--backend scalar``: one scalar env per team, the training as shipped before the
batch), ``batched`` (the default backend: the teams as one batch in the training process) and
``workers2`` (the batch split over two processes, ``--workers 2``). Reported per variant: the
training's own wall time (``train.json``, from the first rollout to the last update) and the
process's, and the ratio to ``scalar``'s. Then whether every variant's ``model.zip`` has the same
parameters as the first variant's, bit for bit, and as the ``--reference`` run's (default: the
shipped model of the option section), when that run had the same timesteps and seed (its
``train.json``; ``--timesteps`` defaults to the reference's, 540,000 for the shipped model).

``--together`` starts the variants at once (one per core on a 2-core machine: the first to finish
leaves the other the whole machine, which favours the slower run, so the ratio is a lower bound);
otherwise they run one after the other. These machines are shared and noisy: read the ratio of
the runs measured together.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = {"scalar": ["--backend", "scalar"], "batched": [], "workers2": ["--workers", "2"]}


def _params(run: Path) -> dict:
    from stable_baselines3 import PPO

    model = PPO.load(run / "model.zip", device="cpu")
    return {k: v.detach().numpy().copy() for k, v in model.policy.state_dict().items()}


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--section", default="coopfdi_options")
    ap.add_argument("--timesteps", type=int, default=None, help="default: the reference run's (else 270,000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variants", default="scalar,batched", help=f"comma-separated, of {', '.join(VARIANTS)}")
    ap.add_argument("--together", action="store_true", help="run the variants at once, not one after the other")
    ap.add_argument(
        "--reference", default="agents/baselines/ppo-baseline", help="a run folder to compare with ('' none)"
    )
    ap.add_argument("--out", default=None, help="folder for the runs (default: a temporary one)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    reference = json.loads((ROOT / args.reference / "train.json").read_text()) if args.reference else None
    if args.timesteps is None:
        args.timesteps = reference["timesteps"] if reference else 270_000
    names = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in names if v not in VARIANTS]
    if unknown or not names:
        ap.error(f"--variants: expected some of {', '.join(VARIANTS)}, got {args.variants!r}")
    out = Path(args.out or tempfile.mkdtemp(prefix="train_batched_"))
    coopfdi = str(Path(sys.executable).with_name("coopfdi"))
    procs, started, walls = {}, {}, {}
    for name in names:
        cmd = [coopfdi, "train", "--algo", "ppo", "--section", args.section, "--timesteps", str(args.timesteps)]
        cmd += ["--seed", str(args.seed), "--out", str(out / name), "--checkpoint-every", "0", "--no-progress-bar"]
        cmd += VARIANTS[name]
        print(" ".join(cmd[1:]), flush=True)
        started[name] = time.perf_counter()
        procs[name] = subprocess.Popen(cmd, cwd=ROOT)
        if not args.together:
            if procs[name].wait() != 0:
                raise SystemExit(f"{name}: coopfdi train failed")
            walls[name] = time.perf_counter() - started[name]
    while len(walls) < len(procs):  # each run's own end, in whatever order they finish
        for name, proc in procs.items():
            if name not in walls and proc.poll() is not None:
                if proc.returncode != 0:
                    raise SystemExit(f"{name}: coopfdi train failed")
                walls[name] = time.perf_counter() - started[name]
        time.sleep(0.5)
    rows = {}
    for name in names:
        train = json.loads((out / name / "train.json").read_text())
        rows[name] = {"train_wall_s": train["wall_time_s"], "process_wall_s": round(walls[name], 1)}
    base = rows[names[0]]["train_wall_s"]
    print(f"\n{args.section}, {args.timesteps} steps, seed {args.seed}, {'together' if args.together else 'in turn'}")
    print(f"{'variant':<10} {'train wall s':>12} {'process s':>10} {'x ' + names[0]:>10}")
    for name, r in rows.items():
        r["speedup"] = round(base / r["train_wall_s"], 2)
        print(f"{name:<10} {r['train_wall_s']:>12.1f} {r['process_wall_s']:>10.1f} {r['speedup']:>10.2f}")
    params = {name: _params(out / name) for name in names}
    same = {name: _same(params[names[0]], params[name]) for name in names}
    print("same parameters as " + names[0] + ": " + ", ".join(f"{n} {s}" for n, s in same.items()))
    ref = None
    if reference and (reference["timesteps"], reference["seed"]) == (args.timesteps, args.seed):
        ref_params = _params(ROOT / args.reference)
        ref = {name: _same(ref_params, params[name]) for name in names}
        print(f"same parameters as {args.reference}: " + ", ".join(f"{n} {s}" for n, s in ref.items()))
    elif reference:
        print(
            f"(not compared with {args.reference}: it ran {reference['timesteps']} timesteps, seed {reference['seed']})"
        )
    if args.json:
        Path(args.json).write_text(
            json.dumps({"args": vars(args), "runs": rows, "same_as_first": same, "same_as_reference": ref}, indent=2)
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
