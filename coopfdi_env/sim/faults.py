"""The fault catalogue, scenario parsing and per-episode fault sampling.

Eleven faults (the README, *Faults*): the seven layer-1 faults H1..H7 of the paper (section 2.3) and
the four layer-2 sensor faults. A fault has an onset time; before it the robot is healthy.

``magnitude`` means, per fault:

* slips: the traction fraction, in (0, 1), default 0.4 (the paper's lambda, mu). The kinematic
  plant transmits exactly that fraction of the wheel's rim speed; in the pymunk plant the wheel's
  contact moves at that fraction of the rim speed and its friction limit is cut by it, so under
  load (a wall, a peer, a locked partner wheel) it loses more.
* ``sonar_offset``: metres added to every reading; ``compass_offset``: degrees added.
* ``sonar_stuck``: the constant the sonar reads, metres; ``compass_stuck``: the constant heading
  the compass reads, degrees. A stuck sensor returns that one value, without noise.
* stuck wheels and encoder faults take no magnitude (``None``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from coopfdi_env._checks import real

__all__ = [
    "ACTUATOR_FAULTS",
    "SENSOR_FAULTS",
    "FAULTS",
    "FaultSpec",
    "FaultDistribution",
    "parse_faults",
    "sample_faults",
    "fault_layer",
]

ACTUATOR_FAULTS = (
    "right_wheel_slip",
    "left_wheel_slip",
    "right_wheel_stuck",
    "left_wheel_stuck",
    "both_wheels_stuck",
    "right_encoder_zero",
    "left_encoder_zero",
)
SENSOR_FAULTS = ("sonar_offset", "sonar_stuck", "compass_offset", "compass_stuck")
FAULTS = ACTUATOR_FAULTS + SENSOR_FAULTS

_NO_MAGNITUDE = frozenset(
    {"right_wheel_stuck", "left_wheel_stuck", "both_wheels_stuck", "right_encoder_zero", "left_encoder_zero"}
)
DEFAULT_SLIP_TRACTION = 0.4  # the paper's lambda, mu for M1 and M2


def fault_layer(fault: str) -> int:
    """1 for the continuous layer's faults, 2 for the cooperative layer's."""
    return 1 if fault in ACTUATOR_FAULTS else 2


def truth_report(code: int, onset_s: float, magnitude: float, in_collision: bool) -> dict:
    """A robot's ``info["truth"]`` from its fault table entries (``arrays.FaultTable``: ``code`` an index
    into ``FAULTS``, -1 healthy; ``magnitude`` NaN where there is none): ``{"fault", "onset_s",
    "magnitude", "in_collision"}``, None where there is no fault or no magnitude."""
    c, m = int(code), float(magnitude)
    return {
        "fault": None if c < 0 else FAULTS[c],
        "onset_s": None if c < 0 else float(onset_s),
        "magnitude": None if c < 0 or math.isnan(m) else m,
        "in_collision": bool(in_collision),
    }


@dataclass(frozen=True)
class FaultSpec:
    """One fault on one robot: ``robot`` is the robot's index (robot_0 is 0)."""

    robot: int
    fault: str
    onset_s: float
    magnitude: float | None

    def active(self, time_s: float) -> bool:
        return time_s >= self.onset_s


_real = real


def check_magnitude(fault: str, magnitude, what: str, sonar_range_m: float) -> float | None:
    """Validate (and default) a fault's magnitude; see the module docstring for its meaning."""
    if fault in _NO_MAGNITUDE:
        if magnitude is not None:
            raise ValueError(f"{what}: {fault} takes no magnitude, got {magnitude!r}")
        return None
    if fault.endswith("_slip"):
        if magnitude is None:
            return DEFAULT_SLIP_TRACTION
        m = _real(magnitude, what)
        if not 0.0 < m < 1.0:
            raise ValueError(f"{what}: expected a traction fraction in (0, 1) for {fault}, got {m!r}")
        return m
    if magnitude is None:
        raise ValueError(f"{what}: {fault} needs a magnitude ({_MAGNITUDE_HELP[fault]})")
    m = _real(magnitude, what)
    if fault == "sonar_stuck" and not 0.0 <= m <= sonar_range_m:
        raise ValueError(f"{what}: expected a sonar_stuck reading in [0, {sonar_range_m}] m, got {m!r}")
    if fault == "compass_stuck" and not 0.0 <= m < 360.0:
        raise ValueError(f"{what}: expected a compass_stuck heading in [0, 360) deg, got {m!r}")
    if fault.endswith("_offset") and m == 0.0:
        raise ValueError(f"{what}: an offset of 0 is no fault; expected a non-zero {fault} magnitude")
    return m


_MAGNITUDE_HELP = {
    "sonar_offset": "metres added to each reading, non-zero",
    "compass_offset": "degrees added to each reading, non-zero",
    "sonar_stuck": "the constant reading, metres",
    "compass_stuck": "the constant heading, degrees in [0, 360)",
}


def parse_faults(
    faults, agents: Sequence[str], sonar_range_m: float, episode_s: float | None = None
) -> tuple[FaultSpec, ...]:
    """Validate ``options["faults"]``: a list of ``{"agent", "fault", "onset_s"[, "magnitude"]}``.

    At most one fault per robot. Raises ValueError or TypeError naming what is valid.
    """
    if isinstance(faults, (str, bytes, Mapping)) or not isinstance(faults, Sequence):
        raise TypeError(f"options['faults']: expected a list of fault dicts, got {type(faults).__name__}")
    allowed = {"agent", "fault", "onset_s", "magnitude"}
    specs: list[FaultSpec] = []
    seen: set[int] = set()
    for k, item in enumerate(faults):
        what = f"options['faults'][{k}]"
        if not isinstance(item, Mapping):
            raise TypeError(f"{what}: expected a dict with keys agent, fault, onset_s, magnitude; got {item!r}")
        extra = set(item) - allowed
        if extra:
            raise ValueError(f"{what}: unknown key(s) {sorted(extra)}; expected some of {sorted(allowed)}")
        agent = item.get("agent")
        if agent not in agents:
            raise ValueError(f"{what}: unknown agent {agent!r}; expected one of {', '.join(agents)}")
        fault = item.get("fault")
        if fault not in FAULTS:
            raise ValueError(f"{what}: unknown fault {fault!r}; expected one of {', '.join(FAULTS)}")
        if "onset_s" not in item:
            raise ValueError(f"{what}: missing onset_s (seconds from the start of the episode, >= 0)")
        onset = _real(item["onset_s"], f"{what}['onset_s']")
        if onset < 0:
            raise ValueError(f"{what}: expected onset_s >= 0, got {onset!r}")
        if episode_s is not None and onset > episode_s:
            raise ValueError(f"{what}: expected onset_s <= the episode length {episode_s} s, got {onset!r}")
        magnitude = check_magnitude(fault, item.get("magnitude"), f"{what}['magnitude']", sonar_range_m)
        robot = list(agents).index(agent)
        if robot in seen:
            raise ValueError(f"{what}: {agent} already has a fault; at most one fault per robot")
        seen.add(robot)
        specs.append(FaultSpec(robot, fault, onset, magnitude))
    return tuple(sorted(specs, key=lambda s: s.robot))


@dataclass(frozen=True)
class FaultDistribution:
    """How faults are drawn per episode when ``reset`` gets no ``options["faults"]``.

    Each robot independently is healthy with ``p_healthy``, else gets one actuator fault with
    probability ``p_actuator`` (renormalised against ``p_sensor``) uniformly among the seven,
    else one sensor fault uniformly among the four. Onsets are uniform in ``onset_range_s``.
    Offsets are uniform in the given ranges with a random sign; stuck readings are uniform over
    the sensor's range; slips use ``slip_traction``.
    """

    p_healthy: float = 0.4
    p_actuator: float = 0.3
    p_sensor: float = 0.3
    onset_range_s: tuple[float, float] = (2.0, 20.0)
    slip_traction: float = DEFAULT_SLIP_TRACTION
    sonar_offset_range_m: tuple[float, float] = (0.1, 0.5)
    compass_offset_range_deg: tuple[float, float] = (1.0, 5.0)
    actuator_faults: tuple[str, ...] = ACTUATOR_FAULTS
    sensor_faults: tuple[str, ...] = SENSOR_FAULTS

    def __post_init__(self) -> None:
        ps = (self.p_healthy, self.p_actuator, self.p_sensor)
        for name, p in zip(("p_healthy", "p_actuator", "p_sensor"), ps):
            p = _real(p, f"FaultDistribution.{name}")
            if p < 0:
                raise ValueError(f"FaultDistribution.{name}: expected a probability >= 0, got {p!r}")
        if not math.isclose(sum(ps), 1.0, abs_tol=1e-9):
            raise ValueError(f"FaultDistribution: expected p_healthy + p_actuator + p_sensor == 1, got {sum(ps)!r}")
        lo, hi = self.onset_range_s
        if not 0 <= lo <= hi:
            raise ValueError(f"FaultDistribution.onset_range_s: expected 0 <= low <= high, got {(lo, hi)!r}")
        if not 0 < self.slip_traction < 1:
            raise ValueError(f"FaultDistribution.slip_traction: expected (0, 1), got {self.slip_traction!r}")
        for name in ("sonar_offset_range_m", "compass_offset_range_deg"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                raise ValueError(f"FaultDistribution.{name}: expected 0 < low <= high, got {(lo, hi)!r}")
        for name, valid in (("actuator_faults", ACTUATOR_FAULTS), ("sensor_faults", SENSOR_FAULTS)):
            chosen = tuple(getattr(self, name))
            bad = [f for f in chosen if f not in valid]
            if bad or not chosen:
                raise ValueError(f"FaultDistribution.{name}: expected a non-empty subset of {valid}, got {chosen!r}")
            object.__setattr__(self, name, chosen)


def sample_faults(
    rng: np.random.Generator, n_robots: int, dist: FaultDistribution, sonar_range_m: float
) -> tuple[FaultSpec, ...]:
    """Draw one episode's faults; the same generator state gives the same faults."""
    specs = []
    for robot in range(n_robots):
        u = rng.random()
        if u < dist.p_healthy:
            continue
        if u < dist.p_healthy + dist.p_actuator:
            fault = dist.actuator_faults[rng.integers(len(dist.actuator_faults))]
        else:
            fault = dist.sensor_faults[rng.integers(len(dist.sensor_faults))]
        onset = float(rng.uniform(*dist.onset_range_s))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        if fault.endswith("_slip"):
            magnitude = dist.slip_traction
        elif fault == "sonar_offset":
            magnitude = sign * float(rng.uniform(*dist.sonar_offset_range_m))
        elif fault == "compass_offset":
            magnitude = sign * float(rng.uniform(*dist.compass_offset_range_deg))
        elif fault == "sonar_stuck":
            magnitude = float(rng.uniform(0.0, sonar_range_m))
        elif fault == "compass_stuck":
            magnitude = float(rng.uniform(0.0, 360.0))
        else:
            magnitude = None
        specs.append(FaultSpec(robot, fault, onset, magnitude))
    return tuple(specs)
