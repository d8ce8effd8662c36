"""BenchMARL's MAPPO on coopfdi's task or its option layer, through the shipped ``coopfdi_env.benchmarl``.

Needs the ``benchmarl`` extra, in an env of its own (docs/benchmarl.md; ``make`` builds
``.venv-benchmarl``)::

    .venv-benchmarl/bin/python examples/benchmarl_mappo.py --task options --quick

Logs go to BenchMARL's csv logger (no wandb) under ``--out`` (a new temporary folder if not
given): one ``scalars/<key>.csv`` per logged value, lines ``iteration,value``. At the end the
script reads them all back, prints the episode reward per iteration and exits 1 if any
logged value is NaN or infinite (or if a file holds no value).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

from benchmarl.algorithms import MappoConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig

from coopfdi_env.benchmarl import CoopfdiTask

REWARD_KEY = "collection_reward_episode_reward_mean"
"""The mean return of the episodes that ended in an iteration's batch (BenchMARL's ``collection/reward/...``)."""


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=[t.name.lower() for t in CoopfdiTask], default="task")
    parser.add_argument("--iterations", type=int, default=None, help="MAPPO iterations (default 20; 2 with --quick)")
    parser.add_argument(
        "--quick", action="store_true", help="a smoke run: 2 iterations of 120 frames, 60-step episodes, CPU"
    )
    parser.add_argument("--frames-per-batch", type=int, default=None, help="frames per iteration (default 1200)")
    parser.add_argument("--envs", type=int, default=None, help="envs collected from in turn (default 4)")
    parser.add_argument("--max-cycles", type=int, default=None, help="control steps per episode (the task's default)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="the log folder (default: a new temporary folder)")
    args = parser.parse_args(argv)
    quick = {"iterations": 2, "frames_per_batch": 120, "envs": 2, "max_cycles": 60}
    full = {"iterations": 20, "frames_per_batch": 1200, "envs": 4, "max_cycles": None}
    for key, value in (quick if args.quick else full).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    for key in ("iterations", "frames_per_batch", "envs"):
        if getattr(args, key) < 1:
            parser.error(f"--{key.replace('_', '-')}: expected a positive int, got {getattr(args, key)}")
    if args.frames_per_batch % args.envs:
        parser.error(f"--frames-per-batch ({args.frames_per_batch}) must be a multiple of --envs ({args.envs})")
    return args


def experiment_config(args: argparse.Namespace) -> ExperimentConfig:
    config = ExperimentConfig.get_from_yaml()  # BenchMARL's defaults, then a small CPU run
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    config.loggers = ["csv"]
    config.create_json = False
    config.render = False
    config.save_folder = str(args.out)
    config.max_n_iters = args.iterations
    config.max_n_frames = None
    config.on_policy_collected_frames_per_batch = args.frames_per_batch
    config.on_policy_n_envs_per_worker = args.envs
    config.on_policy_minibatch_size = min(config.on_policy_minibatch_size, args.frames_per_batch)
    config.on_policy_n_minibatch_iters = 1 if args.quick else 4
    config.evaluation_interval = args.frames_per_batch * (1 if args.quick else 5)
    config.evaluation_episodes = 1 if args.quick else 3
    config.checkpoint_interval = 0
    config.checkpoint_at_end = False
    return config


def read_scalars(folder: Path) -> dict[str, list[tuple[int, float]]]:
    """Every ``scalars/<key>.csv`` under ``folder``: ``{key: [(iteration, value), ...]}``."""
    scalars = {}
    for path in sorted(folder.rglob("scalars/*.csv")):
        rows = []
        for line in path.read_text().splitlines():
            if line.strip():
                step, value = line.split(",")
                rows.append((int(float(step)), float(value)))
        scalars[path.stem] = rows
    return scalars


def check_scalars(scalars: dict[str, list[tuple[int, float]]]) -> list[str]:
    """What is wrong with the logs (empty: nothing): no logs, no reward, an empty file, a NaN or inf."""
    problems = []
    if not scalars:
        problems.append("no scalars/*.csv logged")
    if REWARD_KEY not in scalars:
        problems.append(f"no {REWARD_KEY}.csv")
    for key, rows in scalars.items():
        if not rows:
            problems.append(f"{key}: no value")
        bad = [(step, value) for step, value in rows if not math.isfinite(value)]
        if bad:
            problems.append(f"{key}: not finite at (iteration, value) {bad}")
    return problems


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.out is None:
        args.out = Path(tempfile.mkdtemp(prefix="coopfdi_benchmarl_"))
    args.out.mkdir(parents=True, exist_ok=True)
    task_config = {} if args.max_cycles is None else {"max_cycles": args.max_cycles}
    task = CoopfdiTask[args.task.upper()].get_task(task_config)
    experiment = Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=args.seed,
        config=experiment_config(args),
    )
    start = time.perf_counter()
    experiment.run()
    print(f"coopfdi/{args.task}: {args.iterations} MAPPO iterations in {time.perf_counter() - start:.1f} s")
    print(f"logs: {experiment.folder_name}")

    scalars = read_scalars(Path(experiment.folder_name))
    for step, value in scalars.get(REWARD_KEY, []):
        print(f"  iteration {step}: episode reward mean {value:.3f}")
    problems = check_scalars(scalars)
    if problems:
        print("FAILED:", *problems, sep="\n  ", file=sys.stderr)
        return 1
    print(f"{len(scalars)} logged values, none NaN or infinite")
    return 0


if __name__ == "__main__":
    sys.exit(main())
