"""PPO (stable-baselines3) on the active-diagnosis task, one policy shared by the three robots.

In the manner of CleanRL's single-file scripts: :class:`TrainArgs` holds the arguments (one
docstring per field), :func:`train` seeds once, builds the env, trains and saves. The
hyperparameters live in ``agents/hyperparams/ppo.yml`` (rl-baselines3-zoo style); the section
used, with the arguments, is saved as ``config.yml`` beside the model. ``coopfdi train --algo
ppo`` and ``python -m agents.ppo.train`` are the ways in.

Parameter sharing: every robot of every team is one sub-env of the training VecEnv
(:mod:`~agents.ppo.vec`), so one network drives the three robots from each robot's own
observation. Observations are scaled to [-1, 1] by the observation space's bounds
(:func:`~agents.ppo.vec.scale_obs`; fixed, so no statistics to save); ``frame_stack`` > 1 stacks
the last observations (SB3's ``VecFrameStack``; :class:`~agents.ppo.vec.FrameStack` does the same
at evaluation). Training episodes are seeded from ``coopfdi_env.task.DRAWN_SEED_LOW`` up, a range
disjoint from evaluation seeds.

The YAML's sections (docs/rl_baseline.md has what each gave):

* ``coopfdi_options`` (the shipped baseline, ``ppo-baseline``): PPO from scratch on the option
  layer (``options:``; ``coopfdi_env.task.options.ParallelTeamOptions``): every 1 s each robot chooses
  one of seven closed-loop behaviours; ``maskable: true`` trains sb3-contrib's ``MaskablePPO``
  with the option layer's action masks. No scripted policy at run time, no cloning.
* ``coopfdi_options_central``: the same with a centralised critic (``central_critic: true``;
  :mod:`~agents.ppo.central`).
* ``coopfdi_task_clone``: PPO on wheel speeds after behaviour cloning of the scripted policy
  (:func:`~agents.ppo.cloning.warm_start`), the cloning loss kept in every gradient step
  (``warm_start.bc_coef``; :class:`~agents.ppo.cloning.BCAnchoredAdam`).

A run folder holds ``model.zip`` (the final policy; SB3's zip with the option layer's settings and
whether it is a MaskablePPO in ``coopfdi.json``, :mod:`~agents.ppo.saved`), ``warm_start.zip`` (the policy cloned from
the scripted one before PPO, when the YAML asks for a warm start), ``config.yml``, ``checkpoints/``,
``progress.csv`` (SB3's logger: rollout/ep_rew_mean is the mean return per robot over the last
100 episodes), ``learning_curve.png`` (from that CSV, when matplotlib is installed),
``tensorboard/`` when tensorboard is installed, and ``train.json`` (wall time, steps). On the
batched backend a resume point is written at the start of every rollout (:mod:`~agents.ppo.resume`):
``coopfdi train --resume RUN`` goes on from it to the uninterrupted run's model, bit for bit.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import torch
import yaml
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed

from coopfdi_env.task.options import OptionParams

from .callbacks import Checkpoint, FirstSeeds, TqdmProgress
from .central import CentralCriticPolicy
from .cloning import BCAnchoredAdam, warm_start
from .config import (
    PPO_KEYS,
    WARM_START_KEYS,
    TrainArgs,
    env_kwargs_from,
    load_hyperparams,
    options_config,
    training_seed,
)
from .resume import ResumePoint, latest_resume_point, load_resume_point
from .saved import ModelInfo, save_model
from .vec import make_vec_env

__all__ = [
    "train",
    "resume",
    "RunPlan",
    "plan_run",
    "open_fresh_run",
    "reopen_run",
    "open_logger",
    "algorithm",
    "build_model",
    "training_callbacks",
    "run_warm_start",
    "learn_fresh",
    "learn_resumed",
    "finish_run",
    "plot_learning_curve",
    "main",
]


def _tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def resume(run: str | Path) -> Path:
    """Go on with the killed run in folder ``run`` from its last resume point
    (:mod:`~agents.ppo.resume`), with its saved arguments and hyperparameters, to its end; the
    model equals the uninterrupted run's, bit for bit. Returns the run folder."""
    run = Path(run)
    saved_file = run / "config.yml"
    if not saved_file.is_file():
        raise ValueError(f"--resume: expected a run folder holding config.yml, got {str(run)!r}")
    point = latest_resume_point(run)
    if point is None:
        raise ValueError(
            f"--resume: {str(run)!r} has no resume point yet (checkpoints/resume.json; one is written at the "
            "start of every rollout after the first): train it again from the start"
        )
    saved = yaml.safe_load(saved_file.read_text())
    fields = {f.name for f in dataclasses.fields(TrainArgs) if f.init}
    args = TrainArgs(**{k: v for k, v in saved["args"].items() if k in fields})
    return train(args, config=saved["hyperparams"], resume_from=point)


# ------------------------------------------------------------------------------------------------
# The run, phase by phase. train() calls them in this order; each phase's docstring is its contract.
# The modes: a fresh run or a resumed one (resume_from), on the batched or the scalar training envs
# (args.backend), plain PPO or MaskablePPO (maskable), with or without a centralised critic
# (central_critic) and a warm start (warm_start.episodes).
# ------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class RunPlan:
    """A YAML section read and checked (:func:`plan_run`): what the run builds."""

    n_envs: int
    """Team envs in the training VecEnv (``--n-envs`` over the section's ``n_envs``, default 8)."""
    frame_stack: int
    """Observations stacked per input (1: none)."""
    env_kwargs: dict
    """``make_task_parallel_env`` keywords for training (rewards, faults as objects)."""
    warm: dict
    """The ``warm_start`` keys (empty: no warm start)."""
    options: dict | None
    """``OptionParams`` keywords: train on the option layer; None: on the task's wheel speeds."""
    central: bool
    """A centralised critic (:mod:`~agents.ppo.central`); option layer only."""
    maskable: bool
    """sb3-contrib's ``MaskablePPO`` with the option layer's action masks; option layer only."""
    policy: str
    """SB3's policy name (``MlpPolicy``); replaced by ``CentralCriticPolicy`` with ``central``."""
    policy_kwargs: dict
    """SB3's ``policy_kwargs``, ``activation_fn`` as a torch class."""
    ppo_kwargs: dict
    """The other PPO keywords of the section (n_steps, batch_size, gamma, ...)."""

    @property
    def info(self) -> ModelInfo:
        """What the run's model files carry beside SB3's own (:mod:`~agents.ppo.saved`)."""
        return ModelInfo(option_params=self.options, masked=self.maskable)


def plan_run(args: TrainArgs, config: dict) -> RunPlan:
    """Check ``args.timesteps`` and ``args.seed`` and read the section ``config``; a ``ValueError``
    names the bad argument or key. Nothing is built, seeded or written."""
    if isinstance(args.timesteps, bool) or not isinstance(args.timesteps, int) or args.timesteps < 0:
        raise ValueError(f"timesteps: expected an int >= 0 (0: save the untrained network), got {args.timesteps!r}")
    if isinstance(args.seed, bool) or not isinstance(args.seed, int) or not 0 <= args.seed < 10**6:
        raise ValueError(f"seed: expected an int in [0, 1000000), got {args.seed!r}")
    n_envs = int(args.n_envs if args.n_envs is not None else config.get("n_envs", 8))
    if n_envs < 1:
        raise ValueError(f"n_envs: expected an int >= 1, got {n_envs!r}")
    frame_stack = config.get("frame_stack", 1)
    if isinstance(frame_stack, bool) or not isinstance(frame_stack, int) or frame_stack < 1:
        raise ValueError(f"hyperparams [{args.section}] frame_stack: expected an int >= 1, got {frame_stack!r}")
    env_kwargs = env_kwargs_from(config)
    warm = dict(config.get("warm_start") or {})
    if set(warm) - WARM_START_KEYS:
        raise ValueError(
            f"hyperparams [{args.section}] warm_start: unknown key(s) {sorted(set(warm) - WARM_START_KEYS)}; "
            f"expected some of {sorted(WARM_START_KEYS)}"
        )
    options = options_config(config.get("options"), args.section)
    central = bool(config.get("central_critic", False))
    maskable = bool(config.get("maskable", False))
    if maskable and (options is None or central):
        raise ValueError(
            f"hyperparams [{args.section}] maskable: only on the option layer (options: ...), without central_critic"
        )
    if central and options is None:
        raise ValueError(f"hyperparams [{args.section}] central_critic: only with the option layer (options: ...)")
    ppo_kwargs = {k: v for k, v in config.items() if k in PPO_KEYS}
    policy = ppo_kwargs.pop("policy", "MlpPolicy")
    pk = dict(ppo_kwargs.pop("policy_kwargs", {}) or {})
    if isinstance(pk.get("activation_fn"), str):
        pk["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[pk["activation_fn"]]
    return RunPlan(n_envs, frame_stack, env_kwargs, warm, options, central, maskable, policy, pk, ppo_kwargs)


def open_fresh_run(args: TrainArgs, plan: RunPlan, config: dict, out: Path) -> None:
    """A fresh run: name it (``args.run_name``: seed and start time) and write ``out/config.yml``
    (the arguments, the section, the team envs), replacing a run there."""
    args.run_name = f"coopfdi_task__ppo__s{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    saved = {
        "args": dataclasses.asdict(args),
        "algo": "ppo",
        "section": args.section,
        "hyperparams": config,
        "n_envs": plan.n_envs,
    }
    (out / "config.yml").write_text(yaml.safe_dump(saved, sort_keys=False))


def reopen_run(args: TrainArgs, plan: RunPlan, out: Path) -> None:
    """A resumed run: take its name from ``out/config.yml`` (left as it is). Only runs on the batched
    backend (the scalar envs keep no snapshot) and without a warm start resume: ``ValueError`` else."""
    args.run_name = yaml.safe_load((out / "config.yml").read_text())["args"]["run_name"]
    if args.backend != "batched":
        raise ValueError("--resume: runs on the batched backend only (the scalar envs keep no snapshot)")
    if plan.warm.get("episodes"):
        raise ValueError("--resume: not for a section with a warm start (warm_start.episodes); train it again")


def open_logger(out: Path, run_name: str, resuming: bool):
    """SB3's logger for the run: CSV, and TensorBoard when it is installed (then in
    ``out/tensorboard/<run_name>``). Returns ``(logger, log_dir, earlier)``: ``earlier`` is a resumed
    run's progress.csv as the killed run left it (SB3 rewrites the file), else None."""
    formats = ["csv"] + (["tensorboard"] if _tensorboard_available() else [])
    log_dir = out / "tensorboard" / run_name if "tensorboard" in formats else out
    earlier = log_dir / "progress.csv"
    earlier = earlier.read_text() if resuming and earlier.is_file() else None
    return configure(str(log_dir), formats), log_dir, earlier


def algorithm(plan: RunPlan) -> type:
    """The algorithm class: sb3-contrib's ``MaskablePPO`` with ``maskable`` (the option layer's action
    masks, ``OptionDriver.action_masks``, reach it through the VecEnv's ``env_method``), else SB3's ``PPO``."""
    if plan.maskable:
        from sb3_contrib import MaskablePPO

        return MaskablePPO
    return PPO


def build_model(args: TrainArgs, plan: RunPlan, venv):
    """The model as the section says, on ``venv`` (the training VecEnv of :func:`make_vec_env`), seeded
    by ``args.seed``; then ``venv`` is seeded again with the training range's first seed (``PPO(seed=)``
    seeds it with the bare seed). With ``central`` the policy is ``CentralCriticPolicy``, its actor
    reading the robot's own share of each team observation. Consumes torch's generator (the initial
    network): call it at the same point of every run."""
    policy, pk = plan.policy, dict(plan.policy_kwargs)
    if plan.central:  # the actor reads the robot's own decision-level observation, the critic the team's
        policy = CentralCriticPolicy
        team = venv.venv  # the VecTeamObs inside VecMonitor
        pk["local_dim"] = team.observation_space.shape[0] // team.n
    model = algorithm(plan)(policy, venv, seed=args.seed, device="cpu", verbose=0, policy_kwargs=pk, **plan.ppo_kwargs)
    venv.seed(training_seed(args.seed))  # after PPO(seed=...), which seeds the env with the bare seed
    return model


def training_callbacks(
    args: TrainArgs, plan: RunPlan, out: Path, venv, first_seeds: FirstSeeds, point_extra
) -> CallbackList:
    """The run's callbacks: ``first_seeds``; on the batched backend a resume point at every rollout
    (``point_extra()`` what else it keeps; the scalar envs keep no snapshot, so no resume there);
    a checkpoint every ``args.checkpoint_every`` robot-steps (0: none), each with ``plan.info``; the
    progress bar."""
    callbacks = [first_seeds]
    if args.backend == "batched":  # the batched env keeps a snapshot: a resume point per rollout
        callbacks.append(ResumePoint(out / "checkpoints", point_extra))
    if args.checkpoint_every:
        callbacks.append(
            Checkpoint(
                max(1, args.checkpoint_every // venv.num_envs), out / "checkpoints", plan.info, name_prefix="ppo"
            )
        )
    if args.progress_bar:
        callbacks.append(TqdmProgress(args.timesteps))
    return CallbackList(callbacks)


def run_warm_start(args: TrainArgs, plan: RunPlan, model, out: Path) -> dict | None:
    """With ``warm_start.episodes`` (a fresh run): clone the scripted policy into ``model``
    (:func:`~agents.ppo.cloning.warm_start`), save it as ``out/warm_start.zip``, and with ``bc_coef``
    keep the cloning loss in every PPO step (:class:`~agents.ppo.cloning.BCAnchoredAdam`). Returns the
    warm start's figures (None without one)."""
    warm = plan.warm
    if not warm.get("episodes"):
        return None
    figures, demos = warm_start(
        model,
        plan.env_kwargs,
        args.seed,
        warm["episodes"],
        warm.get("epochs", 10),
        warm.get("batch_size", 1024),
        warm.get("learning_rate", 1e-3),
        warm.get("probe_weight", 10.0),
        warm.get("dagger_rounds", 0),
        warm.get("dagger_episodes", 50),
        plan.frame_stack,
    )
    save_model(model, out / "warm_start.zip", plan.info)  # the cloned policy before PPO, for comparison
    if warm.get("bc_coef"):
        model.policy.optimizer = BCAnchoredAdam.for_policy(
            model.policy, demos, warm["bc_coef"], warm.get("batch_size", 1024), args.seed
        )
    return figures


def learn_fresh(model, timesteps: int, callbacks: CallbackList) -> None:
    """A fresh run's PPO: ``timesteps`` robot-steps (robot-decisions on the option layer); 0 trains
    nothing and leaves the network as initialised from the seed (the "untrained" comparison)."""
    if timesteps:
        model.learn(total_timesteps=timesteps, callback=callbacks)


def learn_resumed(model, timesteps: int, callbacks: CallbackList) -> None:
    """A resumed run's PPO: from the resume point loaded into ``model`` on to ``timesteps`` in all,
    counting on from it (``reset_num_timesteps=False``): the uninterrupted run's updates, bit for bit."""
    if timesteps > model.num_timesteps:
        model.learn(
            total_timesteps=timesteps - model.num_timesteps,
            callback=callbacks,
            reset_num_timesteps=False,
        )


def finish_run(
    args: TrainArgs, plan: RunPlan, model, venv, logger, out: Path, record: dict, resumed_at: int | None
) -> None:
    """Write the run's results: ``out/model.zip`` (with ``plan.info``, :func:`~agents.ppo.saved.save_model`), then (``venv`` and ``logger`` closed)
    ``progress.csv`` (for a resumed run, the killed run's rows up to ``resumed_at`` timesteps, then the
    resumed run's: ``record["earlier"]`` is the CSV as the killed run left it in ``record["log_dir"]``),
    ``train.json`` (``record``'s wall time, first seeds and warm-start figures) and the learning curve."""
    save_model(model, out / "model.zip", plan.info)
    venv.close()
    logger.close()
    if record["earlier"] is not None:  # the killed run's rows up to the resume point, then the resumed run's
        _join_progress(record["log_dir"] / "progress.csv", record["earlier"], resumed_at)
    csv = out / "progress.csv"
    if not csv.exists():  # with tensorboard on, the csv sits in the run's log folder
        found = sorted((out / "tensorboard").glob("*/progress.csv"))
        if found:
            csv.write_text(found[-1].read_text())
    (out / "train.json").write_text(
        json.dumps(
            {
                "run_name": args.run_name,
                "wall_time_s": round(record["wall_time_s"], 1),
                "timesteps": int(model.num_timesteps),
                "seed": args.seed,
                "first_episode_seeds": record["first_episode_seeds"],
                "warm_start": record["warm_start"],
            },
            indent=2,
        )
    )
    unit = (
        f"robot-decisions ({OptionParams(**plan.options).decision_steps} steps each)"
        if plan.options is not None
        else "robot-steps"
    )
    plot_learning_curve(csv, out / "learning_curve.png", unit)


def train(args: TrainArgs, config: dict | None = None, resume_from: Path | None = None) -> Path:
    """Train PPO as ``args`` and the YAML say (or ``config``, a section already read); returns the run
    folder. ``resume_from``: a resume point of this run to go on from (:func:`resume`).

    The phases, in order (each function's docstring is its contract): :func:`plan_run`; seeding
    (torch threads, SB3's ``set_random_seed``); :func:`open_fresh_run` or :func:`reopen_run`; the
    training VecEnv (:func:`~agents.ppo.vec.make_vec_env`: batched or scalar); :func:`open_logger`;
    :func:`build_model` (PPO or MaskablePPO); for a resumed run the resume point
    (:func:`~agents.ppo.resume.load_resume_point`); :func:`training_callbacks`;
    :func:`run_warm_start`; :func:`learn_fresh` or :func:`learn_resumed`; :func:`finish_run`."""
    if config is None:
        config = load_hyperparams(args.hyperparams, args.section)
    plan = plan_run(args, config)
    # --- seeding: one block ---
    torch.set_num_threads(int(args.threads))
    set_random_seed(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if resume_from is None:
        open_fresh_run(args, plan, config, out)
    else:
        reopen_run(args, plan, out)
    venv = make_vec_env(
        plan.n_envs,
        args.seed,
        plan.env_kwargs,
        plan.frame_stack,
        options=plan.options,
        team_obs=plan.central,
        backend=args.backend,
        workers=args.workers,
    )
    logger, log_dir, earlier = open_logger(out, args.run_name, resuming=resume_from is not None)
    model = build_model(args, plan, venv)
    model.set_logger(logger)
    resumed = None if resume_from is None else load_resume_point(model, resume_from)
    point_steps = model.num_timesteps
    first_seeds = FirstSeeds(None if resumed is None else resumed["first_episode_seeds"])
    before = 0.0 if resumed is None else resumed["wall_time_s"]  # the killed run's training time

    def point_extra() -> dict:
        return {"first_episode_seeds": first_seeds.seeds, "wall_time_s": before + time.perf_counter() - start}

    callbacks = training_callbacks(args, plan, out, venv, first_seeds, point_extra)
    start = time.perf_counter()
    if resumed is None:
        warm_figures = run_warm_start(args, plan, model, out)
        learn_fresh(model, args.timesteps, callbacks)
    else:
        warm_figures = None
        learn_resumed(model, args.timesteps, callbacks)
    record = {
        "wall_time_s": before + time.perf_counter() - start,
        "first_episode_seeds": first_seeds.seeds,
        "warm_start": warm_figures,
        "log_dir": log_dir,
        "earlier": earlier,
    }
    finish_run(args, plan, model, venv, logger, out, record, point_steps if resumed is not None else None)
    return out


def _join_progress(csv: Path, earlier: str, steps: int) -> None:
    """``csv`` (SB3's progress.csv of a resumed run) preceded by the killed run's rows ``earlier`` up to
    ``steps`` timesteps (its later rows were trained again). Joined by column name: SB3 orders the
    columns as a set, so two processes may write them in different orders."""
    import csv as csvlib
    import io

    old = csvlib.DictReader(io.StringIO(earlier))
    new = csvlib.DictReader(io.StringIO(csv.read_text()))
    old_rows, new_rows = list(old), list(new)
    key = "time/total_timesteps"
    if not new.fieldnames or key not in (old.fieldnames or []):
        return
    fields = list(new.fieldnames) + [f for f in old.fieldnames if f not in new.fieldnames]
    kept = [r for r in old_rows if r.get(key) and float(r[key]) <= steps]
    out = io.StringIO()
    writer = csvlib.DictWriter(out, fieldnames=fields, lineterminator="\n")
    writer.writeheader()
    writer.writerows(kept + new_rows)
    csv.write_text(out.getvalue())


def plot_learning_curve(csv: Path, png: Path, unit: str = "robot-steps") -> bool:
    """Mean episode return per robot against ``unit`` (SB3's timesteps), from SB3's progress.csv; False without matplotlib."""
    import csv as csvlib

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    if not Path(csv).exists():
        return False
    with open(csv) as fh:
        rows = [r for r in csvlib.DictReader(fh) if r.get("rollout/ep_rew_mean")]
    if not rows:
        return False
    steps = [float(r["time/total_timesteps"]) for r in rows]
    ret = [float(r["rollout/ep_rew_mean"]) for r in rows]
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=100)
    ax.plot(steps, ret)
    ax.set_xlabel(unit)
    ax.set_ylabel("training return per robot")
    ax.set_title(
        "PPO on the active-diagnosis task: training reward\n(the training env's reward; mean of the last 100 episodes)",
        fontsize=10,
    )
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png)
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.ppo.train", description=__doc__.splitlines()[0])
    for f in dataclasses.fields(TrainArgs):
        if not f.init:
            continue
        kind = type(f.default) if f.default is not None else int
        if kind is bool:
            parser.add_argument(
                f"--{f.name.replace('_', '-')}", action=argparse.BooleanOptionalAction, default=f.default
            )
        else:
            parser.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=f.default)
    ns = parser.parse_args(argv)
    out = train(TrainArgs(**vars(ns)))
    print(f"model saved to {out / 'model.zip'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
