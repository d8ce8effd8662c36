"""PPO (stable-baselines3, and sb3-contrib's MaskablePPO) on the active-diagnosis task, one policy shared by the robots.

``coopfdi train --algo ppo`` and ``python -m agents.ppo.train`` are the ways in; the YAML
sections, the run folder and the resume points are described in :mod:`~agents.ppo.train`.

Modules: :mod:`~agents.ppo.config` (arguments, YAML; light), :mod:`~agents.ppo.vec` (the SB3
VecEnv with one sub-env per robot, ``RobotVecEnv``, and the training VecEnv), :mod:`~agents.ppo.parallel`
(PettingZoo parallel envs as a batch for it, ``ParallelBatch``), :mod:`~agents.ppo.cloning` (the warm start), :mod:`~agents.ppo.callbacks`,
:mod:`~agents.ppo.resume` (resume points), :mod:`~agents.ppo.saved` (a model file: SB3's zip
and the option layer's settings, ``save_model``, ``load_model``), :mod:`~agents.ppo.train` (``train``, ``resume``),
:mod:`~agents.ppo.policy` (``PPOPolicy``, ``OptionPPOPolicy``), :mod:`~agents.ppo.central` (the
centralised critic). The names below are importable from ``agents.ppo``; the ones that need
torch load on first use.
"""

from __future__ import annotations

import importlib

from .config import HYPERPARAMS, SECTION, TrainArgs, load_hyperparams
from .saved import ModelInfo, load_model, read_info, save_model

__all__ = [
    "HYPERPARAMS",
    "SECTION",
    "TrainArgs",
    "load_hyperparams",
    "ModelInfo",
    "save_model",
    "load_model",
    "read_info",
    "train",
    "PPOPolicy",
    "OptionPPOPolicy",
    "make_vec_env",
    "RobotVecEnv",
    "ParallelBatch",
    "FrameStack",
    "scale_obs",
    "warm_start",
]

_LAZY = {
    "train": "train",
    "PPOPolicy": "policy",
    "OptionPPOPolicy": "policy",
    "make_vec_env": "vec",
    "RobotVecEnv": "vec",
    "ParallelBatch": "parallel",
    "FrameStack": "vec",
    "scale_obs": "vec",
    "warm_start": "cloning",
}


def __getattr__(name: str):
    """torch and stable-baselines3 are imported only when a name that needs them is asked for."""
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
