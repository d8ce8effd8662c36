"""Parameters of the robots, the arena, the sensors' noise and the simulation, as frozen dataclasses.

Every number carries its unit in its name. The paper publishes no robot dimensions; the defaults
are plausible values for a small differential-drive robot like the paper's (the README, *Two plants*).
Every dataclass validates itself on construction and raises ``ValueError`` or ``TypeError``
naming the field, what was expected and what came.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

__all__ = [
    "RobotParams",
    "ArenaParams",
    "NoiseParams",
    "NOISE_PRESETS",
    "noise_preset",
    "resolve_noise",
]


def _check_positive(obj: Any, *names: str, allow_zero: bool = False) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise TypeError(
                f"{type(obj).__name__}.{name}: expected a real number, got {type(value).__name__} {value!r}"
            )
        if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            bound = ">= 0" if allow_zero else "> 0"
            raise ValueError(f"{type(obj).__name__}.{name}: expected a finite value {bound}, got {value!r}")


@dataclass(frozen=True)
class RobotParams:
    """A small differential-drive robot (w1 and r1 are the right wheel, as in the paper)."""

    wheel_radius_m: float = 0.03
    axle_length_m: float = 0.16  # 2b in eq. 12
    body_radius_m: float = 0.10
    mass_kg: float = 1.0
    max_wheel_speed_rad_s: float = 10.0
    motor_time_constant_s: float = 0.05  # first-order lag from commanded to actual wheel speed
    wheel_friction_coeff: float = 0.8  # tyre on floor, Coulomb
    wheel_load_fraction: float = 0.4  # share of the weight on each drive wheel; the caster has the rest
    caster_drag_coeff: float = 0.1  # sliding/rolling resistance of the caster, times its load
    sonar_range_m: float = 3.0
    sonar_half_angle_deg: float = 7.5  # half-width of the narrow sonar cone
    camera_half_fov_deg: float = 30.0
    camera_range_m: float = 3.0

    def __post_init__(self) -> None:
        _check_positive(
            self,
            "wheel_radius_m",
            "axle_length_m",
            "body_radius_m",
            "mass_kg",
            "max_wheel_speed_rad_s",
            "motor_time_constant_s",
            "wheel_friction_coeff",
            "wheel_load_fraction",
            "sonar_range_m",
            "sonar_half_angle_deg",
            "camera_half_fov_deg",
            "camera_range_m",
        )
        _check_positive(self, "caster_drag_coeff", allow_zero=True)
        if self.wheel_load_fraction > 0.5:
            raise ValueError(
                f"RobotParams.wheel_load_fraction: expected a value in (0, 0.5], got {self.wheel_load_fraction!r}"
            )
        if self.axle_length_m / 2 > self.body_radius_m:
            raise ValueError(
                "RobotParams.axle_length_m: the wheels must sit under the body "
                f"(axle_length_m / 2 <= body_radius_m), got {self.axle_length_m!r} "
                f"with body_radius_m={self.body_radius_m!r}"
            )
        for name in ("sonar_half_angle_deg", "camera_half_fov_deg"):
            if getattr(self, name) >= 90:
                raise ValueError(f"RobotParams.{name}: expected a value in (0, 90), got {getattr(self, name)!r}")

    @property
    def half_axle_m(self) -> float:
        """b in eq. 12."""
        return self.axle_length_m / 2

    @property
    def max_speed_m_s(self) -> float:
        return self.wheel_radius_m * self.max_wheel_speed_rad_s

    @property
    def max_turn_rate_rad_s(self) -> float:
        """The largest |phi_dot| of eq. 12 with lambda = mu = 1 (wheels at +-max in opposition)."""
        return 2 * self.wheel_radius_m * self.max_wheel_speed_rad_s / self.axle_length_m


@dataclass(frozen=True)
class ArenaParams:
    """A walled rectangle with a few circular pillars.

    ``obstacles`` fixes the pillars as ``((x_m, y_m, radius_m), ...)``; when it is ``None``,
    ``n_obstacles`` pillars are placed at random: from ``layout_seed`` when that is given (the
    same layout every episode), otherwise from the episode's reset seed.
    """

    width_m: float = 4.0
    height_m: float = 4.0
    n_obstacles: int = 3
    obstacle_radius_range_m: tuple[float, float] = (0.12, 0.25)
    obstacles: tuple[tuple[float, float, float], ...] | None = None
    layout_seed: int | None = None
    wall_friction_coeff: float = 0.6

    def __post_init__(self) -> None:
        _check_positive(self, "width_m", "height_m", "wall_friction_coeff")
        if min(self.width_m, self.height_m) < 1.0:
            raise ValueError(
                f"ArenaParams: expected width_m and height_m >= 1.0, got {self.width_m!r} x {self.height_m!r}"
            )
        if isinstance(self.n_obstacles, bool) or not isinstance(self.n_obstacles, numbers.Integral):
            raise TypeError(f"ArenaParams.n_obstacles: expected an int, got {self.n_obstacles!r}")
        if not 0 <= self.n_obstacles <= 12:
            raise ValueError(f"ArenaParams.n_obstacles: expected 0..12, got {self.n_obstacles!r}")
        lo, hi = self.obstacle_radius_range_m
        if not (0 < lo <= hi <= 0.5):
            raise ValueError(f"ArenaParams.obstacle_radius_range_m: expected 0 < low <= high <= 0.5, got {(lo, hi)!r}")
        if self.obstacles is not None:
            obstacles = tuple(tuple(float(v) for v in o) for o in self.obstacles)
            for o in obstacles:
                if len(o) != 3 or not all(math.isfinite(v) for v in o) or o[2] <= 0:
                    raise ValueError(f"ArenaParams.obstacles: expected (x_m, y_m, radius_m > 0) triples, got {o!r}")
                if not (0 < o[0] < self.width_m and 0 < o[1] < self.height_m):
                    raise ValueError(f"ArenaParams.obstacles: centre {o[:2]!r} is outside the arena")
            object.__setattr__(self, "obstacles", obstacles)
        if self.layout_seed is not None and (
            isinstance(self.layout_seed, bool) or not isinstance(self.layout_seed, numbers.Integral)
        ):
            raise TypeError(f"ArenaParams.layout_seed: expected an int or None, got {self.layout_seed!r}")


@dataclass(frozen=True)
class NoiseParams:
    """Standard deviations of the white Gaussian noise on each sensor.

    The rate channel phi_dot is the difference of successive compass readings divided by dt,
    plus ``rate_rad_s`` of white noise of its own (the paper's Matlab setting puts noise on
    every channel of Y directly). Its total standard deviation, as the Kalman bank must model
    it, is ``rate_sigma_rad_s(dt)``.
    """

    encoder_rad_s: float = 1.0
    rate_rad_s: float = 0.375
    compass_deg: float = 0.157
    sonar_m: float = 0.0131
    camera_bearing_deg: float = 0.02  # centroid of the peer's red ball, sub-pixel; it enters the compass test
    camera_range_per_m: float = 0.03
    """The camera's range to a peer, from the apparent size of its ball: relative error per metre
    of range (sigma = this x d^2, as a size measured to a fixed pixel error gives); not in the paper."""

    def __post_init__(self) -> None:
        _check_positive(self, *(f.name for f in fields(self)), allow_zero=True)

    def rate_sigma_rad_s(self, dt_s: float) -> float:
        """Standard deviation of the derived phi_dot channel (own noise plus compass difference)."""
        compass_rad = math.radians(self.compass_deg)
        return math.sqrt(self.rate_rad_s**2 + 2.0 * (compass_rad / dt_s) ** 2)

    def layer1_sigmas(self, dt_s: float) -> tuple[float, float, float]:
        """Standard deviations of Y = [phi_dot, w_right, w_left] (eq. 11)."""
        return (self.rate_sigma_rad_s(dt_s), self.encoder_rad_s, self.encoder_rad_s)


NOISE_PRESETS = ("paper_layer1", "paper_layer2", "experiment")


def noise_preset(name: str, robot: RobotParams | None = None, **overrides: float) -> NoiseParams:
    """A named noise preset, with optional field overrides.

    * ``paper_layer1`` (section 2.1): encoders and the rate channel at 10 % of their maximum
      (``max_wheel_speed_rad_s`` and ``max_turn_rate_rad_s`` of ``robot``); compass and sonar
      at the real sensors' values of section 5, since section 2.1 gives none for them.
    * ``paper_layer2`` (section 4.2): compass 0.15 deg, sonar 0.02 m; layer-1 channels as in
      ``paper_layer1``.
    * ``experiment`` (section 5): compass 0.157 deg, sonar 1.31 cm; layer-1 channels as in
      ``paper_layer1`` (the paper measured no others).
    """
    if not isinstance(name, str) or name not in NOISE_PRESETS:
        raise ValueError(f"unknown noise preset {name!r}; expected one of {', '.join(NOISE_PRESETS)}")
    robot = robot if robot is not None else RobotParams()
    base = dict(
        encoder_rad_s=0.1 * robot.max_wheel_speed_rad_s,
        rate_rad_s=0.1 * robot.max_turn_rate_rad_s,
        compass_deg=0.157,
        sonar_m=0.0131,
    )
    if name == "paper_layer2":
        base.update(compass_deg=0.15, sonar_m=0.02)
    valid = {f.name for f in fields(NoiseParams)}
    unknown = set(overrides) - valid
    if unknown:
        raise ValueError(f"unknown noise field(s) {sorted(unknown)}; expected some of {sorted(valid)}")
    base.update(overrides)
    return NoiseParams(**base)


def resolve_noise(noise: str | NoiseParams, robot: RobotParams) -> NoiseParams:
    """Turn the ``noise`` argument of the envs (a preset name or a NoiseParams) into NoiseParams."""
    if isinstance(noise, NoiseParams):
        return noise
    if isinstance(noise, str):
        return noise_preset(noise, robot)
    raise TypeError(f"noise: expected a preset name ({', '.join(NOISE_PRESETS)}) or a NoiseParams, got {noise!r}")
