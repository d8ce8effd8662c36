"""PPO (stable-baselines3) on the active-diagnosis task, one policy shared by the three robots.

In the manner of CleanRL's single-file scripts: :class:`TrainArgs` holds the arguments (one
docstring per field), :func:`train` seeds once, builds the env, trains and saves. The
hyperparameters live in ``agents/hyperparams/ppo.yml`` (rl-baselines3-zoo style); the section
used, with the arguments, is saved as ``config.yml`` beside the model. ``coopfdi train --algo
ppo`` and ``python -m agents.ppo.train`` are the ways in.

Parameter sharing: every robot of every parallel env is one sub-env of a
:class:`~coopfdi_env.vec.ParallelVecEnv`, so one network drives the three robots from each
robot's own observation. Observations are scaled to [-1, 1] by the observation space's bounds
(:func:`scale_obs`; fixed, so no statistics to save), and the last ``frame_stack`` of them are
stacked (SB3's ``VecFrameStack``; :class:`FrameStack` does the same at evaluation): the scripted
policy's probe rule counts three steps of alarm, which one observation cannot show. Training
episodes are seeded from ``coopfdi_env.task.DRAWN_SEED_LOW`` up, a range disjoint from
evaluation seeds.

Ways to start from the scripted policy, one per YAML section:

* ``coopfdi_task`` (the shipped baseline): **residual** PPO (``residual: {base:
  scripted-huddle}``; ``agents.residual``). The policy's action is added to that scripted
  variant's (``agents.scripted.VARIANTS``), which it also sees; the action mean's last layer
  starts at zero, so training starts exactly at the base behaviour, and for the first
  ``critic_warmup`` robot-steps only the critic learns (:func:`_critic_warmup`), so the first
  actor updates follow a fitted critic. It explores with gSDE (SB3's ``use_sde``), whose noise
  columns ``residual.log_std`` sets per action component. The base's name is saved in the model
  (``residual_base``), for :class:`PPOPolicy`.
* ``coopfdi_task_plain_base``: the same over the plain scripted policy (shipped until 2026-12-13).
* ``coopfdi_task_step_noise``: the same over the plain scripted policy with per-step Gaussian
  noise (``residual.log_std``: one log-std per action component) and rollouts of 256 steps.
* ``coopfdi_task_clone``: behaviour cloning of the scripted policy (:func:`warm_start`), then
  PPO with the cloning loss kept in every gradient step (``warm_start.bc_coef``;
  :func:`_bc_anchored_adam`); the policy acts from observations alone.
* ``coopfdi_options`` (shipped as ``ppo-options``): PPO from scratch on the option layer
  (``options:``; ``coopfdi_env.task.options.TeamOptions``): every 1 s each robot chooses one of
  seven behaviours (docs/options.md). ``coopfdi_options_central``: the same with a centralised
  critic (``central_critic: true``; :mod:`~agents.ppo.central`).

A run folder holds ``model.zip`` (the final policy), ``warm_start.zip`` (the policy cloned from
the scripted one before PPO, when the YAML asks for a warm start), ``config.yml``, ``checkpoints/``,
``progress.csv`` (SB3's logger: rollout/ep_rew_mean is the mean return per robot over the last
100 episodes), ``learning_curve.png`` (from that CSV, when matplotlib is installed),
``tensorboard/`` when tensorboard is installed, and ``train.json`` (wall time, steps).


Modules: :mod:`~agents.ppo.config` (arguments, YAML; light), :mod:`~agents.ppo.vec` (the
training VecEnv), :mod:`~agents.ppo.cloning` (the warm start), :mod:`~agents.ppo.callbacks`,
:mod:`~agents.ppo.train` (``train``), :mod:`~agents.ppo.policy` (``PPOPolicy``, ``OptionPPOPolicy``), :mod:`~agents.ppo.central`
(the centralised critic). The names below
are importable from ``agents.ppo``; the ones that need torch load on first use.
"""

from __future__ import annotations

import importlib

from .config import HYPERPARAMS, SECTION, TrainArgs, load_hyperparams

__all__ = [
    "HYPERPARAMS",
    "SECTION",
    "TrainArgs",
    "load_hyperparams",
    "train",
    "PPOPolicy",
    "OptionPPOPolicy",
    "make_vec_env",
    "FrameStack",
    "scale_obs",
    "warm_start",
]

_LAZY = {
    "train": "train",
    "PPOPolicy": "policy",
    "OptionPPOPolicy": "policy",
    "make_vec_env": "vec",
    "FrameStack": "vec",
    "scale_obs": "vec",
    "warm_start": "cloning",
}


def __getattr__(name: str):
    """torch and stable-baselines3 are imported only when a name that needs them is asked for."""
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
