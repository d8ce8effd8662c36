"""The simulation core's programs over a leading env axis E (the README, *Batched simulator*).

Everything a control step computes from arrays lives here once, for E teams of R robots at a
time: the fault schedule as arrays, the actuator faults it implies, the kinematic plant's step,
and the sensor model (noise, faults, clipping); the last two are the compiled kernels of
:mod:`coopfdi_env.sim.kernels`, called here with their parameters unpacked. ``TeamSim`` (one
team) calls these with E = 1 and ``BatchSim`` (``coopfdi_env.sim.batched``) with E teams, so the
scalar envs are the batch of one and there is no second copy of the dynamics or of the sensor
model. Every operation is elementwise along E (or a reduction within one team), so team k's
numbers do not depend on how many teams share the call.

Shapes: ``pose`` (E, R, 3) = x_m, y_m, heading_rad; ``wheel`` (E, R, 2) = true right and left
wheel speeds, rad/s; fault arrays (E, R, S), S = ``faults.MAX_FAULTS_PER_ROBOT`` slots per robot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import kernels
from .config import ArenaParams, NoiseParams, RobotParams
from .faults import FAULTS, MAX_FAULTS_PER_ROBOT, PROFILES, FaultSpec

__all__ = ["FaultTable", "actuator_faults", "pillar_limits", "kinematic_step", "SensorModel", "Measurements"]

_CODE = {name: k for k, name in enumerate(FAULTS)}
_EFFECTS = np.array([kernels.EFFECTS.get(name, kernels.EFFECT_NONE) for name in FAULTS], dtype=np.int64)
_WHEELS = np.array([kernels.ACTUATION.get(name, (0, 0)) for name in FAULTS], dtype=np.int64)
_NO_PREV = np.zeros((1, 1))  # the sensor kernel's prev_compass when there is none


@dataclass
class FaultTable:
    """The faults of E teams as arrays, one slot per fault of a robot (E, R, S), S =
    ``MAX_FAULTS_PER_ROBOT``: ``codes`` int (index into ``FAULTS``, -1 an empty slot), ``onsets_s``
    (inf when empty), ``magnitudes`` (nan where there is none), ``profile`` int (index into
    ``PROFILES``, -1 empty), ``ramp_s``, ``on_s``, ``off_s`` (nan where they do not apply). A robot's
    faults fill its slots in order; slot 0 is its first. ``code``, ``onset_s`` and ``magnitude`` are
    slot 0's, (E, R) views: the paper's one fault per robot, as the table had it before the slots
    (the one ``info["truth"]``'s top-level keys report)."""

    codes: np.ndarray
    onsets_s: np.ndarray
    magnitudes: np.ndarray
    profile: np.ndarray
    ramp_s: np.ndarray
    on_s: np.ndarray
    off_s: np.ndarray
    _masks: dict = field(default_factory=dict, repr=False)  # is_() per fault name, until the table changes

    @property
    def code(self) -> np.ndarray:
        """(E, R) each robot's first fault (slot 0), -1 healthy."""
        return self.codes[..., 0]

    @property
    def onset_s(self) -> np.ndarray:
        """(E, R) its onset, inf healthy."""
        return self.onsets_s[..., 0]

    @property
    def magnitude(self) -> np.ndarray:
        """(E, R) its magnitude, nan where there is none."""
        return self.magnitudes[..., 0]

    @classmethod
    def empty(cls, n_envs: int, n_robots: int) -> FaultTable:
        shape = (n_envs, n_robots, MAX_FAULTS_PER_ROBOT)
        return cls(
            np.full(shape, -1, dtype=np.int16),
            np.full(shape, np.inf),
            np.full(shape, np.nan),
            np.full(shape, -1, dtype=np.int16),
            np.full(shape, np.nan),
            np.full(shape, np.nan),
            np.full(shape, np.nan),
        )

    @classmethod
    def from_specs(cls, teams: Sequence[Sequence[FaultSpec]], n_robots: int) -> FaultTable:
        table = cls.empty(len(teams), n_robots)
        for k, specs in enumerate(teams):
            table.set_team(k, specs)
        return table

    def set_team(self, k: int, specs: Sequence[FaultSpec]) -> None:
        """Team k's row from its fault specs (a robot's in slot order, at most S of them)."""
        self.codes[k], self.onsets_s[k], self.magnitudes[k], self.profile[k] = -1, np.inf, np.nan, -1
        self.ramp_s[k], self.on_s[k], self.off_s[k] = np.nan, np.nan, np.nan
        used = [0] * self.codes.shape[1]
        for spec in specs:
            i = spec.robot
            s, used[i] = used[i], used[i] + 1
            self.codes[k, i, s] = _CODE[spec.fault]
            self.onsets_s[k, i, s] = spec.onset_s
            self.magnitudes[k, i, s] = np.nan if spec.magnitude is None else spec.magnitude
            self.profile[k, i, s] = PROFILES.index(spec.profile)
            for name in ("ramp_s", "on_s", "off_s"):
                value = getattr(spec, name)
                getattr(self, name)[k, i, s] = np.nan if value is None else value
        self._masks.clear()

    @property
    def present(self) -> frozenset[str]:
        """The faults scheduled on some robot of some team."""
        if "present" not in self._masks:
            self._masks["present"] = frozenset(FAULTS[c] for c in np.unique(self.codes).tolist() if c >= 0)
        return self._masks["present"]

    def rows(self, teams: np.ndarray) -> FaultTable:
        """The table of the teams ``teams`` (indices), a copy."""
        return FaultTable(*(getattr(self, name)[teams] for name in _TABLE_FIELDS))

    def active(self, time_s: np.ndarray) -> np.ndarray:
        """(E, R) bool: some fault of the robot has started by ``time_s`` (E,) (an intermittent one may be off)."""
        return (self.onsets_s <= np.asarray(time_s, dtype=float)[:, None, None]).any(axis=2)

    def levels(self, time_s: np.ndarray) -> np.ndarray:
        """(E, R, S): each fault's level at ``time_s`` (E,), as the kernels apply it (:func:`kernels.levels`)."""
        return kernels.levels(
            self.codes, self.onsets_s, self.profile, self.ramp_s, self.on_s, self.off_s,
            np.asarray(time_s, dtype=np.float64),
        )  # fmt: skip

    def is_(self, *names: str) -> np.ndarray:
        """(E, R) bool: one of the robot's scheduled faults is one of ``names``."""
        out = self._masks.get(names)
        if out is None:
            hit = self.codes == _CODE[names[0]]
            for name in names[1:]:
                hit |= self.codes == _CODE[name]
            out = hit.any(axis=2)
            out.flags.writeable = False
            self._masks[names] = out
        return out


_TABLE_FIELDS = ("codes", "onsets_s", "magnitudes", "profile", "ramp_s", "on_s", "off_s")


def actuator_faults(table: FaultTable, time_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The wheels' traction fractions (E, R, 2) and locked flags (E, R, 2) from the faults active at
    ``time_s`` (E,): :func:`coopfdi_env.sim.kernels.actuators`."""
    return kernels.actuators(
        table.codes, table.onsets_s, table.magnitudes, table.profile, table.ramp_s, table.on_s, table.off_s,
        np.asarray(time_s, dtype=np.float64), _WHEELS,
    )  # fmt: skip


def pillar_limits(pillars: np.ndarray, pillar_mask: np.ndarray, robot: RobotParams) -> np.ndarray:
    """The pillars as :func:`kinematic_step` reads them, (3, E, 1, P): x, y, and the distance a
    robot's centre must keep from the pillar's (body radius + the pillar's radius; -inf for a
    padding entry, which nothing is nearer than), from ``raycast.pillar_arrays``' (E, P, 3) and
    mask (E, P). Computed once per layout; planes of their own keep the step's arrays contiguous."""
    table = np.empty((3, pillars.shape[0], 1, pillars.shape[1]))
    table[0, :, 0], table[1, :, 0] = pillars[..., 0], pillars[..., 1]
    table[2, :, 0] = np.where(pillar_mask, robot.body_radius_m + pillars[..., 2], -np.inf)
    return table


def kinematic_step(
    pose: np.ndarray,
    wheel: np.ndarray,
    u: np.ndarray,
    transmit: np.ndarray,
    locked: np.ndarray,
    pole: float,
    robot: RobotParams,
    arena: ArenaParams,
    dt_s: float,
    pillars: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of the ideal differential drive for E teams: (new pose, new wheel speeds, blocked).

    The wheel speeds follow the first-order lag exactly (``pole`` = exp(-dt/tau)); locked wheels
    read 0; the body moves on the arc of eq. 12. Robots move in index order: robot i's move is
    cancelled (it still turns) when its new centre would overlap a wall, a pillar or a robot,
    those before it at their new places and those after it at their old ones; that sets
    ``blocked``. ``pillars`` is the teams' :func:`pillar_limits`. The compiled kernel
    :func:`coopfdi_env.sim.kernels.kinematic`; new arrays, the inputs untouched.
    """
    return kernels.kinematic(
        pose, wheel, u, transmit, locked, pole, robot.wheel_radius_m, robot.axle_length_m, robot.body_radius_m,
        arena.width_m, arena.height_m, dt_s, pillars,
    )  # fmt: skip


@dataclass(frozen=True)
class Measurements:
    """One step's readings of every robot (what the robots themselves can know).

    Shapes are those of one team, (n, ...) as below, or with a leading env axis (E, n, ...).
    """

    encoders_rad_s: np.ndarray  # (n, 2): right, left
    rate_rad_s: np.ndarray  # (n,): phi_dot from successive compass readings
    compass_deg: np.ndarray  # (n,): heading in [0, 360)
    sonar_m: np.ndarray  # (n,): distance ahead; sonar_range_m when nothing is in range
    visible: np.ndarray  # (n, n) bool: visible[i, j] when robot i sees robot j's ball
    bearing_deg: np.ndarray  # (n, n): bearing of j from i's heading, CCW positive; 0 if not visible
    range_m: np.ndarray  # (n, n): the camera's estimate of the distance to j's centre, m; 0 if not visible

    def team(self, k: int) -> Measurements:
        """Team k's readings of a batch, without the env axis (views)."""
        return Measurements(
            self.encoders_rad_s[k], self.rate_rad_s[k], self.compass_deg[k], self.sonar_m[k],
            self.visible[k], self.bearing_deg[k], self.range_m[k],
        )  # fmt: skip


class SensorModel:
    """All robots' sensors of E teams, read from one noise buffer per team and step.

    Layout of a team's buffer (``size`` entries): encoders (2n, right and left of each robot),
    rate (n), compass (n), sonar (n), bearings (n x n). One standard normal draw per team fills
    it all, in a fixed order, so the noise stream does not depend on what is in view; the camera
    range has a stream of its own, (n, n) per team and step. Order per reading: the true value,
    plus white Gaussian noise, then the sensor's fault; readings are clipped to each sensor's
    range (the limits in ``TeamSim``'s observation space).
    """

    def __init__(self, robot: RobotParams, noise: NoiseParams, dt_s: float, n_robots: int):
        self.robot, self.noise, self.dt_s, self.n = robot, noise, dt_s, n_robots
        self.encoder_limit = 2.0 * robot.max_wheel_speed_rad_s
        self.rate_limit = 4.0 * robot.max_turn_rate_rad_s
        n = n_robots
        self.slices = {
            "enc": slice(0, 2 * n),
            "rate": slice(2 * n, 3 * n),
            "compass": slice(3 * n, 4 * n),
            "sonar": slice(4 * n, 5 * n),
            "bearing": slice(5 * n, 5 * n + n * n),
        }
        parts = [  # (noise std, low, high) per block
            (noise.encoder_rad_s, -self.encoder_limit, self.encoder_limit, 2 * n),
            (noise.rate_rad_s, -self.rate_limit, self.rate_limit, n),
            (noise.compass_deg, 0.0, 360.0, n),
            (noise.sonar_m, 0.0, robot.sonar_range_m, n),
            (noise.camera_bearing_deg, -robot.camera_half_fov_deg, robot.camera_half_fov_deg, n * n),
        ]
        self._scale = np.concatenate([np.full(k, sd) for sd, _, _, k in parts])
        self._low = np.concatenate([np.full(k, lo) for _, lo, _, k in parts])
        self._high = np.concatenate([np.full(k, hi) for _, _, hi, k in parts])
        self.size = self._scale.size
        self._rate_gain = math.pi / 180.0 / dt_s
        self._range_per_m = noise.camera_range_per_m
        self.range_limit = 2.0 * (robot.camera_range_m + robot.body_radius_m)  # the range estimate's clip

    def read(
        self,
        time_s: np.ndarray,
        pose: np.ndarray,
        wheel: np.ndarray,
        sonar_m: np.ndarray,
        visible: np.ndarray,
        bearing_rad: np.ndarray,
        faults: FaultTable,
        v: np.ndarray,
        z: np.ndarray,
        prev_compass: np.ndarray | None,
        fresh: np.ndarray | None = None,
    ) -> Measurements:
        """The readings of E teams from their true state.

        ``sonar_m``, ``visible`` and ``bearing_rad`` are the true geometry (``raycast``); ``v``
        (E, size) and ``z`` (E, n, n) are standard normal draws, used as work space (``v`` holds
        the readings afterwards); ``prev_compass`` (E, n) the last step's compass, or None when this
        is every team's first reading; ``fresh`` (E,) bool marks the teams whose episode starts
        with this reading. A first reading's rate channel is noise alone.
        """
        n_envs, n, sl = pose.shape[0], self.n, self.slices
        c = np.ascontiguousarray  # one compiled signature: C-contiguous arrays
        prev = None if prev_compass is None else c(prev_compass, dtype=np.float64)
        rng_m = kernels.sensors(
            c(time_s, dtype=np.float64), c(pose), c(wheel), c(sonar_m), c(visible), c(bearing_rad),
            faults.codes, faults.onsets_s, faults.magnitudes, faults.profile, faults.ramp_s, faults.on_s, faults.off_s,
            _EFFECTS, v, z,
            _NO_PREV if prev is None else prev, prev is not None, np.zeros(n_envs, dtype=bool) if fresh is None else fresh,
            self._scale, self._low, self._high, self._range_per_m, self.range_limit, self._rate_gain,
        )  # fmt: skip
        return Measurements(
            v[:, sl["enc"]].reshape(n_envs, n, 2),
            v[:, sl["rate"]],
            v[:, sl["compass"]],
            v[:, sl["sonar"]],
            visible,
            v[:, sl["bearing"]].reshape(n_envs, n, n),
            rng_m,
        )


def observations(m: Measurements, peer_order: np.ndarray) -> np.ndarray:
    """Each robot's own readings as float32 observations, (n, obs_dim) or (E, n, obs_dim).

    Entries (the envs' manual): encoders (2), rate, compass, sonar, then per peer (robot i's
    k-th peer is ``peer_order[i, k]``) in view, bearing and range.
    """
    lead = m.rate_rad_s.shape
    n_peers = peer_order.shape[1]
    obs = np.empty(lead + (5 + 3 * n_peers,), dtype=np.float32)
    obs[..., 0:2] = m.encoders_rad_s
    obs[..., 2] = m.rate_rad_s
    obs[..., 3] = m.compass_deg
    obs[..., 4] = m.sonar_m
    if n_peers:
        rows = np.arange(peer_order.shape[0])[:, None]
        obs[..., 5::3] = m.visible[..., rows, peer_order]
        obs[..., 6::3] = m.bearing_deg[..., rows, peer_order]
        obs[..., 7::3] = m.range_m[..., rows, peer_order]
    return obs
