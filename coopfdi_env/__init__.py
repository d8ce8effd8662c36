"""coopfdi: a simulation benchmark for fault detection and isolation in teams of mobile robots.

``coopfdi_env.parallel_env(**config)`` is the PettingZoo parallel env; ``import coopfdi_env``
registers the Gymnasium ids ``coopfdi_env/SingleRobot-v0`` and ``coopfdi_env/CoopRobots-v0``.
"""

from gymnasium.envs.registration import register, registry

from .config import ArenaParams, NoiseParams, RobotParams, noise_preset
from .envs import CoopFDIParallelEnv, CoopRobotsEnv, SingleRobotEnv, parallel_env
from .errors import CoopFDIError
from .faults import ACTUATOR_FAULTS, FAULTS, SENSOR_FAULTS, FaultDistribution

__version__ = "0.1.0"

__all__ = [
    "parallel_env",
    "CoopFDIParallelEnv",
    "SingleRobotEnv",
    "CoopRobotsEnv",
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

for _id, _entry in (
    ("coopfdi_env/SingleRobot-v0", "coopfdi_env.envs:SingleRobotEnv"),
    ("coopfdi_env/CoopRobots-v0", "coopfdi_env.envs:CoopRobotsEnv"),
):
    if _id not in registry:
        register(id=_id, entry_point=_entry, max_episode_steps=MAX_EPISODE_STEPS)

from .task import register_task_envs  # noqa: E402  (the RL task's ids, after the core's)

register_task_envs()
