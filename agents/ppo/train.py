"""PPO (stable-baselines3) on the active-diagnosis task, one policy shared by the three robots.

In the manner of CleanRL's single-file scripts: :class:`TrainArgs` holds the arguments (one
docstring per field), :func:`train` seeds once, builds the env, trains and saves. The
hyperparameters live in ``agents/hyperparams/ppo.yml`` (rl-baselines3-zoo style); the section
used, with the arguments, is saved as ``config.yml`` beside the model. ``coopfdi train --algo
ppo`` and ``python -m agents.ppo.train`` are the ways in.

Parameter sharing: every robot of every parallel env is one sub-env of a
:class:`~coopfdi_env.vec.ParallelVecEnv`, so one network drives the three robots from each
robot's own observation. Observations are scaled to [-1, 1] by the observation space's bounds
(:func:`~agents.ppo.vec.scale_obs`; fixed, so no statistics to save), and the last ``frame_stack`` of them are
stacked (SB3's ``VecFrameStack``; :class:`~agents.ppo.vec.FrameStack` does the same at evaluation): the scripted
policy's probe rule counts three steps of alarm, which one observation cannot show. Training
episodes are seeded from ``coopfdi_env.task.DRAWN_SEED_LOW`` up, a range disjoint from
evaluation seeds.

Ways to start from the scripted policy, one per YAML section:

* ``coopfdi_task`` (the shipped baseline): **residual** PPO (``residual: {base:
  scripted-huddle}``; ``agents.residual``). The policy's action is added to that scripted
  variant's (``agents.scripted.VARIANTS``), which it also sees; the action mean's last layer
  starts at zero, so training starts exactly at the base behaviour, and for the first
  ``critic_warmup`` robot-steps only the critic learns (:class:`~agents.ppo.callbacks.CriticWarmup`), so the first
  actor updates follow a fitted critic. It explores with gSDE (SB3's ``use_sde``), whose noise
  columns ``residual.log_std`` sets per action component. The base's name is saved in the model
  (``residual_base``), for :class:`~agents.ppo.policy.PPOPolicy`.
* ``coopfdi_task_plain_base``: the same over the plain scripted policy (shipped until 2026-12-13).
* ``coopfdi_task_step_noise``: the same over the plain scripted policy with per-step Gaussian
  noise (``residual.log_std``: one log-std per action component) and rollouts of 256 steps.
* ``coopfdi_task_clone``: behaviour cloning of the scripted policy (:func:`~agents.ppo.cloning.warm_start`), then
  PPO with the cloning loss kept in every gradient step (``warm_start.bc_coef``;
  :class:`~agents.ppo.cloning.BCAnchoredAdam`); the policy acts from observations alone.

A run folder holds ``model.zip`` (the final policy), ``warm_start.zip`` (the policy cloned from
the scripted one before PPO, when the YAML asks for a warm start), ``config.yml``, ``checkpoints/``,
``progress.csv`` (SB3's logger: rollout/ep_rew_mean is the mean return per robot over the last
100 episodes), ``learning_curve.png`` (from that CSV, when matplotlib is installed),
``tensorboard/`` when tensorboard is installed, and ``train.json`` (wall time, steps).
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
from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed

from coopfdi_env.task.options import OptionParams

from .callbacks import CriticWarmup, FirstSeeds, TqdmProgress
from .central import CentralCriticPolicy
from .cloning import BCAnchoredAdam, warm_start
from .config import (
    PPO_KEYS,
    WARM_START_KEYS,
    TrainArgs,
    env_kwargs_from,
    load_hyperparams,
    options_config,
    residual_config,
    training_seed,
)
from .vec import make_vec_env

__all__ = ["train", "plot_learning_curve", "start_residual", "main"]


def start_residual(policy, log_std) -> None:
    """A residual policy starts as the scripted one: the action mean's layer zeroed (mean 0 everywhere);
    ``log_std`` per component (exploration: small on the wheels, larger on the probe request).

    With gSDE (``use_sde``) the noise is ``latent(s) @ W``, W drawn per rollout (or every
    ``sde_sample_freq`` steps) with one log-std per entry: ``log_std`` then sets W's columns (needs
    ``policy_kwargs.full_std``, the default), and the action noise's std is exp(log_std) x |latent(s)|."""
    with torch.no_grad():
        policy.action_net.weight.zero_()
        policy.action_net.bias.zero_()
        if log_std is not None:
            if policy.log_std.shape[-1] != len(log_std):
                raise ValueError(
                    f"residual.log_std: expected one log-std column per action component "
                    f"(gSDE needs policy_kwargs.full_std: true), got log-std shape "
                    f"{tuple(policy.log_std.shape)}"
                )
            policy.log_std.copy_(torch.as_tensor(log_std, dtype=policy.log_std.dtype).expand_as(policy.log_std))


def _tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def train(args: TrainArgs) -> Path:
    """Train PPO as ``args`` and the YAML say; returns the run folder."""
    if isinstance(args.timesteps, bool) or not isinstance(args.timesteps, int) or args.timesteps < 0:
        raise ValueError(f"timesteps: expected an int >= 0 (0: save the untrained network), got {args.timesteps!r}")
    if isinstance(args.seed, bool) or not isinstance(args.seed, int) or not 0 <= args.seed < 10**6:
        raise ValueError(f"seed: expected an int in [0, 1000000), got {args.seed!r}")
    config = load_hyperparams(args.hyperparams, args.section)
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
    residual = residual_config(config.get("residual"), args.section)
    options = options_config(config.get("options"), args.section)
    central = bool(config.get("central_critic", False))
    if central and options is None:
        raise ValueError(f"hyperparams [{args.section}] central_critic: only with the option layer (options: ...)")
    if residual and warm.get("episodes"):
        raise ValueError(
            f"hyperparams [{args.section}]: residual and warm_start.episodes exclude each other "
            "(a residual policy starts as the scripted one; there is nothing to clone)"
        )
    ppo_kwargs = {k: v for k, v in config.items() if k in PPO_KEYS}
    policy = ppo_kwargs.pop("policy", "MlpPolicy")
    pk = dict(ppo_kwargs.pop("policy_kwargs", {}) or {})
    if isinstance(pk.get("activation_fn"), str):
        pk["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[pk["activation_fn"]]

    # --- seeding: one block ---
    torch.set_num_threads(int(args.threads))
    set_random_seed(args.seed)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    args.run_name = f"coopfdi_task__ppo__s{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    saved = {
        "args": dataclasses.asdict(args),
        "algo": "ppo",
        "section": args.section,
        "hyperparams": config,
        "n_envs": n_envs,
    }
    (out / "config.yml").write_text(yaml.safe_dump(saved, sort_keys=False))

    venv = make_vec_env(
        n_envs,
        args.seed,
        env_kwargs,
        frame_stack,
        residual=residual and residual["base"],
        options=options,
        team_obs=central,
        backend=args.backend,
        workers=args.workers,
    )
    if central:  # the actor reads the robot's own decision-level observation, the critic the team's
        policy = CentralCriticPolicy
        team = venv.venv  # the VecTeamObs inside VecMonitor
        pk["local_dim"] = team.observation_space.shape[0] // team.n
    formats = ["csv"] + (["tensorboard"] if _tensorboard_available() else [])
    logger = configure(str(out / "tensorboard" / args.run_name) if "tensorboard" in formats else str(out), formats)
    model = PPO(policy, venv, seed=args.seed, device="cpu", verbose=0, policy_kwargs=pk, **ppo_kwargs)
    venv.seed(training_seed(args.seed))  # after PPO(seed=...), which seeds the env with the bare seed
    if residual:
        start_residual(model.policy, residual.get("log_std"))
        model.residual_base = residual["base"]  # saved in model.zip: PPOPolicy runs the same base
    if options is not None:
        model.option_params = options  # saved in model.zip: PPOPolicy runs the same option layer
    model.set_logger(logger)
    first_seeds = FirstSeeds()
    callbacks = [first_seeds]
    if args.checkpoint_every:
        callbacks.append(
            CheckpointCallback(
                max(1, args.checkpoint_every // venv.num_envs), str(out / "checkpoints"), name_prefix="ppo"
            )
        )
    if args.progress_bar:
        callbacks.append(TqdmProgress(args.timesteps))
    if residual and residual.get("critic_warmup"):
        callbacks.append(CriticWarmup(residual["critic_warmup"]))
    start = time.perf_counter()
    warm_figures = None
    if warm.get("episodes"):
        warm_figures, demos = warm_start(
            model,
            env_kwargs,
            args.seed,
            warm["episodes"],
            warm.get("epochs", 10),
            warm.get("batch_size", 1024),
            warm.get("learning_rate", 1e-3),
            warm.get("probe_weight", 10.0),
            warm.get("dagger_rounds", 0),
            warm.get("dagger_episodes", 50),
            frame_stack,
        )
        model.save(out / "warm_start.zip")  # the cloned policy before PPO, for comparison
        if warm.get("bc_coef"):
            model.policy.optimizer = BCAnchoredAdam.for_policy(
                model.policy, demos, warm["bc_coef"], warm.get("batch_size", 1024), args.seed
            )
    if args.timesteps:  # 0: the network as initialised from the seed, saved as is (the "untrained" comparison)
        model.learn(total_timesteps=args.timesteps, callback=CallbackList(callbacks))
    wall = time.perf_counter() - start
    model.save(out / "model.zip")
    venv.close()
    csv = out / "progress.csv"
    if not csv.exists():  # with tensorboard on, the csv sits in the run's log folder
        found = sorted((out / "tensorboard").glob("*/progress.csv"))
        if found:
            csv.write_text(found[-1].read_text())
    (out / "train.json").write_text(
        json.dumps(
            {
                "run_name": args.run_name,
                "wall_time_s": round(wall, 1),
                "timesteps": int(model.num_timesteps),
                "seed": args.seed,
                "first_episode_seeds": first_seeds.seeds,
                "warm_start": warm_figures,
            },
            indent=2,
        )
    )
    unit = (
        f"robot-decisions ({OptionParams(**options).decision_steps} steps each)"
        if options is not None
        else "robot-steps"
    )
    plot_learning_curve(csv, out / "learning_curve.png", unit)
    return out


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
