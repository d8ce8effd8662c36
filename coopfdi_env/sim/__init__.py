"""The simulation core: parameters, the arena, two plants, sensors, faults, the envs and the renderer.

* :mod:`~coopfdi_env.sim.config`: ``RobotParams``, ``ArenaParams``, ``NoiseParams`` and the noise presets;
* :mod:`~coopfdi_env.sim.world`: the arena's walls and pillars, start poses, meeting poses;
* :mod:`~coopfdi_env.sim.dynamics`: the differential drive's kinematics;
* :mod:`~coopfdi_env.sim.plants`: the pymunk plant (the kinematic reference plant is ``BatchSim``'s array step);
* :mod:`~coopfdi_env.sim.arrays`, :mod:`~coopfdi_env.sim.kernels`: the fault table, the kinematic step, the sensor model (noise, faults);
* :mod:`~coopfdi_env.sim.raycast`: the sonar and camera queries as compiled (numba) kernels, chipmunk's bit for bit;
* :mod:`~coopfdi_env.sim.faults`: the fault catalogue and the per-episode fault distribution;
* :mod:`~coopfdi_env.sim.episode`: the validated configuration (``TeamSpec``) and an episode's seeded draw;
* :mod:`~coopfdi_env.sim.batched`: ``BatchSim``, E teams stepped as arrays, the one team simulation;
* :mod:`~coopfdi_env.sim.core`: ``TeamSim``, one team's episode, the batch of one that the envs adapt;
* :mod:`~coopfdi_env.sim.envs`: the PettingZoo parallel env and the two Gymnasium envs (their manual);
* :mod:`~coopfdi_env.sim.scene`: the plain data the renderer draws (the scene, the FDI overlays, the palette);
* :mod:`~coopfdi_env.sim.render`: the pygame renderer (with :mod:`~coopfdi_env.sim.draw`, its drawing primitives).

Nothing here knows of the FDI layers; they are wrappers over these envs (``coopfdi_env.wrappers``).
"""

from .config import ArenaParams, NoiseParams, RobotParams, noise_preset
from .core import TeamSim
from .envs import CoopFDIParallelEnv, CoopRobotsEnv, SingleRobotEnv, parallel_env
from .faults import ACTUATOR_FAULTS, FAULTS, SENSOR_FAULTS, FaultDistribution

__all__ = [
    "parallel_env",
    "CoopFDIParallelEnv",
    "SingleRobotEnv",
    "CoopRobotsEnv",
    "TeamSim",
    "RobotParams",
    "ArenaParams",
    "NoiseParams",
    "noise_preset",
    "FaultDistribution",
    "FAULTS",
    "ACTUATOR_FAULTS",
    "SENSOR_FAULTS",
]
