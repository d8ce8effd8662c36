"""coopfdi: a simulation benchmark for fault detection and isolation in teams of mobile robots.

``coopfdi_env.parallel_env(**config)`` is the PettingZoo parallel env; ``import coopfdi_env``
registers the Gymnasium ids ``coopfdi_env/SingleRobot-v0``, ``coopfdi_env/CoopRobots-v0`` (the
core envs), ``coopfdi_env/TeamDiagnosis-v0`` and ``coopfdi_env/SingleDiagnosis-v0`` (the RL task).

The package, top to bottom (a module imports only from the layers below its own; ``make test``
checks this with import-linter, see ``[tool.importlinter]`` in pyproject.toml):

============  ====================================================================================
``cli``       the ``coopfdi`` command line (the only part that imports ``agents/``)
``runner``    ``coopfdi reproduce`` and ``sweep``: the paper's campaigns, seeded run by run
``task``      the RL task: env factories, task faults, reward, evaluation records, ``compare``
``wrappers``  the FDI layers as Gymnasium / PettingZoo wrappers (thin adapters over ``fdi``)
``control``   closed-loop behaviours (wander, meet a peer) that campaigns and policies drive with
``fdi``       the FDI layers as plain classes: the Kalman bank, the detectors, the diagnoser
``sim``       the simulation core: parameters, arena, plants, sensors, faults, envs, renderer
============  ====================================================================================
"""

from importlib.metadata import PackageNotFoundError, version

from gymnasium.envs.registration import register, registry

from .errors import CoopFDIError
from .sim import (
    ACTUATOR_FAULTS,
    FAULTS,
    SENSOR_FAULTS,
    ArenaParams,
    CoopFDIParallelEnv,
    CoopRobotsEnv,
    FaultDistribution,
    NoiseParams,
    RobotParams,
    SingleRobotEnv,
    noise_preset,
    parallel_env,
)
from .task import make_task_gym_env, make_task_parallel_env, register_task_envs
from .task.options import make_options_gym_env, make_options_parallel_env, register_option_envs
from .task.vector import TeamVectorEnv
from .wrappers import ContinuousFDI, CooperativeFDI, FlatInfo
from .wrappers.batched import batched_env

try:
    __version__ = version("coopfdi-env")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "__version__",
    "parallel_env",
    "batched_env",
    "CoopFDIParallelEnv",
    "SingleRobotEnv",
    "CoopRobotsEnv",
    "ContinuousFDI",
    "CooperativeFDI",
    "FlatInfo",
    "make_task_parallel_env",
    "make_task_gym_env",
    "make_options_parallel_env",
    "make_options_gym_env",
    "TeamVectorEnv",
    "RobotParams",
    "ArenaParams",
    "NoiseParams",
    "noise_preset",
    "FaultDistribution",
    "FAULTS",
    "ACTUATOR_FAULTS",
    "SENSOR_FAULTS",
    "CoopFDIError",
]

MAX_EPISODE_STEPS = 600  # 60 s at dt = 0.1 s

for _id, _entry, _vector in (
    ("coopfdi_env/SingleRobot-v0", "coopfdi_env.sim.envs:SingleRobotEnv", "vector_single_robot"),
    ("coopfdi_env/CoopRobots-v0", "coopfdi_env.sim.envs:CoopRobotsEnv", "vector_coop_robots"),
):
    if _id not in registry:
        register(
            id=_id,
            entry_point=_entry,
            vector_entry_point=f"coopfdi_env.task.vector:{_vector}",
            max_episode_steps=MAX_EPISODE_STEPS,
        )
register_task_envs()
register_option_envs()
