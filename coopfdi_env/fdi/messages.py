"""What a robot reads, sends and reports in layer 2 (paper section 4): readings, messages, test reports.

Plain frozen records, validated on construction; the diagnoser (:mod:`coopfdi_env.fdi.cooperative`)
consumes :class:`Reading` and produces :class:`MeetingRecord`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np

from coopfdi_env._checks import real

__all__ = ["PeerSighting", "Reading", "readings_from_arrays", "MeetingMessage", "TestReport", "MeetingRecord"]


def _real(obj: str, name: str, value: Any) -> float:
    return real(value, f"{obj}.{name}")


class PeerSighting(NamedTuple):
    """A peer in view: bearing from the viewer's heading (CCW positive, deg), distance (m) if known."""

    bearing_deg: float
    distance_m: float | None = None


@dataclass(frozen=True)
class Reading:
    """What one robot's own sensors report this step.

    ``peers`` maps a peer's index to its :class:`PeerSighting` (or a ``(bearing_deg,
    distance_m_or_None)`` pair) for the peers the camera sees with line of sight; ``sonar_m`` is
    the distance to the nearest thing ahead (the sonar's maximum range when nothing).
    """

    compass_deg: float
    sonar_m: float
    peers: Mapping[int, PeerSighting] = field(default_factory=dict)

    def __post_init__(self) -> None:
        compass = _real("Reading", "compass_deg", self.compass_deg)
        sonar = _real("Reading", "sonar_m", self.sonar_m)
        if sonar < 0:
            raise ValueError(f"Reading.sonar_m: expected a distance >= 0, got {self.sonar_m!r}")
        if not isinstance(self.peers, Mapping):
            raise TypeError(
                f"Reading.peers: expected a mapping peer index -> (bearing_deg, distance_m), got {self.peers!r}"
            )
        peers = {}
        for key, value in self.peers.items():
            if isinstance(key, bool) or not isinstance(key, numbers.Integral) or key < 0:
                raise TypeError(f"Reading.peers: expected int peer indices >= 0, got key {key!r}")
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
                raise TypeError(f"Reading.peers[{key}]: expected (bearing_deg, distance_m or None), got {value!r}")
            bearing = _real("Reading", f"peers[{key}].bearing_deg", value[0])
            distance = value[1]
            if distance is not None:
                distance = _real("Reading", f"peers[{key}].distance_m", distance)
                if distance < 0:
                    raise ValueError(f"Reading.peers[{key}].distance_m: expected >= 0 or None, got {value[1]!r}")
            peers[int(key)] = PeerSighting(bearing, distance)
        object.__setattr__(self, "compass_deg", compass)
        object.__setattr__(self, "sonar_m", sonar)
        object.__setattr__(self, "peers", MappingProxyType(peers))

    @classmethod
    def _checked(cls, compass_deg: float, sonar_m: float, peers: dict[int, PeerSighting]) -> Reading:
        """A Reading of values the caller has checked as ``__post_init__`` would (floats, finite,
        distances >= 0, int keys), without checking them again."""
        reading = object.__new__(cls)
        object.__setattr__(reading, "compass_deg", compass_deg)
        object.__setattr__(reading, "sonar_m", sonar_m)
        object.__setattr__(reading, "peers", MappingProxyType(peers))
        return reading


def readings_from_arrays(
    compass_deg: Sequence[float],
    sonar_m: Sequence[float],
    visible: Any,
    bearing_deg: Any,
    distance_m: Any = None,
) -> list[Reading]:
    """One :class:`Reading` per robot from team arrays (the simulator's ``Measurements`` layout).

    ``visible[i][j]``: robot i sees robot j; ``bearing_deg[i][j]``: its bearing, deg, CCW
    positive; ``distance_m[i][j]`` (optional): a camera distance estimate, m.
    """
    n = len(compass_deg)
    vis = np.asarray(visible, dtype=bool)
    bearing = np.asarray(bearing_deg, dtype=float)
    if len(sonar_m) != n or vis.shape != (n, n) or bearing.shape != (n, n):
        raise ValueError(
            f"readings_from_arrays: expected compass_deg and sonar_m of length n and (n, n) visible and "
            f"bearing_deg, got lengths {n}, {len(sonar_m)} and shapes {vis.shape}, {bearing.shape}"
        )
    dist = None if distance_m is None else np.asarray(distance_m, dtype=float)
    fast = _checked_rows(compass_deg, sonar_m, vis, bearing, dist)
    if fast is not None:
        return fast
    out = []  # something to refuse: Reading says what
    for i in range(n):
        peers = {
            j: (float(bearing[i, j]), None if dist is None else float(dist[i, j]))
            for j in range(n)
            if j != i and vis[i, j]
        }
        out.append(Reading(float(compass_deg[i]), float(sonar_m[i]), peers))
    return out


def _checked_rows(compass_deg, sonar_m, vis: np.ndarray, bearing: np.ndarray, dist) -> list[Reading] | None:
    """``readings_from_arrays``' Readings when its arrays pass Reading's checks (floats, finite,
    distances >= 0), checked on the floats of ``tolist`` (the same values as one Reading at a
    time); None when something fails them."""
    if not all(isinstance(a, np.ndarray) and a.dtype.kind == "f" for a in (compass_deg, sonar_m)):
        return None
    compass, sonar = compass_deg.tolist(), sonar_m.tolist()
    if not all(map(math.isfinite, compass)) or not all(s >= 0.0 and math.isfinite(s) for s in sonar):
        return None
    n = len(compass)
    visible, bearings = vis.tolist(), bearing.tolist()
    distances = None if dist is None else dist.tolist()
    out = []
    for i in range(n):
        peers = {}
        for j, seen in enumerate(visible[i]):
            if seen and j != i:
                b, d = bearings[i][j], None if distances is None else distances[i][j]
                if not math.isfinite(b) or (d is not None and not (d >= 0.0 and math.isfinite(d))):
                    return None
                peers[j] = PeerSighting(b, d)
        out.append(Reading._checked(compass[i], sonar[i], peers))
    return out


@dataclass(frozen=True)
class MeetingMessage:
    """What a robot sends its peer when a meeting completes: its own averages."""

    sender: int
    receiver: int
    meeting_id: int
    n_sonar: int
    n_compass: int
    sonar_mean_m: float  # mean of the sender's first n_sonar sonar readings
    heading_mean_deg: float  # mean of the sender's first n_compass compass readings
    bearing_mean_deg: float  # mean of the sender's bearing to the receiver over the same readings
    gap_mean_m: float | None = None  # mean of the sender's camera gap to the receiver (None: no camera range)


@dataclass(frozen=True)
class TestReport:
    """One robot's outcome of one pairwise test, as reported to the coordination layer."""

    __test__ = False  # not a pytest test class

    meeting_id: int
    robot: int
    peer: int
    sensor: str  # "sonar" | "compass"
    passed: bool
    difference: float  # own minus peer: m for the sonar, deg for the compass
    threshold: float
    flat: bool  # the robot's own readings of this sensor showed no noise (stuck evidence)
    saturated: bool = False  # some of its own sonar readings were clipped at 0 m
    void: bool = False  # made but not counted: both sonars ranged something nearer than the peer
    constant: bool = False  # the robot's own readings of this sensor were all one value (a stuck sensor)
    varied: bool = False  # its readings of this sensor changed between its previous test and this one's end

    def as_dict(self) -> dict[str, Any]:
        return {
            "meeting_id": self.meeting_id,
            "robot": self.robot,
            "peer": self.peer,
            "sensor": self.sensor,
            "passed": self.passed,
            "difference": self.difference,
            "threshold": self.threshold,
            "flat": self.flat,
            "saturated": self.saturated,
            "void": self.void,
            "constant": self.constant,
            "varied": self.varied,
        }


@dataclass(frozen=True)
class MeetingRecord:
    """A completed meeting: who, when (step indices from 0), the two messages and the four reports."""

    meeting_id: int
    robots: tuple[int, int]
    start_step: int
    end_step: int
    messages: tuple[MeetingMessage, MeetingMessage]
    reports: tuple[TestReport, ...]

    def as_dict(self) -> dict[str, Any]:
        """Plain Python objects, fresh on every call (for an env's info)."""
        return {
            "meeting_id": self.meeting_id,
            "robots": list(self.robots),
            "start_step": self.start_step,
            "end_step": self.end_step,
            "tests": [r.as_dict() for r in self.reports],
        }
