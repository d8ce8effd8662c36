"""``coopfdi train``, ``coopfdi evaluate`` and ``coopfdi compare``: the RL baseline's subcommands.

``add_subcommands(subparsers)`` adds them to the ``coopfdi`` parser (:mod:`coopfdi_env.cli.commands`):
a bad argument exits with code 2 and a message naming what was expected.

* ``coopfdi train --algo ppo --timesteps N --seed S --out DIR [--section NAME]``: ``agents.ppo.train``
  (hyperparameters from a section of ``agents/hyperparams/ppo.yml``, config saved beside the model,
  checkpoints and resume points, a progress bar, TensorBoard logs when tensorboard is installed);
  ``coopfdi train --resume DIR`` goes on with a killed run.
* ``coopfdi evaluate --policy random|scripted|scripted-investigate|scripted-huddle|options-random|oracle|ppo-baseline|PATH --episodes N --seed S [--quick]
  [--workers W] [--json FILE] [--video DIR]``: N episodes of the task on seeds S .. S+N-1 (each seeds the env and the
  policy), the figures of ``coopfdi_env.task.summarise`` as JSON and a table; ``--video`` also writes
  each episode as a video.
* ``coopfdi compare A.json B.json [--resamples R] [--seed S] [--json FILE]``: two evaluate JSONs on
  the same seeds, A minus B with paired bootstrap intervals (``coopfdi_env.task.compare``).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import agents

POLICIES = (
    "random",
    "scripted",
    "scripted-investigate",
    "scripted-huddle",
    "options-random",
    "oracle",
    "ppo-baseline",
)
ALGOS = ("ppo",)
BASELINE_DIR = Path(agents.__file__).resolve().parent / "baselines" / "ppo-baseline"
SHIPPED = {"ppo-baseline": BASELINE_DIR}  # the shipped model: PPO from scratch on the option layer
QUICK_EPISODES = 3


# --------------------------------------------------------------------------------------------
# train
# --------------------------------------------------------------------------------------------


def cmd_train(args: argparse.Namespace) -> int:
    """Train an RL baseline on the active-diagnosis task (one policy shared by the robots)."""
    if args.resume is not None:
        given = [f"--{k.replace('_', '-')}" for k in ("timesteps", "out") if getattr(args, k) is not None]
        if given:
            _fail(args, f"--resume: the run's own arguments are used; drop {', '.join(given)}")
        from agents.ppo.train import resume

        try:
            out = resume(args.resume)
        except ValueError as exc:
            _fail(args, str(exc))
        info = json.loads((out / "train.json").read_text())
        print(f"coopfdi train: resumed {out}; {info['timesteps']} in all; model {out / 'model.zip'}")
        return 0
    for k in ("timesteps", "out"):
        if getattr(args, k) is None:
            _fail(args, f"--{k}: required (unless --resume RUN)")
    _check_int(args, "timesteps", 0)
    _check_int(args, "checkpoint_every", 0)
    if not 0 <= args.seed < 10**6:
        _fail(args, f"--seed: expected an int in [0, 1000000), got {args.seed}")
    if args.n_envs is not None:
        _check_int(args, "n_envs", 1)
    _check_int(args, "workers", 1)
    from agents.ppo.train import TrainArgs, train

    targs = TrainArgs(
        timesteps=args.timesteps,
        seed=args.seed,
        out=args.out,
        hyperparams=args.hyperparams,
        section=args.section,
        checkpoint_every=args.checkpoint_every,
        progress_bar=args.progress_bar,
        n_envs=args.n_envs,
        backend=args.backend,
        workers=args.workers,
    )
    out = train(targs)
    info = json.loads((out / "train.json").read_text())
    print(
        f"coopfdi train: ppo, {info['timesteps']} robot-steps in {info['wall_time_s']:.0f} s; "
        f"model {out / 'model.zip'}, config {out / 'config.yml'}"
    )
    return 0


# --------------------------------------------------------------------------------------------
# evaluate
# --------------------------------------------------------------------------------------------


def make_policy(spec: str, env, seed: int = 0):
    """A policy for the task's parallel env ``env`` from a ``--policy`` value."""
    if spec == "random":
        from agents.random_policy import RandomPolicy

        return RandomPolicy(env.action_space(env.possible_agents[0]), seed=seed)
    from agents.options import OPTION_POLICIES, make_option_policy
    from agents.scripted import VARIANTS, make_scripted

    if spec in VARIANTS:
        return make_scripted(spec, len(env.possible_agents), seed=seed)
    if spec in OPTION_POLICIES:
        return make_option_policy(spec, env, seed=seed)
    path = SHIPPED.get(spec, Path(spec))
    if not (path.is_file() and path.suffix == ".zip") and not (path / "model.zip").is_file():
        raise ValueError(
            f"--policy: expected one of {', '.join(POLICIES)}, or a path to a model .zip or a folder "
            f"holding model.zip, got {spec!r}"
        )
    from agents.ppo.policy import PPOPolicy

    return PPOPolicy.load(path, env.observation_space(env.possible_agents[0]))


def _run_seeds(spec: str, seeds: list[int], video: str | None = None) -> list:
    """The records of policy ``spec`` on each of ``seeds`` (one fresh env and policy; what a worker runs).

    Each episode resets the env and the policy from its own seed, so the records do not depend on
    how the seeds are split between workers. ``video``: a folder to write each episode to as
    ``<policy>-<seed>.mp4`` (the env's frames with the diagnosis panel; the records are the same)."""
    from coopfdi_env.task import make_task_parallel_env, run_episode

    env = make_task_parallel_env(render_mode="rgb_array" if video else None)
    policy = make_policy(spec, env, seeds[0])
    from .demo import _video_writer

    runs = []
    for s in seeds:
        if video is None:
            runs.append(run_episode(env, policy, s))
            continue
        writer = _video_writer(Path(video) / f"{Path(spec).stem}-{s}.mp4", env.metadata["render_fps"])()
        try:
            runs.append(run_episode(env, policy, s, frame=writer.append_data))
        finally:
            writer.close()
    env.close()
    return runs


def _worker_init(owner_pid: int, uses_torch: bool) -> None:
    """The worker ends with the process ``owner_pid`` that owns the pool; one thread of torch per
    worker process (the workers already fill the cores)."""
    from coopfdi_env._lifeline import die_with_parent

    die_with_parent(owner_pid)
    if uses_torch:
        import torch

        torch.set_num_threads(1)


def _torch_safe_pool_context():
    """forkserver where there is one, else the platform's default. Not fork, which the reproduce
    runner uses (``coopfdi_env.runner.execute``): the parent may hold torch's OpenMP thread pool,
    which a forked child that runs torch can hang on."""
    import multiprocessing

    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else None)


def evaluate(spec: str, episodes: int, seed: int, workers: int = 1, video: str | None = None) -> dict:
    """``episodes`` episodes of policy ``spec`` on seeds ``seed`` ..; the summary and every record.

    ``workers`` > 1 runs chunks of seeds in a process pool; the records are the same as with one.
    ``video``: a folder, each episode written there as a video (:func:`_run_seeds`)."""
    from coopfdi_env.task import summarise

    seeds = list(range(seed, seed + episodes))
    start = time.perf_counter()
    if workers == 1:
        runs = _run_seeds(spec, seeds, video)
    else:
        from concurrent.futures import ProcessPoolExecutor

        size = max(1, -(-episodes // (4 * workers)))  # about four chunks per worker, for balance
        chunks = [seeds[k : k + size] for k in range(0, episodes, size)]
        uses_torch = spec in SHIPPED or spec not in POLICIES  # a PPO model
        with ProcessPoolExecutor(
            max_workers=workers,
            mp_context=_torch_safe_pool_context(),
            initializer=_worker_init,
            initargs=(os.getpid(), uses_torch),
        ) as pool:
            runs = [
                run
                for part in pool.map(_run_seeds, [spec] * len(chunks), chunks, [video] * len(chunks))
                for run in part
            ]
    summary = summarise(runs)
    summary = {
        "policy": spec,
        "seeds": [seed, seed + episodes - 1],
        **summary,
        "wall_time_s": round(time.perf_counter() - start, 2),
        "records": [[r.as_dict() for r in ep] for ep in runs],
    }
    return summary


def _fmt(value, digits: int = 2, percent: bool = False) -> str:
    if value is None:
        return "-"
    return f"{100 * value:.0f} %" if percent else f"{value:.{digits}f}"


def _wrong_line(wrong: dict | None) -> str:
    if not wrong:
        return "sensor faults ended wrong: -"
    n = max(1, wrong["n"])
    parts = [
        ("never met after the onset", "never_met"),
        ("kind unknown", "kind_unknown"),
        ("suspect", "suspect"),
        ("with a layer-1 isolation beside", "layer1_beside"),
        ("other", "other"),
    ]
    line = f"of {wrong['n']} sensor faults, ended wrong: " + ", ".join(
        f"{label} {wrong[key]} ({100 * wrong[key] / n:.1f} %)" for label, key in parts
    )
    return line + f"; right, but an offset of unknown size: {wrong.get('offset_unsized', 0)}"


def format_table(summary: dict) -> str:
    """The summary as a plain-text table."""
    lines = [
        f"coopfdi evaluate: policy {summary['policy']}, {summary['episodes']} episodes, "
        f"seeds {summary['seeds'][0]}..{summary['seeds'][1]}",
        f"{'fault class':14s} {'n':>4s} {'accuracy':>9s} {'time to correct s':>18s} {'time to diagnosis s':>20s}",
    ]
    for cls, a in summary["accuracy"].items():
        t, censored = summary["time_to_correct_s"].get(cls), summary["time_to_diagnosis_s"].get(cls)
        lines.append(
            f"{cls:14s} {a['n']:4d} {_fmt(a['accuracy'], percent=True):>9s} {_fmt(t, 1):>18s} {_fmt(censored, 1):>20s}"
        )
    lines.append(
        f"{'all faults':14s} {sum(a['n'] for c, a in summary['accuracy'].items() if c != 'healthy'):4d} "
        f"{_fmt(summary['accuracy_faulty'], percent=True):>9s} "
        f"{_fmt(summary['time_to_correct_s']['overall'], 1):>18s} "
        f"{_fmt(summary['time_to_diagnosis_s']['overall'], 1):>20s}"
    )
    lines.append(
        "(time to correct: over the robots diagnosed right; time to diagnosis: over every faulty robot, "
        "an undiagnosed one counting until the episode's end)"
    )
    ret = summary["episode_return"]
    lines += [
        f"sensor faults isolated within the episode: {_fmt(summary['sensor_isolated'], percent=True)}; "
        f"their robot met every peer after the onset: {_fmt(summary.get('sensor_met_all_peers'), percent=True)}, "
        f"and of those isolated {_fmt(summary.get('sensor_isolated_met_all_peers'), percent=True)}, "
        f"right {_fmt(summary.get('sensor_accuracy_met_all_peers'), percent=True)}",
        _wrong_line(summary.get("sensor_wrong")),
        "layer 1 alone right (its isolation, whatever layer 2 adds): "
        + ", ".join(f"{cls} {_fmt(v, percent=True)}" for cls, v in summary["layer1_right"].items()),
        f"healthy sensors isolated as faulty (layer 2), per episode: "
        f"{summary['false_sensor_isolations_per_episode']:.2f}",
        f"collisions misdiagnosed as faults, per episode: {summary['collisions_misdiagnosed_per_episode']:.3f}",
        f"false alarms (layer-1 isolations before any fault began), per episode: "
        f"{summary['false_alarms_per_episode']:.2f}",
        f"episode return (team): {_fmt(ret['mean'])} +- {_fmt(ret['std'])}",
        f"per episode: {summary['probes_per_episode']:.1f} probes, {summary['collisions_per_episode']:.2f} "
        f"collisions, {summary['meetings_per_episode']:.1f} meetings "
        f"({summary['repeat_meetings_per_episode']:.1f} robot-meetings with the previous partner again)",
    ]
    return "\n".join(lines)


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Evaluate a policy on the active-diagnosis task: accuracy per fault class and more, as JSON and a table."""
    from coopfdi_env.task import DRAWN_SEED_LOW

    episodes = args.episodes if args.episodes is not None else (QUICK_EPISODES if args.quick else 200)
    if episodes < 1:
        _fail(args, f"--episodes: expected an int >= 1, got {episodes}")
    if not 0 <= args.seed <= DRAWN_SEED_LOW - episodes:
        _fail(
            args,
            f"--seed: expected an int in [0, {DRAWN_SEED_LOW - episodes}] (evaluation seeds lie below "
            f"{DRAWN_SEED_LOW}, the training range), got {args.seed}",
        )
    if args.policy not in POLICIES:
        path = Path(args.policy)
        if not (path.is_file() and path.suffix == ".zip") and not (path / "model.zip").is_file():
            _fail(
                args,
                f"--policy: expected one of {', '.join(POLICIES)}, or a path to a model .zip or a folder "
                f"holding model.zip, got {args.policy!r}",
            )
    _check_int(args, "workers", 1)
    if args.video is not None:
        from .demo import _video_writer

        try:
            _video_writer(Path(args.video) / "check.mp4", 10)  # the codec is there: fail before the episodes
        except (ImportError, ValueError) as exc:
            _fail(args, f"--video: {exc}")
        if Path(args.video).exists() and not Path(args.video).is_dir():
            _fail(args, f"--video: expected a folder for the videos, got the file {args.video!r}")
        Path(args.video).mkdir(parents=True, exist_ok=True)
    summary = evaluate(args.policy, episodes, args.seed, workers=min(args.workers, episodes), video=args.video)
    out = (
        Path(args.json)
        if args.json
        else Path("runs") / "evaluate" / f"{Path(args.policy).stem}-s{args.seed}-n{episodes}.json"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(summary, indent=1))
    print(format_table(summary))
    print(f"figures and every robot's record in {out}")
    return 0


# --------------------------------------------------------------------------------------------
# compare
# --------------------------------------------------------------------------------------------


def cmd_compare(args: argparse.Namespace) -> int:
    """Compare two `coopfdi evaluate` JSONs on the same seeds: A minus B, with paired bootstrap intervals."""
    from coopfdi_env.task.compare import compare, format_comparison

    _check_int(args, "resamples", 100)
    _check_int(args, "seed", 0)
    results = []
    for name, path in (("A", args.a), ("B", args.b)):
        try:
            results.append(json.loads(Path(path).read_text()))
        except (OSError, ValueError) as exc:
            _fail(args, f"{name}: expected a JSON file written by `coopfdi evaluate`, got {path!r} ({exc})")
    try:
        comparison = compare(*results, resamples=args.resamples, seed=args.seed)
    except (TypeError, ValueError) as exc:
        _fail(args, str(exc))
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(comparison, indent=1))
    print(format_comparison(comparison))
    return 0


# --------------------------------------------------------------------------------------------
# wiring
# --------------------------------------------------------------------------------------------


def _fail(args: argparse.Namespace, message: str):
    args._parser.error(message)  # exits with code 2


def _check_int(args: argparse.Namespace, name: str, minimum: int) -> None:
    value = getattr(args, name)
    if value < minimum:
        _fail(args, f"--{name.replace('_', '-')}: expected an int >= {minimum}, got {value}")


def add_subcommands(subparsers) -> None:
    """Add ``train``, ``evaluate`` and ``compare`` to the ``coopfdi`` parser's subparsers."""
    from agents.ppo.config import BACKENDS, HYPERPARAMS, SECTION

    train = subparsers.add_parser("train", help=cmd_train.__doc__, description=cmd_train.__doc__)
    train.add_argument("--algo", choices=ALGOS, default="ppo")
    train.add_argument(
        "--timesteps",
        type=int,
        default=None,
        help="robot-steps to train for (3 per team step; robot-decisions on the option layer; 0 saves the "
        "untrained network); required unless --resume",
    )
    train.add_argument("--seed", type=int, default=0)
    train.add_argument(
        "--out", default=None, help="run folder: model.zip, config.yml, checkpoints/, logs; required unless --resume"
    )
    train.add_argument(
        "--resume",
        metavar="RUN",
        default=None,
        help="go on with the killed run in folder RUN from its last resume point (its own arguments; "
        "the same model as the uninterrupted run, bit for bit)",
    )
    train.add_argument("--hyperparams", default=str(HYPERPARAMS), help="YAML file of hyperparameters")
    train.add_argument(
        "--section", default=SECTION, help=f"the YAML's section to use (default {SECTION}: the shipped baseline's)"
    )
    train.add_argument("--n-envs", type=int, default=None, help="parallel team envs (overrides the YAML)")
    train.add_argument(
        "--checkpoint-every", type=int, default=200_000, help="robot-steps between checkpoints (0: none)"
    )
    train.add_argument(
        "--backend",
        choices=BACKENDS,
        default=BACKENDS[0],
        help="training envs: the teams as one batch (default) or one scalar env per team; the same run bit for bit",
    )
    train.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes the batched envs are split over (at most --n-envs; the same run for any count)",
    )
    train.add_argument("--progress-bar", action=argparse.BooleanOptionalAction, default=True)
    train.set_defaults(func=cmd_train, _parser=train)

    ev = subparsers.add_parser("evaluate", help=cmd_evaluate.__doc__, description=cmd_evaluate.__doc__)
    ev.add_argument("--policy", required=True, help=f"{', '.join(POLICIES)}, or a model .zip / run folder")
    ev.add_argument("--episodes", type=int, default=None, help=f"episodes (default 200; {QUICK_EPISODES} with --quick)")
    ev.add_argument("--seed", type=int, default=0, help="first seed; episode k uses seed + k")
    ev.add_argument("--quick", action="store_true", help=f"{QUICK_EPISODES} episodes, for CI")
    ev.add_argument(
        "--workers", type=int, default=1, help="processes to run the episodes in (the records do not depend on it)"
    )
    ev.add_argument(
        "--json", default=None, help="write the figures here (default runs/evaluate/<policy>-s<seed>-n<N>.json)"
    )
    ev.add_argument(
        "--video",
        metavar="DIR",
        default=None,
        help="also write each episode to DIR as <policy>-<seed>.mp4, with the diagnosis panel (give few --episodes)",
    )
    ev.set_defaults(func=cmd_evaluate, _parser=ev)

    cmp = subparsers.add_parser("compare", help=cmd_compare.__doc__, description=cmd_compare.__doc__)
    cmp.add_argument("a", metavar="A.json", help="an evaluate JSON (A)")
    cmp.add_argument("b", metavar="B.json", help="an evaluate JSON of the same seeds (B)")
    cmp.add_argument("--resamples", type=int, default=4000, help="bootstrap resamples of the episodes")
    cmp.add_argument("--seed", type=int, default=0, help="the bootstrap's seed")
    cmp.add_argument("--json", default=None, help="also write the comparison here")
    cmp.set_defaults(func=cmd_compare, _parser=cmp)
