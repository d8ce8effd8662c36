"""The simulation engine shared by every env: one team of robots, one episode at a time.

``TeamSim`` knows nothing of Gymnasium or PettingZoo; the envs in ``envs.py`` are adapters over
it. One control step (dt = 0.1 s by default, as in the paper): wheel commands -> actuator faults
-> plant -> true state -> sensors (noise, then sensor faults) -> readings.

Seeding: ``reset`` takes a ``numpy.random.SeedSequence``; five independent generators are
spawned from it, for the arena layout, the start poses, the fault schedule, the sensor noise and
the camera's range noise.
So a wrapper that draws random numbers of its own cannot shift the fault schedule, and the same
seed gives the same episode, bit for bit, in any process.
"""

from __future__ import annotations

import copy
import math
import numbers
import warnings
from collections.abc import Mapping

import numpy as np

from .arrays import actuator_faults, observations
from .config import ArenaParams, NoiseParams, RobotParams, resolve_noise
from .faults import FaultDistribution, FaultSpec, parse_faults, sample_faults
from .plants import PLANTS, make_plant
from .sensors import Measurements, Sensors
from .world import Layout, make_layout, parse_pose_entry, parse_poses, pose_is_free, sample_poses

RESET_OPTIONS = ("faults", "poses")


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
    is used. ``options`` may fix ``poses`` and ``faults`` (validated here: a bad one raises).
    ``streams=False`` leaves out the two noise generators (None), for a caller that draws its noise
    elsewhere (a batch in fast seed mode); the others do not depend on them.
    """
    layout_rng, pose_rng, fault_rng, noise_rng, range_rng = (
        np.random.default_rng(np.random.SeedSequence(seed_seq.entropy, spawn_key=(*seed_seq.spawn_key, k)))
        if k < 3 or streams
        else None
        for k in range(5)
    )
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


class TeamSim:
    """n robots in an arena, with sensors and faults. See the envs for the public manual."""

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
        self._config = dict(
            n_robots=n_robots,
            plant=plant,
            noise=noise,
            robot=robot,
            arena=arena,
            faults=faults,
            dt_s=dt_s,
            physics_substeps=physics_substeps,
            max_steps=max_steps,
        )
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
        self.plant = make_plant(plant, robot, arena, self.dt_s, self.n, self.physics_substeps)
        self.sensors = Sensors(robot, self.noise, self.dt_s, self.n)
        self.n_peers = self.n - 1
        # peers of robot i in its observation, in this order: i+1, i+2, ... (mod n)
        self.peer_order = np.array([[(i + k) % self.n for k in range(1, self.n)] for i in range(self.n)], dtype=int)
        self.obs_dim = 5 + 3 * self.n_peers
        low = [-self.sensors.encoder_limit] * 2 + [-self.sensors.rate_limit, 0.0, 0.0]
        high = [self.sensors.encoder_limit] * 2 + [self.sensors.rate_limit, 360.0, robot.sonar_range_m]
        low += [0.0, -robot.camera_half_fov_deg, 0.0] * self.n_peers
        high += [1.0, robot.camera_half_fov_deg, self.sensors.range_limit] * self.n_peers
        self.obs_low = np.array(low, dtype=np.float32)
        self.obs_high = np.array(high, dtype=np.float32)
        self.episode_s = self.max_steps * self.dt_s
        self.step_count = 0
        self.layout: Layout | None = None
        self.faults: tuple[FaultSpec, ...] = ()
        self.last: Measurements | None = None
        self.commands_rad_s = np.zeros((self.n, 2))
        self._episode: tuple | None = None
        self._actions: list[np.ndarray] = []

    # Pickling replays the episode: its seed, options, actions and teleports. pymunk can pickle a
    # space, but not the solver's warm-start impulses, so a pickled space would drift from the
    # original (by 1e-4 m within a step); a replay is exact, and costs about a millisecond per 10 steps.
    def __getstate__(self):
        return {"config": self._config, "episode": self._episode, "actions": self._actions}

    def __setstate__(self, state):
        self.__init__(**state["config"])
        if state["episode"] is not None:
            self.reset(*state["episode"])
            for event in state["actions"]:
                if isinstance(event, tuple):  # ("teleport", target poses)
                    self._teleport(event[1])
                else:
                    self.step(event)

    # ------------------------------------------------------------------ episode
    @property
    def time_s(self) -> float:
        return self.step_count * self.dt_s

    def reset(self, seed_seq: np.random.SeedSequence, options: Mapping | None = None) -> np.ndarray:
        """Start an episode; ``options`` may hold ``faults`` and ``poses`` (see the envs' manual).

        Everything is validated before anything changes, so a bad option leaves the current
        episode as it was.
        """
        options = {} if options is None else options
        if not isinstance(options, Mapping):
            raise TypeError(f"options: expected a dict or None, got {type(options).__name__}")
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            # a warning, not an error: wrappers and checkers (PettingZoo's parallel_api_test) pass
            # options of their own through reset
            warnings.warn(
                f"reset ignores unknown option(s) {sorted(unknown)}; it reads {list(RESET_OPTIONS)}", stacklevel=3
            )
        layout, poses, faults, noise_rng, range_rng = draw_episode(
            seed_seq, options, self.agents, self.arena, self.robot, self.fault_distribution, self.episode_s
        )
        # all valid: commit
        self._episode, self._actions = (seed_seq, copy.deepcopy(dict(options))), []
        self.layout, self.faults, self.step_count = layout, faults, 0
        self.plant.reset(layout, poses)
        self.sensors.reset(noise_rng, faults, range_rng)
        self.commands_rad_s = np.zeros((self.n, 2))
        self._n_active = 0  # the plant's reset leaves every wheel healthy
        self._apply_actuator_faults()
        self.last = self._read()
        return self.observations()

    def _apply_actuator_faults(self) -> None:
        now = self.time_s
        active = sum(1 for spec in self.faults if now >= spec.onset_s)
        if active == self._n_active:
            return  # nothing has started since the last step
        self._n_active = active
        transmit, locked = actuator_faults(self.sensors.table, np.array([self.time_s]))
        self.plant.set_faults(transmit[0], locked[0])

    def teleport(self, poses: Mapping) -> None:
        """Move robots to ``poses`` (``{agent: (x_m, y_m, heading_deg)}``) in the running episode, at rest.

        Robots not named stay where they are. The episode, its fault schedule, the sensors' noise
        streams and any FDI wrapper's state go on untouched; the new poses take effect at the next
        ``step`` (its readings are the first from there; the rate channel jumps once). A pose that
        overlaps a wall, a pillar or another robot (moved or not) is a ``ValueError``, and nothing
        moves. Pickling replays teleports with the actions.
        """
        if self.layout is None:
            raise ValueError("teleport: call reset() first")
        self._teleport(teleport_target(poses, self.plant.pose, self.agents, self.layout, self.arena, self.robot))

    def _teleport(self, target: np.ndarray) -> None:
        self._actions.append(("teleport", target.copy()))
        self.plant.place(target)

    def step(self, action: np.ndarray) -> np.ndarray:
        """One control step with normalised, already validated and clipped commands (n, 2)."""
        self._actions.append(action.copy())
        self._apply_actuator_faults()
        self.commands_rad_s = action * self.robot.max_wheel_speed_rad_s
        self.plant.step(self.commands_rad_s)
        self.step_count += 1
        self.last = self._read()
        return self.observations()

    def _read(self) -> Measurements:
        p = self.plant
        return self.sensors.read(self.time_s, p.pose, p.wheel_speed, p.geometry)

    # ------------------------------------------------------------------ outputs
    def observations(self) -> np.ndarray:
        """(n, obs_dim) float32: each robot's own readings (layout in the envs' manual)."""
        return observations(self.last, self.peer_order)

    def truth(self, i: int) -> dict:
        """Ground truth of robot i (for scoring and rewards; never an input to a detector)."""
        in_collision = bool(self.plant.in_collision[i])
        for spec in self.faults:
            if spec.robot == i:
                return {
                    "fault": spec.fault,
                    "onset_s": spec.onset_s,
                    "magnitude": spec.magnitude,
                    "in_collision": in_collision,
                }
        return {"fault": None, "onset_s": None, "magnitude": None, "in_collision": in_collision}

    def infos(self) -> list[dict]:
        return [{"truth": self.truth(i)} for i in range(self.n)]

    def active_fault(self, i: int) -> str | None:
        for spec in self.faults:
            if spec.robot == i and self.time_s >= spec.onset_s:
                return spec.fault
        return None
