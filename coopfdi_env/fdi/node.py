"""One robot's side of a layer-2 meeting: its readings, its message to the peer, its two pairwise tests.

A :class:`RobotNode` sees only its own readings and the messages in its inbox, as a robot of the
paper's multirobot layer would; :class:`coopfdi_env.fdi.cooperative.CooperativeDiagnoser` runs one
per robot and carries the messages. :class:`TestSpec` holds what the tests need (sample counts,
thresholds, noise sigmas), fixed by the diagnoser's parameters.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from .messages import MeetingMessage, Reading, TestReport
from .pairwise import angle_mean_deg, compass_difference, is_flat, pair_test, sonar_difference, sonar_mean_m

__all__ = ["TestSpec", "RobotNode"]


@dataclass(frozen=True)
class TestSpec:
    n_sonar: int
    n_compass: int
    threshold_sonar_m: float
    threshold_compass_deg: float
    sigma_sonar_m: float  # one robot's sonar noise, for the flat-readings check
    sigma_compass_deg: float  # one robot's compass noise, ditto
    flat_alpha: float | None  # None: no flat-readings check
    obstruction_m: float | None  # meeting="close": a sonar this far below its camera's gap is obstructed; None: off


class RobotNode:
    """One robot's share of layer 2: its meeting buffer, outbox and inbox. Sees only its own data."""

    def __init__(self, index: int, spec: TestSpec):
        self.index, self.spec = index, spec
        self.outbox: list[MeetingMessage] = []
        self.inbox: list[MeetingMessage] = []
        self.varied = [False, False]  # (sonar, compass): own readings changed since this robot's last test
        self._last: tuple[float, float] | None = None  # (sonar, compass) at the last step watched
        self.end_meeting()

    def watch(self, reading: Reading) -> None:
        """This step's own reading, met or not: a sensor whose reading differs from the last one
        watched has varied."""
        now = (reading.sonar_m, reading.compass_deg)
        last = self._last
        if last is not None:
            for s in range(2):
                if now[s] != last[s]:
                    self.varied[s] = True
        self._last = now

    def unseen(self, changed: Sequence[bool]) -> None:
        """Whether the readings (sonar, compass) changed at steps not watched (a diagnoser's idle steps)."""
        for s in range(2):
            if changed[s]:
                self.varied[s] = True

    def start_meeting(self, meeting_id: int, peer: int) -> None:
        self.meeting_id, self.peer = meeting_id, peer
        self.compass: list[float] = []
        self.sonar: list[float] = []
        self.bearing: list[float] = []
        self.gap: list[float] = []

    def end_meeting(self) -> None:
        self.meeting_id: int | None = None
        self.peer: int | None = None
        self.compass, self.sonar, self.bearing, self.gap = [], [], [], []

    def record(self, reading: Reading) -> None:
        self.compass.append(reading.compass_deg)
        self.sonar.append(reading.sonar_m)
        sight = reading.peers[self.peer]
        self.bearing.append(sight.bearing_deg)
        if sight.distance_m is not None:
            self.gap.append(sight.distance_m)

    def _averages(self) -> tuple[float, float, float]:
        s = self.spec
        return (
            sonar_mean_m(self.sonar[: s.n_sonar]),
            angle_mean_deg(self.compass[: s.n_compass]),
            sonar_mean_m(self.bearing[: s.n_compass]),  # bearings stay within the camera's view: plain mean
        )

    def _gap(self) -> float | None:
        """The camera's mean gap to the peer over the sonar's readings (None without a camera range)."""
        n = self.spec.n_sonar
        return sonar_mean_m(self.gap[:n]) if len(self.gap) >= n else None

    def send(self) -> None:
        sonar, heading, bearing = self._averages()
        s = self.spec
        self.outbox.append(
            MeetingMessage(
                self.index, self.peer, self.meeting_id, s.n_sonar, s.n_compass, sonar, heading, bearing, self._gap()
            )
        )

    def evaluate(self) -> tuple[TestReport, TestReport]:
        """Both tests from this robot's own averages and the peer's message in the inbox."""
        s = self.spec
        matching = [m for m in self.inbox if m.meeting_id == self.meeting_id and m.sender == self.peer]
        assert len(matching) == 1, "exactly one message from the peer per meeting"
        msg = matching[0]
        self.inbox.remove(msg)
        sonar, heading, bearing = self._averages()
        d_sonar = float(sonar_difference(sonar, msg.sonar_mean_m))
        d_compass = float(compass_difference(heading, bearing, msg.heading_mean_deg, msg.bearing_mean_deg))
        flat_sonar = flat_compass = False
        if s.flat_alpha is not None:
            flat_sonar = is_flat(self.sonar, s.sigma_sonar_m, s.flat_alpha, angular=False)
            flat_compass = is_flat(self.compass, s.sigma_compass_deg, s.flat_alpha, angular=True)
        # A distance cannot read below 0: a reading clipped there says nothing of an offset's size, only
        # that the offset is at most the difference measured. (A sonar at its range's maximum while the
        # peer is a gap away has no echo at all: the stuck sonar's signature, not an offset's.)
        saturated = min(self.sonar[: s.n_sonar]) <= 0.0
        # All one value, to the bit: no noise at all, as only a stuck sensor (or one pinned at 0) reads.
        # Pinned at 0 says so only while the peer ranges a gap (two robots touching both read 0).
        constant_sonar = len(set(self.sonar[: s.n_sonar])) == 1 and not (
            saturated and msg.sonar_mean_m < 2.0 * s.threshold_sonar_m
        )
        constant_compass = len(set(self.compass[: s.n_compass])) == 1
        # Both sonars read well below what both cameras range: with at most one faulty sonar in the
        # team, at least one of them ranges something between the two robots; the test says nothing.
        gap = self._gap()
        void = (
            s.obstruction_m is not None
            and gap is not None
            and msg.gap_mean_m is not None
            and sonar < gap - s.obstruction_m
            and msg.sonar_mean_m < msg.gap_mean_m - s.obstruction_m
        )
        mid, i, j = self.meeting_id, self.index, self.peer
        # Readings that changed between tests are no stuck sensor's (a stuck one repeats one value);
        # the next test's flag counts from this one's end.
        varied, self.varied = self.varied, [False, False]
        return (
            TestReport(
                mid,
                i,
                j,
                "sonar",
                bool(pair_test(d_sonar, s.threshold_sonar_m)),
                d_sonar,
                s.threshold_sonar_m,
                flat_sonar,
                saturated,
                void,
                constant_sonar,
                varied[0],
            ),
            TestReport(
                mid,
                i,
                j,
                "compass",
                bool(pair_test(d_compass, s.threshold_compass_deg)),
                d_compass,
                s.threshold_compass_deg,
                flat_compass,
                constant=constant_compass,
                varied=varied[1],
            ),
        )
