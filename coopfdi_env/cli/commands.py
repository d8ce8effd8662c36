"""The ``coopfdi`` command line: ``coopfdi demo``, ``bench``, ``reproduce``, ``sweep``, ``dataset``, ``score``,
``learned``.

Every subcommand is a function ``cmd_<name>(args)``; nothing is parsed at import.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .demo import SENSOR_MAGNITUDES, cmd_demo


def cmd_bench(args: argparse.Namespace) -> int:
    """Throughput of the envs beside MPE2 (benchmarks/throughput.py)."""
    from . import bench

    extra = ["--json", args.json] if args.json else []
    return bench.main(["--steps", str(args.steps), "--repeats", str(args.repeats), *extra])


def _int_at_least(minimum: int):
    """An argparse type: an int >= minimum, with a message naming what came."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an int >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an int >= {minimum}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1)
_seed = _int_at_least(0)


def _floats(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None
    if not values:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}")
    return values


def _names(text: str) -> list[str]:
    return [v.strip() for v in text.split(",") if v.strip() and v.strip() != "none"]


def _plants(choice: str) -> tuple[str, ...]:
    return ("pymunk", "kinematic") if choice == "both" else (choice,)


def _execution(args: argparse.Namespace):
    from coopfdi_env.runner import Execution

    if args.ray_address is not None and args.backend != "ray":
        raise ValueError(f"--ray-address: expected together with --backend ray, got --backend {args.backend}")
    return Execution(
        workers=args.workers,
        backend=args.backend,
        ray_address=args.ray_address,
        resume=args.resume,
        progress=not args.quiet,
        max_new_runs=args.stop_after,
    )


_CAMPAIGNS = "layer1,layer2,bumper,layer2_closed"  # reproduce's default --campaigns
_UNSEEN_CAMPAIGNS = "layer1"  # ... with --faults unseen (which runs the layer-1 campaign only)


def cmd_reproduce(args: argparse.Namespace) -> int:
    """The paper's simulation campaigns on each plant; results.json, report.md and figures in --out."""
    from coopfdi_env.runner import Interrupted, ReproduceConfig, reproduce
    from coopfdi_env.runner.config import CLOSED_RUNS, QUICK_CLOSED_RUNS, QUICK_PAIRWISE_DRAWS, QUICK_RUNS

    echo = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr))
    if args.scenario is not None:
        return _reproduce_scenario(args, echo)
    runs = args.runs if args.runs is not None else (QUICK_RUNS if args.quick else 1000)
    closed = args.closed_runs if args.closed_runs is not None else (QUICK_CLOSED_RUNS if args.quick else CLOSED_RUNS)
    draws = (
        args.pairwise_draws if args.pairwise_draws is not None else (QUICK_PAIRWISE_DRAWS if args.quick else 1_000_000)
    )
    config = ReproduceConfig(
        runs=runs,
        closed_runs=closed,
        plants=_plants(args.plant),
        seed=args.seed,
        detector=args.detector,
        compare=tuple(_names(args.compare)),
        campaigns=tuple(_names(args.campaigns or (_UNSEEN_CAMPAIGNS if args.faults == "unseen" else _CAMPAIGNS))),
        pairwise_draws=draws,
        figures=not args.no_figures,
        layer2_every_plant=args.layer2_every_plant,
        learned=args.learned,
        faults=args.faults,
    )
    execution = _execution(args)
    try:
        results = reproduce(config, execution, args.out, echo=echo)
    except Interrupted as err:
        print(f"coopfdi reproduce: {err}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(
            f"coopfdi reproduce: interrupted; the finished runs are in {Path(args.out) / 'runs.jsonl'}, "
            "continue with --resume",
            file=sys.stderr,
        )
        return 130
    out = Path(args.out)
    if not args.quiet:
        print((out / "report.md").read_text())
    ex = results["execution"]
    print(
        f"coopfdi reproduce: {ex['new_runs']} runs ({ex['resumed_runs']} resumed) in {ex['wall_s']:.1f} s; "
        f"wrote {out / 'results.json'}, {out / 'report.md'}, {out / 'runs.jsonl'}"
        + (f" and {len(results.get('figures', {}))} figures" if results.get("figures") else "")
    )
    return 0


def _reproduce_scenario(args: argparse.Namespace, echo) -> int:
    """``reproduce --scenario FILE``: the file's runs with both layers instead of the paper's campaigns
    (``coopfdi_env.runner.scenario``); --runs, --plant, --seed, --out, --quick and --quiet apply."""
    from coopfdi_env.runner.scenario import QUICK_SCENARIO_RUNS, SCENARIO_RUNS, report, run_scenario

    runs = args.runs if args.runs is not None else (QUICK_SCENARIO_RUNS if args.quick else SCENARIO_RUNS)
    try:
        result = run_scenario(args.scenario, runs, _plants(args.plant), args.seed, args.out, echo=echo)
    except (ValueError, TypeError) as err:
        print(f"coopfdi reproduce: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if not args.quiet:
        print(report(result))
    print(
        f"coopfdi reproduce: {len(result['runs'])} scenario runs; wrote {out / 'scenario.json'}, {out / 'scenario.md'}"
    )
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """Layer-1 false alarms against detection time over a grid of P_DT, P_IS and noise scales."""
    from coopfdi_env.runner import Interrupted
    from coopfdi_env.runner.sweep import SweepConfig, sweep

    runs = args.runs if args.runs is not None else (16 if args.quick else 200)
    kwargs = {}
    if args.quick:
        kwargs = dict(p_detect=(0.01, 0.2), p_isolate=(0.99,), noise_scales=(1.0, 2.0))
    for name in ("p_detect", "p_isolate", "noise_scales"):
        if getattr(args, name) is not None:
            kwargs[name] = tuple(getattr(args, name))
    config = SweepConfig(runs=runs, plant=args.plant, seed=args.seed, **kwargs)
    try:
        result = sweep(config, _execution(args), args.out, plot=not args.no_figures)
    except Interrupted as err:
        print(f"coopfdi sweep: {err}", file=sys.stderr)
        return 3
    out = Path(args.out)
    if not args.quiet:
        cols = (
            "noise_scale",
            "p_detect",
            "p_isolate",
            "runs",
            "false_alarms",
            "false_alarm_rate",
            "detection_time_s",
            "missed_detections",
            "correct_percent",
        )
        print(" ".join(f"{c:>17s}" for c in cols))
        for row in result["points"]:
            print(" ".join(f"{'-' if row[c] is None else row[c]!s:>17s}" for c in cols))
    print(
        f"coopfdi sweep: {len(result['points'])} points from {config.runs * len(config.noise_scales)} runs in "
        f"{result['execution']['wall_s']:.1f} s; wrote {out / 'sweep.csv'}, {out / 'sweep.json'}"
        + (f", {out / result['figure']}" if "figure" in result else "")
    )
    return 0


def cmd_dataset(args: argparse.Namespace) -> int:
    """Per-step logs of every robot of a frozen split, as Parquet, with its data card (docs/dataset.md)."""
    from coopfdi_env.runner.common import check_out_dir
    from coopfdi_env.runner.dataset import write_split

    out = check_out_dir(Path(args.out))
    entry = write_split(
        args.setting, args.split, out, episodes=args.episodes, workers=args.workers, scenario=args.scenario
    )
    print(
        f"coopfdi dataset: {entry['episodes']} episodes, {entry['rows']:,} rows, {entry['bytes']:,} bytes -> "
        f"{out / entry['file']} (sha256 {entry['sha256'][:16]}...); card: {out / 'card.md'}"
    )
    return 0


def cmd_score(args: argparse.Namespace) -> int:
    """Score a detector's per-step predictions against a dataset split's truth (docs/dataset.md)."""
    import json

    from coopfdi_env.runner.score import format_score, load_predictions, load_truth, score

    truth = load_truth(Path(args.data), args.split, args.setting)
    result = score(truth, load_predictions(Path(args.predictions)))
    result = {"setting": truth["setting"], "split": args.split, **result}
    print(format_score(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


def cmd_learned(args: argparse.Namespace) -> int:
    """A learned layer-1 detector (HistGradientBoosting on windowed features): train, predict, compare
    (docs/learned_detector.md)."""
    import json

    from coopfdi_env.runner import learned

    if args.action == "train":
        window = learned.WINDOW if args.window is None else args.window
        bundle = learned.train(
            Path(args.data), args.setting, window=window, seed=args.seed, episodes=args.episodes,
            shuffle_labels=args.shuffle_labels,
        )  # fmt: skip
        meta = learned.save_model(bundle, Path(args.out))
        s = bundle["settings"]
        print(
            f"coopfdi learned train: {s['train']['episodes']} train episodes ({s['train']['rows']:,} rows), fit "
            f"{s['fit_s']:.1f} s; rule {s['rule']} chosen on val ({s['rule_chosen_on']['objective'][0]} of "
            f"{s['rule_chosen_on']['episodes']} runs right) in {s['tune_s']:.1f} s -> {args.out}, {meta}"
        )
        return 0
    if args.action == "predict":
        pred = learned.predict(learned.load_model(Path(args.model)), Path(args.data), args.split, args.setting)
        path = learned.write_predictions(pred, Path(args.out))
        print(f"coopfdi learned predict: {len(pred['detected']):,} rows -> {path}")
        return 0
    result = learned.compare(
        Path(args.data), args.split, Path(args.model), Path(args.shuffled) if args.shuffled else None,
        args.setting or "layer1",
    )  # fmt: skip
    print(learned.format_compare(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return 0


def _add_execution(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=os.cpu_count() or 1,
        help="worker processes (local) or concurrent tasks (ray); default: the CPU count",
    )
    p.add_argument(
        "--backend",
        choices=["local", "ray", "batched"],
        default="local",
        help="local process pool, Ray tasks (pip install 'coopfdi-env[distributed]'), or batched: the layer-1 "
        "runs of the kinematic plant on the batched env, the rest in the local pool",
    )
    p.add_argument("--ray-address", default=None, help="an existing Ray cluster; default: start a local Ray")
    p.add_argument("--seed", type=_seed, default=0, help="base seed; run k is seeded from (seed, campaign, k)")
    p.add_argument("--resume", action="store_true", help="continue runs.jsonl in --out, skipping the runs it holds")
    p.add_argument("--quick", action="store_true", help="a handful of runs (for CI)")
    p.add_argument("--quiet", action="store_true", help="no progress bars, no tables: only the closing line")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--stop-after", type=int, default=None, help=argparse.SUPPRESS)  # tests: simulate an interruption


def build_parser() -> argparse.ArgumentParser:
    from coopfdi_env.sim.faults import FAULTS, SENSOR_FAULTS

    parser = argparse.ArgumentParser(prog="coopfdi", description="coopfdi: FDI benchmark for teams of mobile robots")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo",
        help="one seeded episode with both FDI layers on: video, probability plot, frame, summary",
        description=cmd_demo.__doc__,
    )
    demo.add_argument(
        "--seed",
        type=_seed,
        default=7,
        help="seed of the episode and of the meeting policy (default %(default)s: layer 1 isolates robot_1's "
        "wheel at 10.0 s, layer 2 robot_2's compass at 26.2 s)",
    )
    demo.add_argument("--plant", choices=["pymunk", "kinematic"], default="pymunk", help="default %(default)s")
    demo.add_argument(
        "--fault",
        choices=FAULTS,
        default="right_wheel_stuck",
        help="robot_1's fault, for layer 1 (default %(default)s)",
    )
    demo.add_argument("--onset-s", type=float, default=5.0, help="its onset, s (default %(default)s)")
    demo.add_argument("--magnitude", type=float, default=None, help="its magnitude where it has one (slips: traction)")
    demo.add_argument(
        "--sensor-fault",
        choices=(*SENSOR_FAULTS, "none"),
        default="compass_offset",
        help="robot_2's fault, for layer 2, or none (default %(default)s)",
    )
    demo.add_argument("--sensor-onset-s", type=float, default=2.0, help="its onset, s (default %(default)s)")
    demo.add_argument(
        "--sensor-magnitude",
        type=float,
        default=None,
        help="its magnitude, m (sonar) or deg (compass); default "
        + ", ".join(f"{v} for {k}" for k, v in SENSOR_MAGNITUDES.items()),
    )
    demo.add_argument(
        "--steps", type=_positive_int, default=300, help="episode length in steps of 0.1 s (default %(default)s)"
    )
    demo.add_argument(
        "--out",
        default="runs/demo",
        help="folder for the video, probabilities.png, frame.png and summary.json (default %(default)s)",
    )
    demo.add_argument(
        "--video",
        default=None,
        help="the video's path, .mp4 (H.264 through imageio-ffmpeg) or .gif (Pillow; every frame in memory "
        "until the end); default OUT/demo.mp4, 10 frames per second, real time",
    )
    demo.set_defaults(func=cmd_demo)
    bench = sub.add_parser("bench", help=cmd_bench.__doc__)
    bench.add_argument("--steps", type=int, default=20000)
    bench.add_argument("--repeats", type=int, default=3)
    bench.add_argument("--json", default=None, help="also write the figures to this JSON file")
    bench.set_defaults(func=cmd_bench)

    rep = sub.add_parser("reproduce", help=cmd_reproduce.__doc__, description=cmd_reproduce.__doc__)
    rep.add_argument(
        "--runs", type=_positive_int, default=None, help="runs per campaign and plant (default 1000; --quick: 24)"
    )
    rep.add_argument(
        "--closed-runs",
        type=_positive_int,
        default=None,
        help="runs of the closed-loop layer-2 campaign (default 400; --quick: 6; the full campaign: 1000)",
    )
    rep.add_argument(
        "--plant",
        choices=["pymunk", "kinematic", "both"],
        default="both",
        help="the physics plant, the kinematic reference plant, or both (default)",
    )
    rep.add_argument("--out", default="runs/reproduce", help="folder for results.json, report.md, runs.jsonl, figures")
    rep.add_argument(
        "--detector",
        default="bank",
        help="layer-1 detector of the main tables: bank, bank_posterior, cusum or module:Class "
        "(see coopfdi_env.fdi.detectors)",
    )
    rep.add_argument(
        "--compare",
        default="bank,cusum",
        help="more layer-1 detectors run on the same rollouts, comma-separated ('none': none)",
    )
    rep.add_argument(
        "--learned",
        default=None,
        metavar="MODEL",
        help="a model of coopfdi learned train: the layer-1 campaign runs it beside --detector and --compare, "
        "as the detector 'learned' (docs/learned_detector.md)",
    )
    rep.add_argument(
        "--campaigns",
        default=None,
        help=f"comma-separated subset of {_CAMPAIGNS} (default: all; with --faults unseen: layer1)",
    )
    rep.add_argument(
        "--faults",
        choices=["paper", "unseen"],
        default="paper",
        help="the layer-1 campaign's faults: the paper's M0..M7 (default), or those of the dataset's unseen "
        "split (incipient, intermittent, milder slips, two faults; the layer-1 campaign only; "
        "docs/learned_detector.md)",
    )
    rep.add_argument(
        "--pairwise-draws",
        type=_positive_int,
        default=None,
        help="synthetic healthy pairwise tests per sensor and sample count (default 10^6)",
    )
    rep.add_argument(
        "--layer2-every-plant",
        action="store_true",
        help="run layer 2 on every plant (its records do not depend on the plant)",
    )
    rep.add_argument(
        "--scenario",
        default=None,
        metavar="FILE.yml",
        help="instead of the paper's campaigns: --runs runs (default 20; --quick: 4) of this scenario file's "
        "faults and poses with both FDI layers, on each --plant; writes scenario.json and scenario.md "
        "(docs/faults.md)",
    )
    _add_execution(rep)
    rep.set_defaults(func=cmd_reproduce)

    sw = sub.add_parser("sweep", help=cmd_sweep.__doc__, description=cmd_sweep.__doc__)
    sw.add_argument(
        "--p-detect",
        dest="p_detect",
        type=_floats,
        default=None,
        help="P_DT values, comma-separated (default 0.001,0.01,0.05,0.2,0.5)",
    )
    sw.add_argument(
        "--p-isolate", dest="p_isolate", type=_floats, default=None, help="P_IS values (default 0.9,0.99,0.999)"
    )
    sw.add_argument(
        "--noise-scale",
        dest="noise_scales",
        type=_floats,
        default=None,
        help="scales of paper_layer1's encoder and rate noise (default 0.5,1,1.5,2)",
    )
    sw.add_argument("--runs", type=_positive_int, default=None, help="rollouts per noise scale (default 200)")
    sw.add_argument(
        "--plant",
        choices=["pymunk", "kinematic"],
        default="pymunk",
        help="default pymunk: model mismatch shows its false alarms there",
    )
    sw.add_argument("--out", default="runs/sweep", help="folder for sweep.csv, sweep.json, the plot")
    _add_execution(sw)
    sw.set_defaults(func=cmd_sweep)
    ds = sub.add_parser("dataset", help=cmd_dataset.__doc__, description=cmd_dataset.__doc__)
    ds.add_argument("--setting", choices=["layer1", "team"], required=True, help="one robot (layer 1) or the team")
    ds.add_argument("--split", choices=["train", "val", "test", "unseen"], required=True, help="a frozen seed block")
    ds.add_argument(
        "--episodes", type=_positive_int, default=None, help="the split's first N episodes (default: all of it)"
    )
    ds.add_argument(
        "--workers", type=_positive_int, default=os.cpu_count() or 1, help="worker processes (default: CPU count)"
    )
    ds.add_argument(
        "--scenario",
        default=None,
        metavar="FILE.yml",
        help="the episodes' faults, poses and length from this scenario file (docs/faults.md), the seeds from "
        "--split; writes SETTING-SPLIT-STEM.parquet (docs/dataset.md)",
    )
    ds.add_argument("--out", required=True, help="folder for SETTING-SPLIT.parquet, card.json, card.md")
    ds.set_defaults(func=cmd_dataset)
    sc = sub.add_parser("score", help=cmd_score.__doc__, description=cmd_score.__doc__)
    sc.add_argument(
        "predictions", help="Parquet or CSV: episode, robot, t (or step), detected, isolated (fault name or code)"
    )
    sc.add_argument("--split", choices=["train", "val", "test", "unseen"], required=True)
    sc.add_argument("--data", default="runs/dataset", help="the coopfdi dataset folder (default %(default)s)")
    sc.add_argument("--setting", choices=["layer1", "team"], default=None, help="needed if --data holds both")
    sc.add_argument("--json", default=None, help="also write the scores to this JSON file")
    sc.set_defaults(func=cmd_score)
    le = sub.add_parser("learned", help=cmd_learned.__doc__, description=cmd_learned.__doc__)
    la = le.add_subparsers(dest="action", required=True)
    lt = la.add_parser("train", help="fit on the train split, choose the decision rule on the val split")
    lt.add_argument("--data", default="runs/dataset", help="the coopfdi dataset folder, with train and val")
    lt.add_argument("--setting", choices=["layer1"], default="layer1")
    lt.add_argument(
        "--window", type=_positive_int, default=None, help="feature window, steps (default: the val choice, 5)"
    )
    lt.add_argument("--episodes", type=_positive_int, default=None, help="the train split's first N episodes")
    lt.add_argument("--seed", type=int, default=0, help="the classifier's random_state (default %(default)s)")
    lt.add_argument("--shuffle-labels", action="store_true", help="the baseline: labels permuted before the fit")
    lt.add_argument("--out", required=True, help="the model file (joblib); its settings go to OUT.json")
    lp = la.add_parser("predict", help="per-step predictions of a split, in the format of coopfdi score")
    lp.add_argument("model", help="a model written by coopfdi learned train")
    lp.add_argument("--data", default="runs/dataset")
    lp.add_argument("--split", choices=["train", "val", "test", "unseen"], required=True)
    lp.add_argument("--setting", choices=["layer1", "team"], default=None, help="default: the model's")
    lp.add_argument("--out", required=True, help="predictions, Parquet (.parquet) or CSV")
    lc = la.add_parser("compare", help="bank, CUSUM (replayed on the rows), learned (and shuffled) on one split")
    lc.add_argument("model", help="a model written by coopfdi learned train")
    lc.add_argument("--shuffled", default=None, help="the same pipeline's model trained with --shuffle-labels")
    lc.add_argument("--data", default="runs/dataset")
    lc.add_argument("--split", choices=["train", "val", "test", "unseen"], required=True)
    lc.add_argument("--setting", choices=["layer1", "team"], default=None)
    lc.add_argument("--json", default=None, help="also write the scores to this JSON file")
    le.set_defaults(func=cmd_learned)
    from .rl import add_subcommands as add_rl_subcommands

    add_rl_subcommands(sub)  # train, evaluate, compare (the RL baseline)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "steps", 1) < 1:
        parser.error(f"--steps: expected >= 1, got {args.steps}")
    for flag in ("onset_s", "sensor_onset_s"):
        if getattr(args, flag, 0.0) < 0:
            parser.error(f"--{flag.replace('_', '-')}: expected >= 0, got {getattr(args, flag)}")
    try:
        return args.func(args)
    except (ValueError, TypeError, ImportError) as err:  # bad input, or an optional package missing
        print(f"coopfdi {args.command}: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
