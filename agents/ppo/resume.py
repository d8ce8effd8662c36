"""Resume points of a training run: what a killed run needs to go on exactly (``coopfdi train --resume RUN``).

At the start of every rollout (after the previous update, before any sample of the next)
:class:`ResumePoint` writes ``checkpoints/resume-<timesteps>/``: ``model.zip`` (SB3's save: the
networks and the optimiser's state) and ``state.pkl`` (the counters SB3 keeps between rollouts,
the last observations, the episode-info buffers, VecMonitor's running episodes, the torch, numpy
and Python generators, and the training batch's snapshot: ``RobotVecEnv.snapshot``). Then
``checkpoints/resume.json`` is replaced (atomically) to name it, and the older point is removed;
a kill at any moment leaves the last complete point named. Observations are scaled by fixed
bounds, so there is no normaliser to save.

:func:`load_resume_point` puts a point back into a model built as the run built it; training on
from there with ``learn(remaining, reset_num_timesteps=False)`` gives the model of the
uninterrupted run, bit for bit.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import shutil
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor

__all__ = ["ResumePoint", "save_resume_point", "load_resume_point", "latest_resume_point"]

POINTER = "resume.json"
_COUNTERS = ("num_timesteps", "_n_updates", "_episode_num", "_current_progress_remaining")


def _chain(venv) -> list:
    """The VecEnv wrappers from the outermost in, then the base VecEnv."""
    out = [venv]
    while isinstance(out[-1], VecEnvWrapper):
        out.append(out[-1].venv)
    return out


def save_resume_point(model, checkpoints: Path, extra: dict | None = None) -> Path:
    """Write a resume point of ``model`` (between rollouts) under ``checkpoints``; returns its folder."""
    checkpoints = Path(checkpoints)
    chain = _chain(model.get_env())
    base = chain[-1]
    if not getattr(base, "resumable", False):
        raise TypeError(
            "resume points need the batched training env (a RobotVecEnv over a batch with seed_states()), "
            f"got {type(base).__name__} over {type(getattr(base, 'env', None)).__name__}"
        )
    folder = checkpoints / f"resume-{model.num_timesteps}"
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    model.save(folder / "model.zip")
    monitors = [
        {"returns": w.episode_returns.copy(), "lengths": w.episode_lengths.copy(), "count": w.episode_count}
        for w in chain
        if isinstance(w, VecMonitor)
    ]
    state = {
        "counters": {k: getattr(model, k) for k in _COUNTERS},
        "last_obs": model._last_obs,
        "last_episode_starts": model._last_episode_starts,
        "ep_info_buffer": list(model.ep_info_buffer),
        "ep_success_buffer": list(model.ep_success_buffer),
        "monitors": monitors,
        "env": base.snapshot(),
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "extra": dict(extra or {}),
    }
    with open(folder / "state.pkl", "wb") as fh:
        pickle.dump(state, fh)
    pointer = checkpoints / POINTER
    previous = latest_resume_point(checkpoints.parent)
    tmp = checkpoints / (POINTER + ".tmp")
    tmp.write_text(json.dumps({"folder": folder.name, "timesteps": int(model.num_timesteps)}))
    os.replace(tmp, pointer)
    if previous is not None and previous != folder:
        shutil.rmtree(previous, ignore_errors=True)
    return folder


def latest_resume_point(run: Path) -> Path | None:
    """The folder of ``run``'s last complete resume point, or None."""
    pointer = Path(run) / "checkpoints" / POINTER
    if not pointer.is_file():
        return None
    folder = pointer.parent / json.loads(pointer.read_text())["folder"]
    return folder if (folder / "state.pkl").is_file() else None


def load_resume_point(model, folder: Path) -> dict:
    """Put the resume point in ``folder`` back into ``model`` (built as the run built it, its env
    the run's training VecEnv, fresh); returns the point's ``extra``."""
    folder = Path(folder)
    with open(folder / "state.pkl", "rb") as fh:
        state = pickle.load(fh)
    model.set_parameters(str(folder / "model.zip"), exact_match=True, device="cpu")
    for k, v in state["counters"].items():
        setattr(model, k, v)
    chain = _chain(model.get_env())
    chain[-1].restore(state["env"])  # the batch replays its episodes to where the point was taken
    for w, m in zip([w for w in chain if isinstance(w, VecMonitor)], state["monitors"]):
        w.episode_returns, w.episode_lengths, w.episode_count = m["returns"], m["lengths"], m["count"]
    model._last_obs = state["last_obs"]
    model._last_episode_starts = state["last_episode_starts"]
    window = model._stats_window_size
    model.ep_info_buffer = deque(state["ep_info_buffer"], maxlen=window)
    model.ep_success_buffer = deque(state["ep_success_buffer"], maxlen=window)
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    return state["extra"]


class ResumePoint(BaseCallback):
    """Writes a resume point at the start of every rollout but the run's (or resumption's) first;
    ``extra()`` gives what else the point keeps (returned by :func:`load_resume_point`)."""

    def __init__(self, checkpoints: Path, extra: Callable[[], dict] | None = None):
        super().__init__()
        self.checkpoints, self.extra = Path(checkpoints), extra
        self._first: int | None = None

    def _on_training_start(self) -> None:
        self._first = self.model.num_timesteps

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps != self._first:
            save_resume_point(self.model, self.checkpoints, None if self.extra is None else self.extra())

    def _on_step(self) -> bool:
        return True
