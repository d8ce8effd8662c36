"""The active-diagnosis task: both FDI layers on the team, faults drawn per episode, a reward from ground truth.

The manual (spaces, rewards, starting state, info) is the docstring of :mod:`coopfdi_env.task.env`.

* :mod:`~coopfdi_env.task.env`: the manual, the observation layout and the per-team episode bookkeeping;
* :mod:`~coopfdi_env.task.scalar`: the envs ``ParallelTaskEnv`` / ``GymTaskEnv`` (views of the batch of one,
  ``TaskEnv(1)``), the factories ``make_task_parallel_env`` / ``make_task_gym_env`` and the gym ids;
* :mod:`~coopfdi_env.task.faults`: how an episode's faults are drawn (``TaskFaults``);
* :mod:`~coopfdi_env.task.reward`: the reward terms and the per-episode ledger (``RewardParams``, ``TaskScorer``);
* :mod:`~coopfdi_env.task.records`: the evaluation records and ``summarise``;
* :mod:`~coopfdi_env.task.compare`: two evaluations on the same seeds, paired;
* :mod:`~coopfdi_env.task.options`: the option layer (``ParallelTeamOptions``, ``coopfdi_env/TeamOptions-v1``,
  views of its batch of one, ``TeamOptions(1)``): each robot chooses among closed-loop behaviours (excite, probe, meet peer k, ...) every
  ``decision_steps`` control steps; :mod:`~coopfdi_env.task.driver` turns the choices into actions,
  from the team's readings by name (:mod:`~coopfdi_env.task.readings`, ``TeamReadings``);
* :mod:`~coopfdi_env.task.batched`: the task and its option layer on the batched simulator
  (``TaskEnv``, ``TeamOptions``), and :mod:`~coopfdi_env.task.workers` a batch split
  over worker processes (``WorkerBatch``).

Nothing here needs stable-baselines3: its ``VecEnv`` adapters (one sub-env per robot) are in
:mod:`agents.ppo.vec`.
"""

from .env import DRAWN_SEED_LOW, MAX_CYCLES, SINGLE_ID, TEAM_ID, capability, obs_layout
from .faults import TaskFaults
from .records import FAULT_CLASSES, LAYER1_CLASSES, RobotRecord, fault_class, run_episode, summarise
from .reward import RewardParams, TaskScorer
from .scalar import GymTaskEnv, ParallelTaskEnv, make_task_gym_env, make_task_parallel_env, register_task_envs

__all__ = [
    "RewardParams",
    "TaskFaults",
    "RobotRecord",
    "TaskScorer",
    "ParallelTaskEnv",
    "GymTaskEnv",
    "make_task_parallel_env",
    "make_task_gym_env",
    "register_task_envs",
    "FAULT_CLASSES",
    "LAYER1_CLASSES",
    "obs_layout",
    "capability",
    "fault_class",
    "TEAM_ID",
    "SINGLE_ID",
    "MAX_CYCLES",
    "DRAWN_SEED_LOW",
    "run_episode",
    "summarise",
]
