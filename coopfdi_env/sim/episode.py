"""One team's configuration and episode draws, shared by the engine (``BatchSim``) and its views.

* :class:`TeamSpec`: the keyword arguments every env takes (plant, noise, robot, arena, faults,
  dt_s, physics_substeps, n_robots, max_steps), validated, with what follows from them: the agents,
  the peer order, the observation's size and bounds, the sensor model.
* :func:`draw_episode`: an episode's start (layout, poses, faults, noise generators) from its seed.
* :func:`teleport_target`: the team's poses after a teleport, checked.

Seeding: an episode's SeedSequence spawns five independent generators, for the arena layout, the
start poses, the fault schedule, the sensor noise and the camera's range noise. So a wrapper that
draws random numbers of its own cannot shift the fault schedule, and the same seed gives the same
episode, bit for bit, in any process.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import numpy as np

from .arrays import SensorModel
from .config import ArenaParams, NoiseParams, RobotParams, resolve_noise
from .faults import FaultDistribution, FaultSpec, parse_faults, sample_faults
from .plants import PLANTS
from .scenario import scenario_options
from .world import Layout, make_layout, parse_pose_entry, parse_poses, pose_is_free, sample_poses

RESET_OPTIONS = ("faults", "poses", "scenario")


def agent_names(n: int) -> tuple[str, ...]:
    return tuple(f"robot_{i}" for i in range(n))


def _check_type(name: str, value, kind: type) -> None:
    if not isinstance(value, kind):
        raise TypeError(f"{name}: expected a {kind.__name__}, got {type(value).__name__} {value!r}")


def teleport_target(poses: Mapping, current: np.ndarray, agents, layout: Layout, arena, robot) -> np.ndarray:
    """The team's poses (n, 3: x_m, y_m, heading_rad) after ``poses`` (``{agent: (x_m, y_m,
    heading_deg)}``) from ``current``, checked: a pose that overlaps a wall, a pillar or another
    robot (moved or not) is a ``ValueError`` (``TeamSim.teleport``, and a batch's)."""
    if not isinstance(poses, Mapping):
        raise TypeError(f"poses: expected a dict {{agent: (x_m, y_m, heading_deg)}}, got {poses!r}")
    agents = list(agents)
    target = np.array(current, dtype=np.float64)
    for agent, pose in poses.items():
        x, y, heading_deg = parse_pose_entry(agent, pose, agents, "poses")
        target[agents.index(agent)] = (x, y, math.radians(heading_deg))
    n = len(agents)
    for k, (x, y, _) in enumerate(target):
        others = [tuple(target[m, :2]) for m in range(n) if m != k]
        if not pose_is_free(float(x), float(y), others, layout, arena, robot, clearance=0.0):
            raise ValueError(f"teleport: {agents[k]} at ({x:.3f}, {y:.3f}) would overlap a wall, a pillar or a robot")
    return target


def draw_episode(
    seed_seq: np.random.SeedSequence,
    options: Mapping,
    agents: tuple[str, ...],
    arena: ArenaParams,
    robot: RobotParams,
    fault_distribution: FaultDistribution,
    episode_s: float,
    streams: bool = True,
) -> tuple[Layout, np.ndarray, tuple[FaultSpec, ...], np.random.Generator | None, np.random.Generator | None]:
    """One episode's start from its seed: (layout, poses, faults, noise generator, range generator).

    Five generators are spawned from ``seed_seq`` by spawn key (layout, poses, faults, sensor
    noise, camera range noise), so the same SeedSequence gives the same episode however often it
    is used. ``options`` may fix ``poses`` and ``faults``, or take them from a ``scenario`` file
    (:mod:`~coopfdi_env.sim.scenario`); validated here: a bad one raises.
    ``streams=False`` leaves out the two noise generators (None), for a caller that draws its noise
    elsewhere (a batch in fast seed mode); the others do not depend on them.
    """
    layout_rng, pose_rng, fault_rng, noise_rng, range_rng = (
        np.random.default_rng(np.random.SeedSequence(seed_seq.entropy, spawn_key=(*seed_seq.spawn_key, k)))
        if k < 3 or streams
        else None
        for k in range(5)
    )
    options = scenario_options(options, agents, robot.sonar_range_m, episode_s)
    layout = make_layout(arena, layout_rng)
    if options.get("poses") is not None:
        poses = parse_poses(options["poses"], agents, layout, arena, robot, pose_rng)
    else:
        poses = sample_poses(pose_rng, len(agents), layout, arena, robot)
    if "faults" in options and options["faults"] is not None:
        faults = parse_faults(options["faults"], agents, robot.sonar_range_m, episode_s)
    else:
        faults = sample_faults(fault_rng, len(agents), fault_distribution, robot.sonar_range_m)
    return layout, poses, faults, noise_rng, range_rng


class TeamSpec:
    """One team's configuration, validated (a bad argument is a ``TypeError`` or ``ValueError`` naming
    it), and what follows from it. ``config`` keeps the arguments as given (for pickling)."""

    def __init__(
        self,
        *,
        n_robots: int = 3,
        plant: str = "pymunk",
        noise: str | NoiseParams = "paper_layer1",
        robot: RobotParams | None = None,
        arena: ArenaParams | None = None,
        faults: FaultDistribution | None = None,
        dt_s: float = 0.1,
        physics_substeps: int = 4,
        max_steps: int = 600,
    ):
        self.config = dict(
            n_robots=n_robots, plant=plant, noise=noise, robot=robot, arena=arena, faults=faults,
            dt_s=dt_s, physics_substeps=physics_substeps, max_steps=max_steps,
        )  # fmt: skip
        robot = RobotParams() if robot is None else robot
        arena = ArenaParams() if arena is None else arena
        faults = FaultDistribution() if faults is None else faults
        _check_type("robot", robot, RobotParams)
        _check_type("arena", arena, ArenaParams)
        _check_type("faults", faults, FaultDistribution)
        if not isinstance(plant, str) or plant not in PLANTS:
            raise ValueError(f"unknown plant {plant!r}; expected one of {', '.join(PLANTS)}")
        for name, value, lo, hi in (
            ("n_robots", n_robots, 1, 8),
            ("physics_substeps", physics_substeps, 1, 100),
            ("max_steps", max_steps, 1, 10**7),
        ):
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise TypeError(f"{name}: expected an int, got {type(value).__name__} {value!r}")
            if not lo <= value <= hi:
                raise ValueError(f"{name}: expected {lo} <= {name} <= {hi}, got {value!r}")
        if isinstance(dt_s, bool) or not isinstance(dt_s, numbers.Real) or not (0 < dt_s <= 1 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s: expected a control interval in (0, 1] s, got {dt_s!r}")
        self.noise = resolve_noise(noise, robot)
        self.robot, self.arena, self.fault_distribution = robot, arena, faults
        self.plant_name, self.n, self.dt_s, self.max_steps = plant, int(n_robots), float(dt_s), int(max_steps)
        self.physics_substeps = int(physics_substeps)
        self.agents = agent_names(self.n)
        self.model = SensorModel(robot, self.noise, self.dt_s, self.n)
        self.n_peers = self.n - 1
        # peers of robot i in its observation, in this order: i+1, i+2, ... (mod n)
        self.peer_order = np.array([[(i + k) % self.n for k in range(1, self.n)] for i in range(self.n)], dtype=int)
        self.obs_dim = 5 + 3 * self.n_peers
        m = self.model
        low = [-m.encoder_limit] * 2 + [-m.rate_limit, 0.0, 0.0]
        high = [m.encoder_limit] * 2 + [m.rate_limit, 360.0, robot.sonar_range_m]
        low += [0.0, -robot.camera_half_fov_deg, 0.0] * self.n_peers
        high += [1.0, robot.camera_half_fov_deg, m.range_limit] * self.n_peers
        self.obs_low = np.array(low, dtype=np.float32)
        self.obs_high = np.array(high, dtype=np.float32)
        self.episode_s = self.max_steps * self.dt_s
