"""Layer 2: cooperative FDI of the team's redundant sonars and compasses (paper section 4).

A plain class, :class:`CooperativeDiagnoser`; it knows nothing of Gymnasium or PettingZoo (the
wrappers are thin adapters around it).

Method
======
When two robots *meet* (each sees the other in its camera, squarely in front, close enough) each
takes n readings of its sonar and its compass; the averages are exchanged, and each robot runs
two pairwise tests (section 4.1):

* **sonar**: the two distances must agree, ``d = mean_sonar_i - mean_sonar_j``;
* **compass**: the two headings must differ by 180 deg. Robots are never perfectly aligned, so
  each heading is corrected by that robot's own camera bearing to its peer, which turns it into
  the world direction of the line between them:
  ``d = wrap180(h_i + b_i - h_j - b_j - 180)`` (direction i->j minus direction j->i minus 180).
  Bearings are relative to the robot's own heading, counter-clockwise positive, in degrees.

A test fails when ``|d| > D_TH``. For both sensors ``d`` estimates ``delta_i - delta_j``, the
error of i's sensor minus the error of j's ("i minus j").

Sample count, eqs. 14-18
------------------------
``sigma_d^2 = sigma_i^2 + sigma_j^2`` (eq. 14), ``sigma_n = D_TH / D_P`` (eqs. 15-16) and
``n = ceil(sigma_d^2 / sigma_n^2)``, where ``D_P`` solves eq. 17, ``P(|Z| < D_P) = P_n``
(3.89 for 99.99 %). ``sample_count="paper"`` uses one sensor's sigma instead of ``sigma_d``,
which is what reproduces the paper's n = 2 (compass) and n = 3 (sonar); eq. 14 as written gives
3 and 5 for the same values. An int fixes n. ``max_samples`` caps n; a capped test raises its
threshold by eq. 18, ``D_TH = sigma_d D_P / sqrt(n_max)``, to keep the false-alarm rate.

The compass test compares *measured directions* ``h + b``, so its per-robot sigma is
``sqrt(compass_deg^2 + camera_bearing_deg^2)``: the bearing correction brings the camera's noise
into the test, and eq. 14 is applied to what is actually compared. With
``camera_bearing_deg = 0`` this is the compass alone (the paper's setting). A camera much noisier
than the compass makes n large (1 deg of bearing noise needs n = 124 at D_THc = 0.5 deg).

Meetings
========
Robots i and j meet while, at the same step, each sees the other with
``|bearing| <= bearing_tolerance_deg`` and the pair is near: the *smaller* of the two sonar
readings (and every camera distance reported) is ``<= meeting_range_m``. The smaller, because
one of the two sonars may be the faulty one: a sonar stuck at its maximum range, or offset
upwards, must still be tested.

While a meeting holds, each robot appends its own compass, sonar and bearing-to-the-peer to its
own buffer. After ``n = max(n_sonar, n_compass)`` steps it completes (each test uses its first
``n_sonar`` or ``n_compass`` readings): each robot puts a :class:`MeetingMessage` with its
averages in its outbox, the messages are delivered to the peer's inbox, and each robot computes
both tests from its own averages and the message it received; no robot reads another's state.
The robots report their outcomes (:class:`TestReport`) to the team's coordination layer (the
paper's Fig. 1 multirobot coordination layer, here centralised), which keeps the statuses.

* A meeting broken before n readings is abandoned and counts for nothing.
* After completing, the same pair does not meet again until it has separated (the meeting
  condition went false for at least one step): robots holding still in front of each other give
  one test, not many correlated ones that would pass for independent evidence.
* A robot is in at most one meeting at a time; among the pairs that could start at a step, the
  nearer pair (smaller distance estimate) goes first, then the lower indices.

Statuses
========
Per robot and sensor: ``unknown`` (never tested), ``ok``, ``suspect``, ``faulty``; with
``kind`` (None, "offset", "stuck") and ``magnitude`` (the signed offset, m or deg; None
otherwise).

Assumption: **at most one faulty sensor of each type in the team at a time** (one faulty sonar
and one faulty compass may coexist, on the same robot or on two). Faults are persistent from
their onset.

The coordination layer explains the history of one sensor type by the cheapest hypothesis:
"no fault" or "robot c's sensor is faulty since its k-th test". A failing test the hypothesis
does not explain costs ``-ln(1 - P_n)`` (a false alarm); a passing test of the faulty sensor
after its onset costs ``-ln(missed_detection_prob)`` (a stuck value close to the truth, by
coincidence). If one hypothesis "c is faulty" is strictly the cheapest, c is ``faulty`` and
every other tested robot is ``ok``; if several tie, the tied robots are ``suspect``. This gives
the paper's rules and a little more:

* i disagrees with j: both suspect (the third robot, untested, stays unknown);
* then j agrees with k: i faulty, j and k ok; or i also disagrees with k: i faulty, j, k ok;
* a robot that agrees with a peer (ok or not yet tested) is ok;
* with only two robots ever meeting, a fault leaves both suspect, never faulty;
* agreement before a fault's onset does not clear the robot afterwards; a coincidental pass of
  a stuck sensor does not undo an isolation supported by more tests; a single failing test
  against later agreements (three by each robot, with the default weights) is taken for the
  false alarm it is.

Only the pass/fail outcomes isolate. The flat-readings evidence below only identifies the kind,
so that isolation keeps the paper's logic (two robots alone never isolate).

Offset or stuck (section 4.1): the faulty robot's tests since its onset against ``ok`` peers
give differences "this robot minus the truth" (all of them, passed or failed: dropping the
passes would bias a small offset's size upwards). With two or more from different meetings, the
kind is ``offset`` when they are consistent, with their mean as the magnitude (beyond the test's
threshold: an offset within it would pass the tests it failed); ``stuck`` when not. Consistent, for two: ``|d1 - d2| <= k sigma_t sqrt 2``, where ``sigma_t = sigma_d /
sqrt(n)`` is one test's standard deviation and ``k = consistency_sigmas`` (default D_P, so two
honest estimates of one offset agree with probability P_n). For m > 2 the same rule as one
chi-square test of the scatter, ``sum (d - mean)^2 / sigma_t^2 ~ chi-square(m - 1)``, at the same
false-"stuck" rate, so more tests refine the magnitude without raising that rate. A sonar test in
which the faulty robot's readings were clipped at 0 m (a negative offset larger than the gap) says
nothing of the offset's size and is left out; it bounds it instead (the report's
``magnitude_max``: "offset <= -gap"), and the sensor *needs
sizing* (:meth:`CooperativeDiagnoser.needs_sizing`): in the close-range meeting, a pair with such
a sonar may also meet in the paper's geometry, both cameras' gaps within ``sizing_min_gap_m`` ..
``meeting_range_m`` (0.6-1.5 m), where a larger negative offset still reads above 0. Supporting evidence
(``use_flat_readings``): a stuck sensor returns one constant, so its readings within a meeting
have no spread; a chi-square lower-tail test of the robot's own readings against its noise sigma
(false "flat" rate ``1 - P_n``) marks them flat, and a faulty sensor flat in at least half of
its tests is ``stuck`` even when its differences happen to agree (a stuck sonar meeting peers
at nearly the same distance twice). Until there are two differences, ``kind`` stays None. In
the close-range meeting (not in the paper), one test in which the faulty robot's readings were
all one value (not pinned at 0 m) makes it ``stuck`` at once; and the converse: a robot whose
readings had noise in every test since the onset is not stuck, so one difference makes it an
``offset`` of that size (more refine it, as above), and if its differences are inconsistent (not
an offset either) no fault model explains its record, and it stays ``suspect`` instead of ``faulty``
(typically a false alarm, as a pillar at one robot's nose makes; no other robot is blamed). A
real offset is left suspect so only when its differences look inconsistent by chance, at the
false-"stuck" rate 1 - P_n. A faulty sensor with no difference to size it by (every test since
the onset clipped at 0 m, or against peers not ``ok``) is an ``offset`` of unknown size
(``magnitude`` None, ``magnitude_max`` its bound, still *needs sizing*) once its own readings
changed between two of its tests since the onset: each robot watches its own readings at every
step it is given, met or not, and a stuck sensor repeats one value (beyond the paper, like the
close-range meeting itself).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from coopfdi_env.sim.config import NoiseParams

from .coop_params import MEETING_MODES, CoopParams
from .ledger import KINDS, SENSORS, STATUSES, PairTest, SensorLedger
from .messages import MeetingRecord, PeerSighting, Reading, readings_from_arrays
from .node import RobotNode, TestSpec
from .pairwise import (
    d_p,
    false_alarm_rate,
    sample_count,
    threshold_for_samples,
    wrap180,
)

__all__ = [
    "MEETING_MODES",
    "CoopParams",
    "sensor_report",
    "sensor_codes",
    "CooperativeDiagnoser",
    "SENSORS",
    "STATUSES",
    "KINDS",
    "Reading",
    "PeerSighting",
    "readings_from_arrays",
    "MeetingRecord",
]


# --------------------------------------------------------------------------------------------
# The diagnoser
# --------------------------------------------------------------------------------------------


def sensor_report(status: int, kind: int, magnitude: float, magnitude_max: float) -> dict:
    """One sensor's entry of ``CooperativeDiagnoser.report`` from its codes: ``status`` an index into
    ``STATUSES``, ``kind`` into ``KINDS`` (-1: unknown), the magnitudes NaN where there is none (the
    batched env's arrays; :func:`sensor_codes` is the inverse)."""
    k, m, hi = int(kind), float(magnitude), float(magnitude_max)
    return {
        "status": STATUSES[int(status)],
        "kind": None if k < 0 else KINDS[k],
        "magnitude": None if math.isnan(m) else m,
        "magnitude_max": None if math.isnan(hi) else hi,
    }


def sensor_codes(entry: dict) -> tuple[int, int, float, float]:
    """(status, kind, magnitude, magnitude_max) codes of one sensor's report entry, as
    :func:`sensor_report` reads them."""
    kind, m, hi = entry["kind"], entry["magnitude"], entry["magnitude_max"]
    return (
        STATUSES.index(entry["status"]),
        -1 if kind is None else KINDS.index(kind),
        math.nan if m is None else m,
        math.nan if hi is None else hi,
    )


def _opt(x: float | None) -> float | None:
    return None if x is None else float(x)


@dataclass
class _Meeting:
    meeting_id: int
    i: int
    j: int
    start_step: int
    readings: int = 0


class CooperativeDiagnoser:
    """Layer 2 for a team of ``n_robots``: meetings, messages, pairwise tests and team statuses.

    Call :meth:`reset` at the start of an episode and :meth:`step` once per control step with one
    :class:`Reading` per robot. :meth:`report` gives a robot's statuses; :attr:`last_meetings`
    the meetings completed at the last step, :attr:`meetings` all since reset.

    Attributes fixed at construction: ``n_sonar``, ``n_compass`` (readings per test),
    ``n_readings`` (their maximum, a meeting's length in steps), ``threshold_sonar_m``,
    ``threshold_compass_deg`` (as used, after eq. 18 if ``max_samples`` capped n),
    ``sigma_sonar_m``, ``sigma_compass_deg`` (one robot's sigma in each test; the compass one
    includes the camera bearing), ``sigma_test_sonar_m``, ``sigma_test_compass_deg`` (standard
    deviation of one test's difference, ``sigma_d / sqrt(n)``), ``false_alarm_sonar``,
    ``false_alarm_compass`` (predicted probability that a healthy pair fails each test).

    The single-fault assumption, the status rules and the meeting protocol are in the module
    docstring. ``step`` raises ``ValueError``/``TypeError`` for a wrong number of readings, a
    reading that is not a :class:`Reading`, or a peer index that is the robot itself or out of
    range; :class:`Reading` itself rejects non-finite or negative values.
    """

    def __init__(self, n_robots: int, noise: NoiseParams, params: CoopParams | None = None):
        if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral):
            raise TypeError(f"n_robots: expected an int >= 2, got {n_robots!r}")
        if n_robots < 2:
            raise ValueError(f"n_robots: expected an int >= 2, got {n_robots!r}")
        if not isinstance(noise, NoiseParams):
            raise TypeError(f"noise: expected a NoiseParams, got {type(noise).__name__} {noise!r}")
        params = CoopParams() if params is None else params
        if not isinstance(params, CoopParams):
            raise TypeError(f"params: expected a CoopParams or None, got {type(params).__name__} {params!r}")
        self.n_robots, self.noise, self.params = int(n_robots), noise, params
        self.d_p = d_p(params.p_n)
        self.sigma_sonar_m = noise.sonar_m
        self.sigma_compass_deg = math.hypot(noise.compass_deg, noise.camera_bearing_deg)
        mode = params.sample_count

        def count_and_threshold(sigma: float, threshold: float) -> tuple[int, float]:
            n = sample_count(sigma, sigma, threshold, params.p_n, mode)
            if params.max_samples is not None and n > params.max_samples:
                n = params.max_samples
                eq18 = threshold_for_samples(sigma, sigma, n, params.p_n, mode if isinstance(mode, str) else "eq14")
                threshold = max(threshold, eq18)
            return n, threshold

        self.n_sonar, self.threshold_sonar_m = count_and_threshold(self.sigma_sonar_m, params.threshold_sonar_m)
        self.n_compass, self.threshold_compass_deg = count_and_threshold(
            self.sigma_compass_deg, params.threshold_compass_deg
        )
        self.n_readings = max(self.n_sonar, self.n_compass)
        s, c = self.sigma_sonar_m, self.sigma_compass_deg
        self.false_alarm_sonar = false_alarm_rate(s, s, self.threshold_sonar_m, self.n_sonar)
        self.false_alarm_compass = false_alarm_rate(c, c, self.threshold_compass_deg, self.n_compass)
        # One test's standard deviation (eqs. 14-15), for the offset-consistency tolerance.
        self.sigma_test_sonar_m = math.sqrt(2.0 * s**2 / self.n_sonar)
        self.sigma_test_compass_deg = math.sqrt(2.0 * c**2 / self.n_compass)
        self._sigma_test = {"sonar": self.sigma_test_sonar_m, "compass": self.sigma_test_compass_deg}
        self._spec = TestSpec(
            self.n_sonar,
            self.n_compass,
            self.threshold_sonar_m,
            self.threshold_compass_deg,
            noise.sonar_m,
            noise.compass_deg,
            (1.0 - params.p_n) if params.use_flat_readings else None,
            params.obstruction_margin_m if params.meeting == "close" else None,
        )
        self.reset()

    # ----------------------------------------------------------------------------------- API

    def reset(self) -> None:
        """Forget every meeting, message and status."""
        p = self.params
        k = self.d_p if p.consistency_sigmas is None else float(p.consistency_sigmas)
        w_fail, w_pass = -math.log(1.0 - p.p_n), -math.log(p.missed_detection_prob)
        self._nodes = [RobotNode(i, self._spec) for i in range(self.n_robots)]
        close = p.meeting == "close"  # constant readings isolate too (a stuck sensor at a meeting's gap)
        self._ledgers = {
            s: SensorLedger(
                s, self.n_robots, w_fail, w_pass, self._sigma_test[s], k, constant_isolates=close, threshold=th
            )
            for s, th in zip(SENSORS, (self.threshold_sonar_m, self.threshold_compass_deg))
        }
        self._active: dict[tuple[int, int], _Meeting] = {}
        self._blocked: set[tuple[int, int]] = set()  # completed pairs that have not separated yet
        self._meetings: list[MeetingRecord] = []
        self._last: tuple[MeetingRecord, ...] = ()
        self._next_id = 0
        self._t = -1
        self._revised = False

    def step(self, readings: Sequence[Reading], unseen: np.ndarray | None = None) -> tuple[MeetingRecord, ...]:
        """Advance one control step; returns the meetings completed at this step.

        ``unseen``: (n_robots, 2) bool or None, per robot whether its sonar and compass readings
        changed at steps whose readings the diagnoser was not given (those of :meth:`idle`) since
        the last call; each robot also compares this step's readings with the last ones it was
        given. What changed between a robot's tests is evidence against a stuck sensor (see the
        module docstring)."""
        readings = self._check(readings)
        unseen = self._check_unseen(unseen)
        self._revised = False
        for i, node in enumerate(self._nodes):
            if unseen is not None:
                node.unseen(unseen[i])
            node.watch(readings[i])
        self._note_varied()
        self._t += 1
        t, params = self._t, self.params
        tol, reach = params.bearing_tolerance_deg, params.meeting_range_m

        # Each robot, from its own camera: the peers it faces squarely.
        facing = [{j: p for j, p in r.peers.items() if abs(p.bearing_deg) <= tol} for r in readings]
        # Handshake: a pair meets when both face each other and the pair is near.
        close = params.meeting == "close"
        sizing = [s.sizing for s in self._ledgers["sonar"].status]
        holds: dict[tuple[int, int], float] = {}
        for i in range(self.n_robots):
            for j, sight in facing[i].items():
                if j <= i or i not in facing[j]:
                    continue
                cams = [d for d in (sight.distance_m, facing[j][i].distance_m) if d is not None]
                if close:  # both cameras see the peer fill the sonar cone; or a sonar to size, farther
                    if len(cams) == 2 and (
                        (self._fills(sight) and self._fills(facing[j][i]))
                        or ((sizing[i] or sizing[j]) and all(params.sizing_min_gap_m <= d <= reach for d in cams))
                    ):
                        holds[(i, j)] = (cams[0] + cams[1]) / 2
                    continue
                gap = min(readings[i].sonar_m, readings[j].sonar_m)
                if gap <= reach and all(d <= reach for d in cams):
                    holds[(i, j)] = sum(cams) / len(cams) if cams else gap
        self._blocked = {pair for pair in self._blocked if pair in holds}  # separated pairs may meet again

        completed: list[MeetingRecord] = []
        for pair, meeting in list(self._active.items()):
            if pair in holds:
                if close and (self._shadowed(readings[pair[0]], pair[1]) or self._shadowed(readings[pair[1]], pair[0])):
                    continue  # a third robot in a sonar cone: this step's samples are void, the meeting waits
                self._record(meeting, readings)
                if meeting.readings >= self.n_readings:
                    completed.append(self._complete(meeting, t))
            else:  # broken before n readings: abandoned, counts for nothing
                del self._active[pair]
                self._nodes[meeting.i].end_meeting()
                self._nodes[meeting.j].end_meeting()

        busy = {r for pair in self._active for r in pair}
        for pair in sorted(holds, key=lambda p: (holds[p], p)):
            i, j = pair
            if pair in self._blocked or i in busy or j in busy:
                continue
            meeting = _Meeting(self._next_id, i, j, t)
            self._next_id += 1
            self._active[pair] = meeting
            busy.update(pair)
            self._nodes[i].start_meeting(meeting.meeting_id, j)
            self._nodes[j].start_meeting(meeting.meeting_id, i)
            if close and (self._shadowed(readings[i], j) or self._shadowed(readings[j], i)):
                continue
            self._record(meeting, readings)
            if meeting.readings >= self.n_readings:
                completed.append(self._complete(meeting, t))

        self._last = tuple(completed)
        self._meetings.extend(completed)
        self._revised = self._revised or bool(completed)
        return self._last

    def may_meet(self, visible: np.ndarray, bearing_deg: np.ndarray) -> np.ndarray:
        """Whether a step with these camera arrays can hold a meeting: (...,) bool over leading axes.

        ``visible`` and ``bearing_deg`` are (..., n, n) as in the simulator's ``Measurements``. A
        meeting needs a pair that sees each other within ``bearing_tolerance_deg``; where no pair
        does and no meeting is in progress, :meth:`step` does nothing but advance the clock and
        forget the completed pairs (they have separated), which :meth:`idle` does without the
        readings.
        """
        facing = visible & (np.abs(bearing_deg) <= self.params.bearing_tolerance_deg)
        mutual = facing & np.swapaxes(facing, -1, -2)
        return mutual.any(axis=(-1, -2))

    def idle(self, steps: int = 1, unseen: np.ndarray | None = None) -> tuple[MeetingRecord, ...]:
        """``steps`` of the step :meth:`step` would take when no pair faces each other and no
        meeting is in progress (see :meth:`may_meet`); raises ``ValueError`` while a meeting is in
        progress. Idle steps in a row are one call: each only advances the clock. ``unseen`` as in
        :meth:`step`: whose readings changed over these steps."""
        if self._active:
            raise ValueError("idle(): a meeting is in progress; call step(readings)")
        if isinstance(steps, bool) or not isinstance(steps, numbers.Integral) or steps < 1:
            raise ValueError(f"steps: expected an int >= 1, got {steps!r}")
        unseen = self._check_unseen(unseen)
        self._revised = False
        if unseen is not None:
            for node, changed in zip(self._nodes, unseen.tolist()):
                node.unseen(changed)
            self._note_varied()
        self._t += int(steps)
        self._blocked = set()
        self._last = ()
        return self._last

    @property
    def revised(self) -> bool:
        """The statuses may have changed at the last call: a meeting completed, or a robot's own
        readings decided a kind (see the module docstring)."""
        return self._revised

    @property
    def in_meeting(self) -> bool:
        """A meeting is in progress."""
        return bool(self._active)

    def report(self, i: int) -> dict[str, dict[str, Any]]:
        """Robot i's statuses, fresh: ``{"sonar": {...}, "compass": {...}}``, each ``{"status", "kind",
        "magnitude", "magnitude_max"}``; the last bounds the signed size from above while the kind is
        unknown (None: no bound; see :class:`~coopfdi_env.fdi.ledger.SensorStatus`)."""
        self._check_index(i)
        out = {}
        for sensor in SENSORS:
            s = self._ledgers[sensor].status[i]
            out[sensor] = {
                "status": str(s.status),
                "kind": None if s.kind is None else str(s.kind),
                "magnitude": _opt(s.magnitude),
                "magnitude_max": _opt(s.magnitude_max),
            }
        return out

    def faulty(self, sensor: str) -> np.ndarray:
        """(n,) bool: the robots whose ``sensor`` (``"sonar"`` or ``"compass"``) is marked faulty."""
        if sensor not in SENSORS:
            raise ValueError(f"sensor: expected one of {', '.join(SENSORS)}, got {sensor!r}")
        return np.array([s.status == "faulty" for s in self._ledgers[sensor].status])

    def needs_sizing(self, i: int) -> bool:
        """Robot i's sonar is suspect or faulty, of unknown kind, and a test clipped its readings at a
        limit of its range: a test at another gap can size it (``CoopParams.sizing_min_gap_m``)."""
        self._check_index(i)
        return self._ledgers["sonar"].status[i].sizing

    @property
    def last_meetings(self) -> tuple[MeetingRecord, ...]:
        """Meetings completed at the last step (empty tuple if none)."""
        return self._last

    @property
    def meetings(self) -> tuple[MeetingRecord, ...]:
        """Every meeting completed since reset, in order."""
        return tuple(self._meetings)

    @property
    def active_meetings(self) -> tuple[tuple[int, int, int], ...]:
        """Meetings in progress as ``(i, j, readings so far)``."""
        return tuple((m.i, m.j, m.readings) for m in self._active.values())

    # ------------------------------------------------------------------------------ internals

    def _fills(self, sight: PeerSighting) -> bool:
        """``meeting="close"``: the peer seen so fills this robot's sonar cone (see ``CoopParams.cone_fill``)."""
        p = self.params
        if sight.distance_m is None:
            return False
        off = math.radians(p.sonar_half_angle_deg + abs(sight.bearing_deg))
        return (sight.distance_m + 2.0 * p.body_radius_m) * math.sin(off) <= p.cone_fill * p.body_radius_m

    def _shadowed(self, reading: Reading, peer: int) -> bool:
        """``meeting="close"``: a third robot seen by this robot's camera overlaps its sonar cone and
        is not clearly farther than ``peer``, so the sonar may range it instead of the peer.

        Camera data only (bearings, ranges, the robots' known size), never the sonar reading
        itself, so a faulty sonar cannot void its own tests.
        """
        p = self.params
        own = reading.peers[peer].distance_m
        for k, sight in reading.peers.items():
            if k == peer or sight.distance_m is None:
                continue
            half_width = math.degrees(math.asin(min(1.0, p.body_radius_m / (sight.distance_m + 2.0 * p.body_radius_m))))
            if abs(sight.bearing_deg) <= p.sonar_half_angle_deg + half_width and (
                own is None or sight.distance_m < own + p.shadow_margin_m
            ):
                return True
        return False

    def _record(self, meeting: _Meeting, readings: Sequence[Reading]) -> None:
        self._nodes[meeting.i].record(readings[meeting.i])
        self._nodes[meeting.j].record(readings[meeting.j])
        meeting.readings += 1

    def _complete(self, meeting: _Meeting, t: int) -> MeetingRecord:
        a, b = self._nodes[meeting.i], self._nodes[meeting.j]
        a.send()
        b.send()
        messages = (a.outbox[-1], b.outbox[-1])
        self._deliver()
        reports = a.evaluate() + b.evaluate()
        for sensor, (ra, rb) in zip(SENSORS, ((reports[0], reports[2]), (reports[1], reports[3]))):
            assert ra.sensor == rb.sensor == sensor
            # The two robots computed the same test from mirrored data.
            assert abs(wrap180(ra.difference + rb.difference)) < 1e-6
            assert ra.passed == rb.passed or abs(abs(ra.difference) - ra.threshold) < 1e-6
            assert ra.void == rb.void
            if ra.void:
                continue  # both sonars obstructed: no evidence about either
            self._ledgers[sensor].add(
                PairTest(
                    t,
                    meeting.meeting_id,
                    a.index,
                    b.index,
                    ra.passed,
                    ra.difference,
                    (ra.flat, rb.flat),
                    (ra.saturated, rb.saturated),
                    (ra.constant, rb.constant),
                    (ra.varied, rb.varied),
                )
            )
        a.end_meeting()
        b.end_meeting()
        del self._active[(meeting.i, meeting.j)]
        self._blocked.add((meeting.i, meeting.j))
        return MeetingRecord(meeting.meeting_id, (meeting.i, meeting.j), meeting.start_step, t, messages, reports)

    def _deliver(self) -> None:
        """The radio link: every outbox message goes to its receiver's inbox."""
        for node in self._nodes:
            for msg in node.outbox:
                self._nodes[msg.receiver].inbox.append(msg)
            node.outbox.clear()

    def _check_index(self, i: int) -> None:
        if (
            type(i) is not int and (isinstance(i, bool) or not isinstance(i, numbers.Integral))
        ) or not 0 <= i < self.n_robots:
            raise ValueError(f"robot index: expected an int in [0, {self.n_robots}), got {i!r}")

    def _note_varied(self) -> None:
        """Tell the ledgers whose readings changed since their last test."""
        for i, node in enumerate(self._nodes):
            for s, sensor in enumerate(SENSORS):
                if node.varied[s] and self._ledgers[sensor].vary(i):
                    self._revised = True

    def _check_unseen(self, unseen: np.ndarray | None) -> np.ndarray | None:
        if unseen is None:
            return None
        shape = (self.n_robots, len(SENSORS))
        if not isinstance(unseen, np.ndarray) or unseen.dtype != bool or unseen.shape != shape:
            got = f"{unseen.dtype} {unseen.shape}" if isinstance(unseen, np.ndarray) else type(unseen).__name__
            raise ValueError(f"unseen: expected a bool array of shape {shape} or None, got {got}")
        return unseen

    def _check(self, readings: Sequence[Reading]) -> Sequence[Reading]:
        if isinstance(readings, (str, bytes)) or not isinstance(readings, Sequence):
            raise TypeError(f"readings: expected a sequence of {self.n_robots} Reading, got {type(readings).__name__}")
        if len(readings) != self.n_robots:
            raise ValueError(f"readings: expected {self.n_robots} readings (one per robot), got {len(readings)}")
        for i, r in enumerate(readings):
            if not isinstance(r, Reading):
                raise TypeError(f"readings[{i}]: expected a Reading, got {type(r).__name__} {r!r}")
            for j in r.peers:
                if j == i or j >= self.n_robots:
                    raise ValueError(
                        f"readings[{i}].peers: expected peer indices in [0, {self.n_robots}) other than {i}, got {j}"
                    )
        return readings
