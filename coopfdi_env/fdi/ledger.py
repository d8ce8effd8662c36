"""The coordination layer's record of one sensor type: every pairwise test, and the statuses it implies.

The rules (the cheapest explanation of a sensor type's history, and offset versus stuck) are in
the docstring of :mod:`coopfdi_env.fdi.cooperative`, section *Statuses*.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .pairwise import angle_mean_deg, chi2_sf, wrap180

__all__ = ["SENSORS", "STATUSES", "KINDS", "PairTest", "SensorStatus", "SensorLedger"]

SENSORS = ("sonar", "compass")
STATUSES = ("unknown", "ok", "suspect", "faulty")
KINDS = ("offset", "stuck")


@dataclass(frozen=True)
class PairTest:
    step: int
    meeting_id: int
    i: int
    j: int
    passed: bool
    d_ij: float  # i minus j
    flat: tuple[bool, bool]  # (i's readings flat, j's readings flat)
    saturated: tuple[bool, bool]  # (i's readings clipped at the sensor's limit, j's)
    constant: tuple[bool, bool] = (False, False)  # (i's readings all one value, j's): a stuck sensor's signature
    varied: tuple[bool, bool] = (False, False)  # (i's readings changed since its previous test, j's): not stuck


@dataclass
class SensorStatus:
    """One robot's sensor as the ledger sees it.

    ``magnitude_max`` bounds the fault's signed size from above while its size is unknown (``kind``
    None, or ``"offset"`` with ``magnitude`` None): in a test whose readings from this robot were
    clipped at 0 m (a sonar), its difference only says that the offset is at most what was
    measured. ``sizing`` is True while such a clipped test stands and the size is unknown: a test
    at a longer gap can size it.
    """

    status: str = "unknown"
    kind: str | None = None
    magnitude: float | None = None
    magnitude_max: float | None = None
    sizing: bool = False


class SensorLedger:
    """The coordination layer's record of one sensor type: every test, and the statuses it implies."""

    def __init__(
        self,
        sensor: str,
        n_robots: int,
        w_fail: float,
        w_pass: float,
        sigma_test: float,
        k: float,
        constant_isolates: bool = False,
        threshold: float = 0.0,
    ):
        """``threshold``: the test's D_TH (an identified offset must exceed it). ``constant_isolates``: a robot's readings that are all one value within a test (no noise
        at all: a stuck sensor) are evidence against that robot's sensor alone, weighed as a failed
        test that only "this robot is faulty" explains (the close-range meeting); False: only the
        pass/fail outcomes isolate (the paper)."""
        self.sensor, self.n = sensor, n_robots
        self.w_fail, self.w_pass = w_fail, w_pass
        self.constant_isolates, self.threshold = constant_isolates, threshold
        self.sigma_test = sigma_test
        self.alpha_consistency = math.erfc(k / math.sqrt(2.0))  # two-sided normal tail beyond k sigma
        self.tests: list[PairTest] = []
        self.status = [SensorStatus() for _ in range(n_robots)]
        self.varied_now = [False] * n_robots  # each robot's readings changed since its last test

    def add(self, test: PairTest) -> None:
        self.tests.append(test)
        self.varied_now[test.i] = self.varied_now[test.j] = False  # the test carries that stretch
        self._update()

    def vary(self, c: int) -> bool:
        """Robot c's readings changed since its last test (it watches them every step): evidence
        against a stuck sensor, read at once where it decides a kind (see :meth:`_identify`).
        Returns whether the statuses were computed again."""
        if self.varied_now[c]:
            return False
        self.varied_now[c] = True
        s = self.status[c]
        if self.constant_isolates and s.status == "faulty" and s.kind is None:
            self._update()
            return True
        return False

    def _hypothesis_costs(self) -> tuple[float, dict[int, tuple[float, int]]]:
        """Cost of "no fault", and per robot c the cheapest "c faulty from its k-th test" (cost, index)."""
        tests = self.tests
        n_fail = sum(not t.passed for t in tests)
        # constant readings: unexplained unless the robot that gave them is the faulty one
        n_const = sum(t.constant[0] + t.constant[1] for t in tests) if self.constant_isolates else 0
        cost_none = self.w_fail * (n_fail + n_const)
        per_robot: dict[int, list[int]] = {}
        for idx, t in enumerate(tests):
            per_robot.setdefault(t.i, []).append(idx)
            per_robot.setdefault(t.j, []).append(idx)
        costs = {}
        for c, idxs in per_robot.items():
            # Onset at c's k-th test: c's later fails (and constant readings) are explained, its later
            # passes are misses, every other fail is a false alarm. Scan k backwards with suffix counts.
            fails_after = passes_after = const_after = 0
            best = (math.inf, -1)
            for k in range(len(idxs) - 1, -1, -1):
                t = tests[idxs[k]]
                if t.passed:
                    passes_after += 1
                else:
                    fails_after += 1
                if self.constant_isolates:
                    const_after += t.constant[0] if t.i == c else t.constant[1]
                unexplained = n_fail - fails_after + n_const - const_after
                cost = self.w_fail * unexplained + self.w_pass * passes_after
                if cost <= best[0] + 1e-9:  # ties: the earliest onset
                    best = (cost, idxs[k])
            costs[c] = best
        return cost_none, costs

    def _update(self) -> None:
        cost_none, costs = self._hypothesis_costs()
        lowest = min([cost_none] + [c for c, _ in costs.values()])
        tied = [c for c, (cost, _) in costs.items() if cost <= lowest + 1e-9]
        none_tied = cost_none <= lowest + 1e-9
        new = [SensorStatus() for _ in range(self.n)]
        for c in costs:
            new[c].status = "ok"
        if len(tied) == 1 and not none_tied:
            c = tied[0]
            kind, magnitude = self._identify(c, costs[c][1], new)
            if kind == "stuck" and self.constant_isolates and not self._constant_since(c, costs[c][1]):
                # Inconsistent differences (not an offset) from readings that had noise in every test
                # (not stuck): no fault model explains c's record. Flag it, isolate nothing.
                new[c].status = "suspect"
            else:
                new[c].status, new[c].kind, new[c].magnitude = "faulty", kind, magnitude
                if kind != "stuck" and magnitude is None:
                    new[c].magnitude_max = self._upper_bound(c, costs[c][1], new)
        else:  # several explanations equally good (or none and "no fault" tie): no isolation
            for c in tied:
                new[c].status = "suspect"
        for c in tied:
            s = new[c]
            unsized = s.kind is None or (s.kind == "offset" and s.magnitude is None)
            s.sizing = unsized and s.status in ("suspect", "faulty") and self._clipped_since(c, costs[c][1])
        self.status = new

    def _clipped_since(self, c: int, onset_index: int) -> bool:
        """Whether any of c's tests since the onset had c's readings clipped at 0 m."""
        return any(t.saturated[0 if t.i == c else 1] for t in self.tests[onset_index:] if c in (t.i, t.j))

    def _upper_bound(self, c: int, onset_index: int, status: list[SensorStatus]) -> float | None:
        """An upper bound on c's signed fault size from its clipped tests since the onset against
        ``ok`` peers: a reading clipped at 0 m is higher than the offset alone would make it, so the
        difference "c minus peer" bounds the offset from above (a difference >= 0 bounds nothing)."""
        hi = None
        for t in self.tests[onset_index:]:
            if c not in (t.i, t.j):
                continue
            side = 0 if t.i == c else 1
            peer = t.j if side == 0 else t.i
            if not t.saturated[side] or status[peer].status != "ok":
                continue
            d = t.d_ij if side == 0 else -t.d_ij
            if d < 0.0:
                hi = d if hi is None else min(hi, d)
        return hi

    def _constant_since(self, c: int, onset_index: int) -> bool:
        """Whether any of c's tests since the onset had c's readings all one value."""
        return any(t.constant[0 if t.i == c else 1] for t in self.tests[onset_index:] if c in (t.i, t.j))

    def _varied_after(self, c: int, onset_index: int) -> bool:
        """Whether c's readings changed since its onset test: after its last test (c's tests since
        the onset include that one), or within the stretch of any later test (the onset test's own
        stretch may begin before the onset)."""
        if self.varied_now[c]:
            return True
        return any(t.varied[0 if t.i == c else 1] for t in self.tests[onset_index + 1 :] if c in (t.i, t.j))

    def _identify(self, c: int, onset_index: int, status: list[SensorStatus]) -> tuple[str | None, float | None]:
        """Offset or stuck, from c's tests since onset against ok peers (section 4.1); with
        ``constant_isolates``, one test whose readings from c were all one value, and not pinned at
        the sonar's 0 m, says stuck alone (a sensor with noise never repeats a reading exactly),
        and otherwise one unclipped difference says offset, with its size."""
        diffs, flats = [], []
        for t in self.tests[onset_index:]:
            if c not in (t.i, t.j):
                continue
            side = 0 if t.i == c else 1
            if self.constant_isolates and t.constant[side] and not t.saturated[side]:
                return "stuck", None
            peer = t.j if side == 0 else t.i
            if status[peer].status != "ok" or t.saturated[side]:
                continue
            diffs.append(t.d_ij if side == 0 else -t.d_ij)  # c minus peer ~ c minus the truth
            flats.append(t.flat[side])
        if not diffs:
            # no difference to size it by (every test clipped, or against peers not ok); with
            # constant_isolates, readings that changed between c's tests since the onset are no stuck
            # sensor's: an offset of unknown size
            varied = self.constant_isolates and self._varied_after(c, onset_index)
            return ("offset", None) if varied else (None, None)
        if len(diffs) < 2 and not self.constant_isolates:
            return None, None
        # with constant_isolates, readings that had noise in every test are not a stuck sensor's:
        # an offset is the only fault model left, and one difference sizes it
        consistent, mean = self._one_offset(diffs) if len(diffs) > 1 else (True, diffs[0])
        if not consistent and len(diffs) >= 3:
            # the first test since the onset may have begun before it (its readings part healthy, its
            # difference part way from 0 to the offset): an offset the later tests agree on, without it
            later, offset = self._one_offset(diffs[1:])
            if later and 0.0 <= diffs[0] / offset <= 1.0:
                consistent, mean = later, offset
        # an offset within the test's threshold would pass its tests: it is not what failed them
        if not consistent or 2 * sum(flats) >= len(flats) or abs(mean) <= self.threshold:
            return "stuck", None
        return "offset", mean

    def _one_offset(self, diffs: list[float]) -> tuple[bool, float]:
        """Whether ``diffs`` are one offset seen ``m`` times (at the false-"stuck" rate), and their mean.

        The scatter of one offset seen m times, sum (d - mean)^2 / sigma_t^2, is chi-square(m - 1);
        for m = 2 the test is |d1 - d2| > k sigma_t sqrt(2)."""
        m = len(diffs)
        if self.sensor == "compass":
            mean = float(wrap180(angle_mean_deg(diffs)))
            scatter = math.fsum(wrap180(d - mean) ** 2 for d in diffs)
        else:
            mean = math.fsum(diffs) / m
            scatter = math.fsum((d - mean) ** 2 for d in diffs)
        if self.sigma_test > 0.0:
            return chi2_sf(scatter / self.sigma_test**2, m - 1) >= self.alpha_consistency, mean
        return scatter <= 1e-18 * m, mean  # noise-free sensors: an offset repeats exactly
