"""The training VecEnv: task envs, one sub-env per robot, observations scaled and stacked."""

from __future__ import annotations

import functools

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper, VecFrameStack, VecMonitor

from coopfdi_env.task import make_task_parallel_env
from coopfdi_env.task.batched import BatchedTaskEnv, BatchedTeamOptions
from coopfdi_env.task.batched_vec import BatchedSB3VecEnv
from coopfdi_env.task.options import OptionParams, TeamOptions
from coopfdi_env.task.vec import ParallelVecEnv
from coopfdi_env.task.workers import WorkerBatch

from .central import VecTeamObs
from .config import BACKENDS, training_seed

__all__ = ["scale_obs", "FrameStack", "VecScaleObs", "make_vec_env"]


def scale_obs(obs: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Affine map of the observation space's box onto [-1, 1] (float32)."""
    return ((2.0 * (obs - low) / (high - low)) - 1.0).astype(np.float32)


class FrameStack:
    """The last ``k`` scaled observations of each robot, oldest first, zeros before the episode's first.

    The same layout as SB3's ``VecFrameStack`` over the training VecEnv (which pads with zeros at a
    reset), so a policy trained there sees the same input here: in the warm start's data and at
    evaluation.
    """

    def __init__(self, k: int, n_robots: int, dim: int):
        self.k, self.n, self.dim = int(k), int(n_robots), int(dim)
        self.reset()

    def reset(self) -> None:
        self.frames = np.zeros((self.n, self.k, self.dim), np.float32)

    def push(self, scaled: np.ndarray) -> np.ndarray:
        """Add one (n_robots, dim) observation; the stacked (n_robots, k * dim) input."""
        self.frames[:, :-1] = self.frames[:, 1:]
        self.frames[:, -1] = scaled
        return self.frames.reshape(self.n, -1).copy()


class VecScaleObs(VecEnvWrapper):
    """Observations scaled to [-1, 1] by the wrapped VecEnv's observation bounds."""

    def __init__(self, venv):
        space = venv.observation_space
        self.low, self.high = space.low.astype(np.float64), space.high.astype(np.float64)
        super().__init__(venv, observation_space=spaces.Box(-1.0, 1.0, space.shape, np.float32))

    def reset(self):
        return scale_obs(self.venv.reset(), self.low, self.high)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = scale_obs(info["terminal_observation"], self.low, self.high)
        return scale_obs(obs, self.low, self.high), rewards, dones, infos


def training_batch(num_envs: int, options: dict | None, env_kwargs: dict):
    """The batch of ``num_envs`` training teams: the option layer, or the plain task (module-level,
    so that worker processes can build it)."""
    if options is not None:
        return BatchedTeamOptions(num_envs, OptionParams(**options), **env_kwargs)
    return BatchedTaskEnv(num_envs, **env_kwargs)


def make_vec_env(
    n_envs: int,
    seed: int | None,
    env_kwargs: dict | None = None,
    frame_stack: int = 1,
    options: dict | None = None,
    team_obs: bool = False,
    backend: str = "batched",
    workers: int = 1,
):
    """The training VecEnv: ``n_envs`` task envs, one sub-env per robot, scaled, monitored, and
    the last ``frame_stack`` observations stacked (SB3's ``VecFrameStack``) when that is > 1.
    ``options`` (``OptionParams``
    keywords): each task env under the option layer (``coopfdi_env.task.options.TeamOptions``).
    ``team_obs``: each robot sees its team's observations too (``agents.ppo.central.VecTeamObs``,
    for a centralised critic).

    ``backend``: ``"batched"`` (default) steps the ``n_envs`` teams as one batch
    (``coopfdi_env.task.batched``, exact seed mode, under ``BatchedSB3VecEnv``); ``"scalar"`` one
    scalar env per team (``ParallelVecEnv``). The two give the same episodes bit for bit, so the
    same training run. ``workers`` > 1 (batched only) splits the batch over that many processes
    (``coopfdi_env.task.workers.WorkerBatch``): again the same episodes."""
    kw = dict(env_kwargs or {})
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")

    def make():
        if options is not None:
            return TeamOptions(params=OptionParams(**options), **kw)
        return make_task_parallel_env(**kw)

    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= int(n_envs):
        raise ValueError(f"workers: expected an int in [1, n_envs = {n_envs}], got {workers!r}")
    if workers > 1 and backend == "scalar":
        raise ValueError("workers: more than 1 needs backend='batched' (the scalar envs run in this process)")
    if backend == "scalar":
        venv = ParallelVecEnv([make for _ in range(int(n_envs))])
    else:
        build = functools.partial(training_batch, options=options, env_kwargs=kw)
        venv = BatchedSB3VecEnv(build(int(n_envs)) if workers == 1 else WorkerBatch(build, int(n_envs), workers))
    if seed is not None:
        venv.seed(training_seed(seed))
    venv = VecScaleObs(venv)
    if team_obs:
        venv = VecTeamObs(venv, len(venv.venv.agents))
    venv = VecMonitor(venv)
    return VecFrameStack(venv, int(frame_stack)) if int(frame_stack) > 1 else venv
