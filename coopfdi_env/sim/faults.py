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

Beyond the paper (docs/faults.md): a fault's *profile* says how it acts over time.

* ``"abrupt"`` (the default, the paper's): at its full magnitude from ``onset_s`` on.
* ``"incipient"``: its magnitude grows linearly from ``onset_s`` over ``ramp_s`` seconds; at time
  t the level is ``min(1, (t - onset_s) / ramp_s)``. An offset adds ``level x magnitude``; a
  slip's traction is ``1 - level x (1 - magnitude)`` (the traction *loss* grows). Only slips and
  offsets can be incipient (a stuck wheel or sensor, an encoder that reads zero, has no size).
* ``"intermittent"``: on for ``on_s`` seconds, then off for ``off_s``, repeating from
  ``onset_s``: it acts at t where ``(t - onset_s) mod (on_s + off_s) < on_s``. Any fault.

A robot may have up to :data:`MAX_FAULTS_PER_ROBOT` faults, on different components (:data:`COMPONENTS`:
a wheel, an encoder, the sonar, the compass); ``both_wheels_stuck`` takes both wheels. The
fraction of a fault's magnitude acting at a time is its *level* (0 before the onset or in an off
period, 1 when a fault without a magnitude acts): ``kernels.level`` computes it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from coopfdi_env._checks import real

from . import kernels

__all__ = [
    "ACTUATOR_FAULTS",
    "SENSOR_FAULTS",
    "FAULTS",
    "PROFILES",
    "INCIPIENT_FAULTS",
    "COMPONENTS",
    "MAX_FAULTS_PER_ROBOT",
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

PROFILES = ("abrupt", "incipient", "intermittent")  # index = the fault table's profile code
INCIPIENT_FAULTS = ("right_wheel_slip", "left_wheel_slip", "sonar_offset", "compass_offset")
MAX_FAULTS_PER_ROBOT = 2
COMPONENTS = {  # what each fault breaks: two faults of one robot must not share a component
    "right_wheel_slip": ("right_wheel",),
    "left_wheel_slip": ("left_wheel",),
    "right_wheel_stuck": ("right_wheel",),
    "left_wheel_stuck": ("left_wheel",),
    "both_wheels_stuck": ("right_wheel", "left_wheel"),
    "right_encoder_zero": ("right_encoder",),
    "left_encoder_zero": ("left_encoder",),
    "sonar_offset": ("sonar",),
    "sonar_stuck": ("sonar",),
    "compass_offset": ("compass",),
    "compass_stuck": ("compass",),
}


def fault_layer(fault: str) -> int:
    """1 for the continuous layer's faults, 2 for the cooperative layer's."""
    return 1 if fault in ACTUATOR_FAULTS else 2


def truth_report(code: int, onset_s: float, magnitude: float, in_collision: bool, slots=None) -> dict:
    """A robot's ``info["truth"]`` from its fault table entries (``arrays.FaultTable``: ``code`` an index
    into ``FAULTS``, -1 healthy; ``magnitude`` NaN where there is none): ``{"fault", "onset_s",
    "magnitude", "in_collision"}``, None where there is no fault or no magnitude. These are the
    robot's first fault's (its first table slot).

    ``slots``: the robot's whole table row, ``(codes, onsets, magnitudes, profiles, ramps, ons, offs,
    levels)``, each of :data:`MAX_FAULTS_PER_ROBOT` entries (``levels``: each fault's level at the
    info's time). When the robot has more than one abrupt fault's schedule (an incipient or
    intermittent fault, or a second fault), the report gains ``"profile"`` (the first fault's) and
    ``"faults"``: one dict per fault, in slot order, ``{"fault", "onset_s", "magnitude", "profile",
    "ramp_s", "on_s", "off_s", "level"}`` (None where a key does not apply). For one abrupt fault, or
    none, the report is the four keys alone, as before.
    """
    c, m = int(code), float(magnitude)
    out = {
        "fault": None if c < 0 else FAULTS[c],
        "onset_s": None if c < 0 else float(onset_s),
        "magnitude": None if c < 0 or math.isnan(m) else m,
        "in_collision": bool(in_collision),
    }
    if slots is None:
        return out
    codes, onsets, magnitudes, profiles, ramps, ons, offs, levels = slots
    if int(profiles[0]) <= 0 and all(int(k) < 0 for k in codes[1:]):
        return out

    def value(x) -> float | None:
        x = float(x)
        return None if math.isnan(x) else x

    out["profile"] = PROFILES[int(profiles[0])] if c >= 0 else None
    out["faults"] = [
        {
            "fault": FAULTS[int(codes[k])],
            "onset_s": float(onsets[k]),
            "magnitude": value(magnitudes[k]),
            "profile": PROFILES[int(profiles[k])],
            "ramp_s": value(ramps[k]),
            "on_s": value(ons[k]),
            "off_s": value(offs[k]),
            "level": float(levels[k]),
        }
        for k in range(len(codes))
        if int(codes[k]) >= 0
    ]
    return out


def fault_slots(table, time_s, k: int, i: int):
    """Team k's robot i's ``slots`` for :func:`truth_report` from a fault table (``arrays.FaultTable``)
    at the teams' times ``time_s`` (E,), or None when it has one abrupt fault or none (so no level is
    computed for the paper's faults)."""
    if table.profile[k, i, 0] <= 0 and not (table.codes[k, i, 1:] >= 0).any():
        return None
    time = np.asarray(time_s, dtype=np.float64)[k : k + 1]
    row = [getattr(table, name)[k : k + 1] for name in ("codes", "onsets_s", "profile", "ramp_s", "on_s", "off_s")]
    lv = kernels.levels(*row, time)[0, i]
    return (
        table.codes[k, i], table.onsets_s[k, i], table.magnitudes[k, i], table.profile[k, i],
        table.ramp_s[k, i], table.on_s[k, i], table.off_s[k, i], lv,
    )  # fmt: skip


@dataclass(frozen=True)
class FaultSpec:
    """One fault on one robot: ``robot`` is the robot's index (robot_0 is 0). ``profile`` is one of
    :data:`PROFILES`; ``ramp_s`` is set for an incipient fault, ``on_s`` and ``off_s`` for an
    intermittent one (None otherwise); see the module docstring."""

    robot: int
    fault: str
    onset_s: float
    magnitude: float | None
    profile: str = "abrupt"
    ramp_s: float | None = None
    on_s: float | None = None
    off_s: float | None = None

    def option(self, agents: Sequence[str]) -> dict:
        """This fault as an ``options["faults"]`` entry (``agents[robot]`` its agent; only the keys that
        apply): ``parse_faults`` gives this spec back."""
        item = {"agent": agents[self.robot], "fault": self.fault, "onset_s": self.onset_s}
        if self.magnitude is not None:
            item["magnitude"] = self.magnitude
        if self.profile != "abrupt":
            item["profile"] = self.profile
        for key in ("ramp_s", "on_s", "off_s"):
            if getattr(self, key) is not None:
                item[key] = getattr(self, key)
        return item

    def active(self, time_s: float) -> bool:
        """The fault has started by ``time_s`` (an intermittent fault may be in an off period)."""
        return time_s >= self.onset_s

    def level(self, time_s: float) -> float:
        """The fraction of the magnitude acting at ``time_s``: ``kernels.level``, as the kernels apply it."""
        nan = math.nan
        return float(
            kernels.level(
                PROFILES.index(self.profile), float(self.onset_s),
                nan if self.ramp_s is None else float(self.ramp_s),
                nan if self.on_s is None else float(self.on_s),
                nan if self.off_s is None else float(self.off_s),
                float(time_s),
            )
        )  # fmt: skip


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


_PROFILE_KEYS = {"abrupt": (), "incipient": ("ramp_s",), "intermittent": ("on_s", "off_s")}
_TIME_KEYS = ("ramp_s", "on_s", "off_s")


def check_profile(fault: str, item: Mapping, what: str) -> tuple[str, float | None, float | None, float | None]:
    """Validate a fault entry's ``profile`` and its times (``ramp_s``; ``on_s``, ``off_s``): returns
    ``(profile, ramp_s, on_s, off_s)``, None where a time does not apply. See the module docstring."""
    profile = item.get("profile", "abrupt")
    if profile is None:
        profile = "abrupt"
    if profile not in PROFILES:
        raise ValueError(f"{what}: unknown profile {profile!r}; expected one of {', '.join(PROFILES)}")
    if profile == "incipient" and fault not in INCIPIENT_FAULTS:
        raise ValueError(
            f"{what}: {fault} cannot be incipient (it has no size to grow); "
            f"the incipient faults are {', '.join(INCIPIENT_FAULTS)}"
        )
    needed = _PROFILE_KEYS[profile]
    times: dict[str, float | None] = dict.fromkeys(_TIME_KEYS)
    for key in _TIME_KEYS:
        given = item.get(key)
        if key not in needed:
            if given is not None:
                users = [p for p, keys in _PROFILE_KEYS.items() if key in keys]
                raise ValueError(f"{what}: {key} applies only to profile {users[0]!r}, not {profile!r}")
            continue
        if given is None:
            raise ValueError(f"{what}: profile {profile!r} needs {', '.join(needed)} (seconds, > 0)")
        t = _real(given, f"{what}['{key}']")
        if not t > 0:
            raise ValueError(f"{what}: expected {key} > 0 s, got {t!r}")
        times[key] = t
    return profile, times["ramp_s"], times["on_s"], times["off_s"]


FAULT_KEYS = ("agent", "fault", "onset_s", "magnitude", "profile", "ramp_s", "on_s", "off_s")


def parse_faults(
    faults, agents: Sequence[str], sonar_range_m: float, episode_s: float | None = None
) -> tuple[FaultSpec, ...]:
    """Validate ``options["faults"]``: a list of ``{"agent", "fault", "onset_s"[, "magnitude"][, "profile",
    "ramp_s", "on_s", "off_s"]}`` (the profile keys: the module docstring).

    At most :data:`MAX_FAULTS_PER_ROBOT` faults per robot, on different components (:data:`COMPONENTS`).
    Returned by robot, a robot's faults in the order given (its table slots). Raises ValueError or
    TypeError naming what is valid.
    """
    if isinstance(faults, (str, bytes, Mapping)) or not isinstance(faults, Sequence):
        raise TypeError(f"options['faults']: expected a list of fault dicts, got {type(faults).__name__}")
    allowed = set(FAULT_KEYS)
    specs: list[FaultSpec] = []
    seen: dict[int, list[str]] = {}
    for k, item in enumerate(faults):
        what = f"options['faults'][{k}]"
        if not isinstance(item, Mapping):
            raise TypeError(f"{what}: expected a dict with keys {', '.join(FAULT_KEYS)}; got {item!r}")
        extra = set(item) - allowed
        if extra:
            raise ValueError(f"{what}: unknown key(s) {sorted(extra)}; expected some of {list(FAULT_KEYS)}")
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
        profile, ramp, on, off = check_profile(fault, item, what)
        robot = list(agents).index(agent)
        had = seen.setdefault(robot, [])
        if len(had) >= MAX_FAULTS_PER_ROBOT:
            raise ValueError(f"{what}: {agent} already has {len(had)} faults; at most {MAX_FAULTS_PER_ROBOT} per robot")
        for other in had:
            shared = sorted(set(COMPONENTS[fault]) & set(COMPONENTS[other]))
            if shared:
                raise ValueError(
                    f"{what}: {agent} already has {other} on its {', '.join(shared)}; two faults of one robot "
                    f"must be on different components ({fault} breaks {', '.join(COMPONENTS[fault])})"
                )
        had.append(fault)
        specs.append(FaultSpec(robot, fault, onset, magnitude, profile, ramp, on, off))
    return tuple(sorted(specs, key=lambda s: s.robot))


@dataclass(frozen=True)
class FaultDistribution:
    """How faults are drawn per episode when ``reset`` gets no ``options["faults"]``.

    Each robot independently is healthy with ``p_healthy``, else gets one actuator fault with
    probability ``p_actuator`` (renormalised against ``p_sensor``) uniformly among the seven,
    else one sensor fault uniformly among the four. Onsets are uniform in ``onset_range_s``.
    Offsets are uniform in the given ranges with a random sign; stuck readings are uniform over
    the sensor's range; slips use ``slip_traction``, or a traction uniform in
    ``slip_traction_range`` where that is given.

    Beyond the paper (docs/faults.md), each off by default:

    * ``profiles``: each fault's profile is drawn uniformly among those of ``profiles`` that apply
      to it (``"incipient"`` only to :data:`INCIPIENT_FAULTS`; a fault none applies to is abrupt);
      an incipient fault's ``ramp_s`` is uniform in ``ramp_range_s``, an intermittent one's
      ``on_s`` and ``off_s`` in ``on_range_s`` and ``off_range_s``.
    * ``p_second_fault``: a faulty robot gets a second fault with this probability, drawn
      uniformly among ``second_faults`` (None: ``actuator_faults + sensor_faults``) on components
      its first leaves intact, with an onset, a magnitude and a profile of its own, drawn as the
      first's (none where no fault of the pool is on an intact component).

    The defaults draw what the paper's campaigns draw, from the same random numbers: a
    distribution that uses none of these options gives the same faults, bit for bit, as before
    they existed. :meth:`unseen` is the held-out mix of the new kinds.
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
    profiles: tuple[str, ...] = ("abrupt",)
    ramp_range_s: tuple[float, float] = (5.0, 20.0)
    on_range_s: tuple[float, float] = (0.5, 3.0)
    off_range_s: tuple[float, float] = (0.5, 3.0)
    p_second_fault: float = 0.0
    slip_traction_range: tuple[float, float] | None = None
    second_faults: tuple[str, ...] | None = None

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
        for name in ("sonar_offset_range_m", "compass_offset_range_deg", "ramp_range_s", "on_range_s", "off_range_s"):
            lo, hi = self._pair(name)
            if not 0 < lo <= hi:
                raise ValueError(f"FaultDistribution.{name}: expected 0 < low <= high, got {(lo, hi)!r}")
        if self.slip_traction_range is not None:
            lo, hi = self._pair("slip_traction_range")
            if not 0 < lo <= hi < 1:
                raise ValueError(
                    f"FaultDistribution.slip_traction_range: expected None or 0 < low <= high < 1, got {(lo, hi)!r}"
                )
        for name, valid in (("actuator_faults", ACTUATOR_FAULTS), ("sensor_faults", SENSOR_FAULTS)):
            chosen = tuple(getattr(self, name))
            bad = [f for f in chosen if f not in valid]
            if bad or not chosen:
                raise ValueError(f"FaultDistribution.{name}: expected a non-empty subset of {valid}, got {chosen!r}")
            object.__setattr__(self, name, chosen)
        if isinstance(self.profiles, str):
            raise TypeError(f"FaultDistribution.profiles: expected a tuple of profile names, got {self.profiles!r}")
        profiles = tuple(self.profiles)
        if not profiles or any(p not in PROFILES for p in profiles) or len(set(profiles)) != len(profiles):
            raise ValueError(
                f"FaultDistribution.profiles: expected a non-empty subset of {PROFILES} (no repeats), got {profiles!r}"
            )
        object.__setattr__(self, "profiles", profiles)
        if self.second_faults is not None:
            if isinstance(self.second_faults, str):
                raise TypeError(
                    f"FaultDistribution.second_faults: expected None or a tuple of fault names, got {self.second_faults!r}"
                )
            second = tuple(self.second_faults)
            if not second or any(f not in FAULTS for f in second) or len(set(second)) != len(second):
                raise ValueError(
                    f"FaultDistribution.second_faults: expected None or a non-empty subset of {FAULTS} (no repeats), "
                    f"got {second!r}"
                )
            object.__setattr__(self, "second_faults", second)
        p2 = _real(self.p_second_fault, "FaultDistribution.p_second_fault")
        if not 0 <= p2 <= 1:
            raise ValueError(f"FaultDistribution.p_second_fault: expected a probability in [0, 1], got {p2!r}")

    def _pair(self, name: str) -> tuple[float, float]:
        value = getattr(self, name)
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
            raise TypeError(f"FaultDistribution.{name}: expected a pair (low, high), got {value!r}")
        pair = (_real(value[0], f"FaultDistribution.{name}[0]"), _real(value[1], f"FaultDistribution.{name}[1]"))
        object.__setattr__(self, name, pair)
        return pair

    @classmethod
    def unseen(cls) -> FaultDistribution:
        """The held-out "unseen" distribution: faults the paper's campaigns never draw (docs/faults.md).

        Every robot faulty with 0.75 (actuator 0.35, sensor 0.4); each fault abrupt, incipient
        (ramp 5-20 s; slips and offsets only) or intermittent (on and off 0.5-3 s), uniformly among
        those that apply; a second fault on another component with 0.3; slips milder than the
        design's 0.4 (traction 0.5-0.8); offsets under twice the layer-2 thresholds (sonar
        0.025-0.1 m against D_THs = 0.05 m, compass 0.25-1.0 deg against D_THc = 0.5 deg:
        ``CoopParams.threshold_sonar_m``, ``threshold_compass_deg``). Onsets 2-20 s, as the default.
        """
        return cls(
            p_healthy=0.25,
            p_actuator=0.35,
            p_sensor=0.4,
            slip_traction_range=(0.5, 0.8),
            sonar_offset_range_m=(0.025, 0.1),
            compass_offset_range_deg=(0.25, 1.0),
            profiles=PROFILES,
            ramp_range_s=(5.0, 20.0),
            on_range_s=(0.5, 3.0),
            off_range_s=(0.5, 3.0),
            p_second_fault=0.3,
        )


def _draw_fault(rng: np.random.Generator, robot: int, fault: str, dist: FaultDistribution, sonar_range_m: float):
    """One fault's onset, magnitude and profile, drawn in this order (the first three draws are those
    of the paper's distribution; the others happen only where its options ask for them)."""
    onset = float(rng.uniform(*dist.onset_range_s))
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if fault.endswith("_slip"):
        magnitude = dist.slip_traction
        if dist.slip_traction_range is not None:
            magnitude = float(rng.uniform(*dist.slip_traction_range))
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
    choices = [p for p in dist.profiles if p != "incipient" or fault in INCIPIENT_FAULTS] or ["abrupt"]
    profile = choices[int(rng.integers(len(choices)))] if len(choices) > 1 else choices[0]
    ramp = on = off = None
    if profile == "incipient":
        ramp = float(rng.uniform(*dist.ramp_range_s))
    elif profile == "intermittent":
        on, off = float(rng.uniform(*dist.on_range_s)), float(rng.uniform(*dist.off_range_s))
    return FaultSpec(robot, fault, onset, magnitude, profile, ramp, on, off)


def sample_faults(
    rng: np.random.Generator, n_robots: int, dist: FaultDistribution, sonar_range_m: float
) -> tuple[FaultSpec, ...]:
    """Draw one episode's faults; the same generator state gives the same faults (a robot's, in slot order)."""
    specs = []
    pool = dist.actuator_faults + dist.sensor_faults if dist.second_faults is None else dist.second_faults
    for robot in range(n_robots):
        u = rng.random()
        if u < dist.p_healthy:
            continue
        if u < dist.p_healthy + dist.p_actuator:
            fault = dist.actuator_faults[rng.integers(len(dist.actuator_faults))]
        else:
            fault = dist.sensor_faults[rng.integers(len(dist.sensor_faults))]
        first = _draw_fault(rng, robot, fault, dist, sonar_range_m)
        specs.append(first)
        if dist.p_second_fault > 0 and rng.random() < dist.p_second_fault:
            free = [f for f in pool if not set(COMPONENTS[f]) & set(COMPONENTS[fault])]
            if free:
                second = free[int(rng.integers(len(free)))]
                specs.append(_draw_fault(rng, robot, second, dist, sonar_range_m))
    return tuple(specs)
