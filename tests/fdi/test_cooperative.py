"""Layer 2, the cooperative FDI (coopfdi_env/fdi/cooperative.py; paper section 4, eqs. 14-18).

Synthetic meetings (``MeetingScript`` below) stand in for the simulator: three robots meet in
pairs with the true geometry (true heading, true bearing to the peer with a misalignment of a few
degrees, a true gap of 0.3-1.2 m, new for every meeting), readings are truth plus Gaussian noise
of ``noise_preset("paper_layer2")``, then the sensor fault, in the order the simulator applies
them (an offset adds to the noisy reading; a stuck sensor returns one constant, without noise).
A step with nobody in view separates consecutive meetings.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import pytest

from coopfdi_env.fdi import (
    CooperativeDiagnoser,
    CoopParams,
    PeerSighting,
    Reading,
    angle_mean_deg,
    compass_difference,
    d_p,
    false_alarm_rate,
    pair_test,
    readings_from_arrays,
    sample_count,
    sonar_difference,
    sonar_mean_m,
    threshold_for_samples,
    wrap180,
)
from coopfdi_env.fdi.ledger import PairTest, SensorLedger
from coopfdi_env.sim.config import NoiseParams, noise_preset

from helpers.stats import binomial, convolve

SENSOR_FAULTS = ("sonar_offset", "sonar_stuck", "compass_offset", "compass_stuck")
SONAR_MAX_M = 3.0
PAPER = noise_preset("paper_layer2")
PAPER_NO_CAMERA = noise_preset("paper_layer2", camera_bearing_deg=0.0)  # the paper's setting exactly


# ------------------------------------------------------------------------------------------
# The synthetic meeting generator
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SynthFault:
    robot: int
    fault: str  # one of SENSOR_FAULTS
    value: float  # the offset (m, deg) or the stuck constant (m, deg)
    onset_meeting: int = 0  # meetings before this one (and separations before it) are healthy


class MeetingScript:
    """Readings of ``n_robots`` robots meeting in pairs, with optional sensor fault."""

    def __init__(
        self,
        rng: np.random.Generator,
        noise: NoiseParams,
        n_robots: int = 3,
        fault: SynthFault | None = None,
        misalign_deg: float = 3.0,
        gap_m: tuple[float, float] = (0.3, 1.2),
    ):
        self.rng, self.noise, self.n, self.fault = rng, noise, n_robots, fault
        self.misalign_deg, self.gap_m = misalign_deg, gap_m
        self.meeting_index = 0  # meetings generated so far
        self.last_truth: dict | None = None

    def _active(self) -> SynthFault | None:
        f = self.fault
        return f if f is not None and self.meeting_index >= f.onset_meeting else None

    def _faulty(self, robot: int, compass: np.ndarray, sonar: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = self._active()
        if f is not None and f.robot == robot:
            if f.fault == "sonar_offset":
                sonar = sonar + f.value
            elif f.fault == "sonar_stuck":
                sonar = np.full_like(sonar, f.value)
            elif f.fault == "compass_offset":
                compass = compass + f.value
            elif f.fault == "compass_stuck":
                compass = np.full_like(compass, f.value)
        return compass % 360.0, np.clip(sonar, 0.0, SONAR_MAX_M)

    def meeting(self, i: int, j: int, n_steps: int) -> list[list[Reading]]:
        """``n_steps`` steps of i and j facing each other; the others see nobody."""
        rng, nz = self.rng, self.noise
        gap = rng.uniform(*self.gap_m)
        heading = rng.uniform(0.0, 360.0, self.n)
        e_i, e_j = rng.uniform(-self.misalign_deg, self.misalign_deg, 2)
        direction = heading[i] + e_i  # world direction i -> j
        heading[j] = (direction + 180.0 - e_j) % 360.0  # so that j sees i at bearing e_j
        self.last_truth = {"gap_m": gap, "heading_deg": heading.copy(), "bearing_deg": (e_i, e_j)}
        compass = heading[None, :] + rng.standard_normal((n_steps, self.n)) * nz.compass_deg
        sonar = np.full((n_steps, self.n), SONAR_MAX_M)
        sonar[:, [i, j]] = gap + rng.standard_normal((n_steps, 2)) * nz.sonar_m
        bearing = np.array([e_i, e_j]) + rng.standard_normal((n_steps, 2)) * nz.camera_bearing_deg
        compass_cols, sonar_cols = [], []
        for r in range(self.n):
            c, s = self._faulty(r, compass[:, r], sonar[:, r])
            compass_cols.append(c.tolist())
            sonar_cols.append(s.tolist())
        b_i, b_j = bearing[:, 0].tolist(), bearing[:, 1].tolist()
        steps = []
        for t in range(n_steps):
            row = []
            for r in range(self.n):
                peers = {j: (b_i[t], None)} if r == i else {i: (b_j[t], None)} if r == j else {}
                row.append(Reading(compass_cols[r][t], sonar_cols[r][t], peers))
            steps.append(row)
        self.meeting_index += 1
        return steps

    def separation(self) -> list[Reading]:
        """One step with nobody in view (the meeting condition is false for every pair)."""
        heading = self.rng.uniform(0.0, 360.0, self.n)
        row = []
        for r in range(self.n):
            c, s = self._faulty(r, np.array([heading[r]]), np.array([SONAR_MAX_M]))
            row.append(Reading(float(c[0]), float(s[0]), {}))
        return row


def run_meetings(diag: CooperativeDiagnoser, script: MeetingScript, pairs, extra_steps: int = 0) -> None:
    """Each pair meets for n (+ extra) steps, then separates."""
    for i, j in pairs:
        for readings in script.meeting(i, j, diag.n_readings + extra_steps):
            diag.step(readings)
        diag.step(script.separation())


def random_fault(rng: np.random.Generator, fault: str, params: CoopParams, n_robots: int = 3) -> SynthFault:
    robot = int(rng.integers(n_robots))
    if fault == "sonar_offset":
        value = rng.uniform(2.0, 10.0) * params.threshold_sonar_m * rng.choice([-1.0, 1.0])
    elif fault == "compass_offset":
        value = rng.uniform(2.0, 10.0) * params.threshold_compass_deg * rng.choice([-1.0, 1.0])
    elif fault == "sonar_stuck":
        value = rng.uniform(0.2, 3.0)
    else:
        value = rng.uniform(0.0, 360.0)
    return SynthFault(robot, fault, float(value))


ROUND = ((0, 1), (1, 2), (0, 2))

# Statistical bounds (tests/helpers/stats.py): each count within the ALPHA tail of its predicted
# distribution. A healthy test fails with the diagnoser's predicted rate (false_alarm_sonar,
# false_alarm_compass); an offset identified from m >= 2 tests is their mean, of std at most
# sigma_t / sqrt(2), so within D_P sigma_t / sqrt(2) of the truth with probability P_n. Whether
# a fault is isolated and identified, the code does not predict: the published campaign's rate
# (docs/reproduce/results.json, the same diagnoser in the env: 2 of 788 faulty sequences wrong).
ALPHA = 1e-3
REFERENCE_WRONG = 2 / 788


# ------------------------------------------------------------------------------------------
# Eqs. 14-18
# ------------------------------------------------------------------------------------------


def test_d_p_and_sample_counts_reproduce_the_paper():
    assert d_p(0.9999) == pytest.approx(3.8906, abs=1e-4)
    # Section 4.2: compass 0.15 deg, sonar 0.02 m, D_THc 0.5 deg, D_THs 0.05 m, P_n 99.99 %.
    assert sample_count(0.15, 0.15, 0.5, 0.9999, "paper") == 2
    assert sample_count(0.02, 0.02, 0.05, 0.9999, "paper") == 3
    assert sample_count(0.15, 0.15, 0.5, 0.9999, "eq14") == 3
    assert sample_count(0.02, 0.02, 0.05, 0.9999, "eq14") == 5
    assert sample_count(0.15, 0.15, 0.5, 0.9999, 7) == 7
    assert false_alarm_rate(0.15, 0.15, 0.5, 2) == pytest.approx(8.58e-4, rel=0.01)
    assert false_alarm_rate(0.02, 0.02, 0.05, 3) == pytest.approx(2.20e-3, rel=0.01)
    assert false_alarm_rate(0.15, 0.15, 0.5, 3) <= 1 - 0.9999
    assert false_alarm_rate(0.02, 0.02, 0.05, 5) <= 1 - 0.9999
    # Eq. 18 is eq. 16 solved for the threshold: its false-alarm rate is exactly 1 - P_n.
    th = threshold_for_samples(1.0, 1.0, 20, 0.9999)
    assert false_alarm_rate(1.0, 1.0, th, 20) == pytest.approx(1e-4, rel=1e-6)
    assert sample_count(1.0, 1.0, th * (1 + 1e-6), 0.9999) == 20


def test_diagnoser_counts_and_the_camera_in_the_compass_test():
    d = CooperativeDiagnoser(3, PAPER_NO_CAMERA, CoopParams())
    assert (d.n_compass, d.n_sonar, d.n_readings) == (3, 5, 5)
    d = CooperativeDiagnoser(3, PAPER_NO_CAMERA, CoopParams(sample_count="paper"))
    assert (d.n_compass, d.n_sonar) == (2, 3)
    assert d.false_alarm_compass == pytest.approx(8.58e-4, rel=0.01)
    assert d.false_alarm_sonar == pytest.approx(2.20e-3, rel=0.01)
    # The bearing correction brings the camera's noise into the compass test (eq. 14 on h + b).
    noisy_camera = noise_preset("paper_layer2", camera_bearing_deg=1.0)
    d = CooperativeDiagnoser(3, noisy_camera, CoopParams())
    assert d.sigma_compass_deg == pytest.approx(math.hypot(0.15, 1.0))
    assert d.n_compass == 124 and d.false_alarm_compass <= 1e-4
    # Eq. 18: capped at 20 readings, the threshold rises and the false-alarm rate stays 1 - P_n.
    d = CooperativeDiagnoser(3, noisy_camera, CoopParams(max_samples=20))
    assert d.n_compass == 20 and d.threshold_compass_deg > 0.5
    assert d.false_alarm_compass == pytest.approx(1e-4, rel=1e-6)
    assert d.n_sonar == 5 and d.threshold_sonar_m == 0.05  # not capped, not changed


def test_angle_mean_and_compass_difference_handle_the_seam():
    assert wrap180(angle_mean_deg([359.9, 0.1])) == pytest.approx(0.0, abs=1e-9)
    assert angle_mean_deg([359.0, 0.0, 3.0]) == pytest.approx(0.6667, abs=1e-4)
    assert angle_mean_deg(np.array([[10.0, 12.0], [179.0, -179.0]])) == pytest.approx([11.0, 180.0])
    assert wrap180(190.0) == pytest.approx(-170.0) and wrap180(-180.0) == pytest.approx(-180.0)
    # i heads 350 and sees j 5 deg to its left: direction i->j is 355; j heads 177 and sees i
    # 2 deg to its right: direction j->i is 175 = 355 - 180. Consistent: d = 0.
    assert compass_difference(350.0, 5.0, 177.0, -2.0) == pytest.approx(0.0, abs=1e-12)
    # An offset of +0.8 deg on i's compass shows as d = +0.8 from i's side, -0.8 from j's.
    assert compass_difference(350.8, 5.0, 177.0, -2.0) == pytest.approx(0.8)
    assert compass_difference(177.0, -2.0, 350.8, 5.0) == pytest.approx(-0.8)
    assert sonar_difference(1.10, 1.0) == pytest.approx(0.10)
    assert pair_test(0.5, 0.5) and not pair_test(-0.51, 0.5)


# ------------------------------------------------------------------------------------------
# False-alarm rate of the pairwise tests, 1,000,000 vectorised healthy tests per case
# ------------------------------------------------------------------------------------------


def _healthy_tests(rng, noise: NoiseParams, n_sonar: int, n_compass: int, size: int, misalign_deg: float = 3.0):
    """Differences of ``size`` healthy tests, computed with the class's own functions."""
    gap = rng.uniform(0.3, 1.2, (size, 1))
    sonar_i = gap + rng.standard_normal((size, n_sonar)) * noise.sonar_m
    sonar_j = gap + rng.standard_normal((size, n_sonar)) * noise.sonar_m
    d_sonar = sonar_difference(sonar_mean_m(sonar_i), sonar_mean_m(sonar_j))
    h_i = rng.uniform(0.0, 360.0, (size, 1))
    e = rng.uniform(-misalign_deg, misalign_deg, (size, 2))
    h_j = h_i + e[:, :1] + 180.0 - e[:, 1:]
    heading_i = (h_i + rng.standard_normal((size, n_compass)) * noise.compass_deg) % 360.0
    heading_j = (h_j + rng.standard_normal((size, n_compass)) * noise.compass_deg) % 360.0
    bearing_i = e[:, :1] + rng.standard_normal((size, n_compass)) * noise.camera_bearing_deg
    bearing_j = e[:, 1:] + rng.standard_normal((size, n_compass)) * noise.camera_bearing_deg
    d_compass = compass_difference(
        angle_mean_deg(heading_i), sonar_mean_m(bearing_i), angle_mean_deg(heading_j), sonar_mean_m(bearing_j)
    )
    return d_sonar, d_compass


@pytest.mark.parametrize(
    "noise_name, mode",
    [("paper", "eq14"), ("paper", "paper"), ("no_camera", "eq14"), ("no_camera", "paper")],
)
def test_false_alarm_rate_matches_the_normal_prediction(noise_name, mode):
    noise = PAPER if noise_name == "paper" else PAPER_NO_CAMERA
    diag = CooperativeDiagnoser(3, noise, CoopParams(sample_count=mode))
    rng = np.random.default_rng(20240 + len(noise_name) + len(mode))
    total = 1_000_000
    chunk = 250_000 if diag.n_readings <= 10 else 20_000  # bounded memory for a noisy camera's long n
    alarms = {"sonar": 0, "compass": 0}
    for _ in range(total // chunk):
        d_sonar, d_compass = _healthy_tests(rng, noise, diag.n_sonar, diag.n_compass, chunk)
        alarms["sonar"] += int(np.count_nonzero(~pair_test(d_sonar, diag.threshold_sonar_m)))
        alarms["compass"] += int(np.count_nonzero(~pair_test(d_compass, diag.threshold_compass_deg)))
    for sensor, predicted in (("sonar", diag.false_alarm_sonar), ("compass", diag.false_alarm_compass)):
        # the failures of `total` healthy tests are Binomial(total, predicted): within its
        # two-sided ALPHA interval
        count = binomial(total, predicted)
        assert count.lower(ALPHA / 2) <= alarms[sensor] <= count.upper(ALPHA / 2), (sensor, mode, alarms, predicted)
        if mode == "eq14":
            # eq. 14's n keeps the rate at most 1 - P_n: the count within Binomial(total, 1 - P_n)'s upper tail
            assert predicted <= 1 - diag.params.p_n
            assert alarms[sensor] <= binomial(total, 1 - diag.params.p_n).upper(ALPHA), (sensor, alarms)
        else:
            assert predicted > 5 * (1 - diag.params.p_n)  # the paper's n is short of its P_n
    if noise_name == "no_camera" and mode == "paper":  # the numbers quoted for the paper's values
        assert diag.false_alarm_compass == pytest.approx(8.58e-4, rel=0.01)
        assert diag.false_alarm_sonar == pytest.approx(2.20e-3, rel=0.01)


# ------------------------------------------------------------------------------------------
# Isolation and identification of the four faults
# ------------------------------------------------------------------------------------------


def _expected_ok(diag, fault: SynthFault):
    sensor = fault.fault.split("_")[0]
    other = "compass" if sensor == "sonar" else "sonar"
    others_ok = all(diag.report(r)[sensor]["status"] == "ok" for r in range(3) if r != fault.robot)
    other_sensor_ok = all(diag.report(r)[other]["status"] == "ok" for r in range(3))
    return sensor, others_ok and other_sensor_ok


@pytest.mark.parametrize("fault_name", SENSOR_FAULTS)
def test_each_fault_is_isolated_and_identified(fault_name):
    params = CoopParams()
    diag = CooperativeDiagnoser(3, PAPER, params)
    n_runs, isolated, identified, rel_errors, within_bound = 200, 0, 0, [], 0
    for seed in range(n_runs):
        rng = np.random.default_rng([SENSOR_FAULTS.index(fault_name), seed])
        fault = random_fault(rng, fault_name, params)
        script = MeetingScript(rng, PAPER, fault=fault)
        diag.reset()
        # Three rounds in random order. More than the two tests the rule needs: a negative sonar
        # offset larger than the gap reads 0 m (clipped, as in the simulator), which says
        # nothing of its size, so those tests are left out of the identification.
        pairs = [p for _ in range(3) for p in rng.permutation(ROUND).tolist()]
        run_meetings(diag, script, [tuple(p) for p in pairs])
        sensor, others_ok = _expected_ok(diag, fault)
        rep = diag.report(fault.robot)[sensor]
        if rep["status"] == "faulty" and others_ok:
            isolated += 1
            want = fault.fault.split("_")[1]
            if rep["kind"] == want:
                identified += 1
            if want == "offset" and rep["kind"] == "offset":
                err = rep["magnitude"] - fault.value
                rel_errors.append(abs(err) / abs(fault.value))
                # The estimate is the mean of m >= 2 tests, each of std sigma_t.
                sigma_t = diag.sigma_test_sonar_m if sensor == "sonar" else diag.sigma_test_compass_deg
                within_bound += abs(err) <= d_p(0.9999) * sigma_t / math.sqrt(2)
            elif want == "stuck":
                assert rep["magnitude"] is None
    most_wrong = binomial(n_runs, REFERENCE_WRONG).upper(ALPHA)
    assert n_runs - isolated <= most_wrong, (fault_name, isolated)
    assert n_runs - identified <= most_wrong, (fault_name, identified)
    if fault_name.endswith("offset"):
        assert len(rel_errors) == identified
        assert float(np.mean(rel_errors)) <= 0.04, np.mean(rel_errors)  # the paper's "within 4 %"
        assert len(rel_errors) - within_bound <= binomial(len(rel_errors), 1 - params.p_n).upper(ALPHA)


def test_fault_after_onset_is_isolated_despite_earlier_agreement():
    params = CoopParams()
    diag = CooperativeDiagnoser(3, PAPER, params)
    for seed in range(20):
        rng = np.random.default_rng([99, seed])
        fault = SynthFault(int(rng.integers(3)), "compass_offset", 2.0, onset_meeting=3)
        script = MeetingScript(rng, PAPER, fault=fault)
        diag.reset()
        run_meetings(diag, script, ROUND)  # healthy round: everyone ok
        assert all(diag.report(r)["compass"]["status"] == "ok" for r in range(3))
        run_meetings(diag, script, ROUND)
        rep = diag.report(fault.robot)["compass"]
        assert rep["status"] == "faulty" and rep["kind"] == "offset"
        assert rep["magnitude"] == pytest.approx(2.0, abs=0.3)


# ------------------------------------------------------------------------------------------
# The status rules
# ------------------------------------------------------------------------------------------


def _status(diag, sensor):
    return [diag.report(r)[sensor]["status"] for r in range(diag.n_robots)]


def test_status_rules_step_by_step():
    rng = np.random.default_rng(5)
    fault = SynthFault(0, "sonar_offset", 0.3)
    diag = CooperativeDiagnoser(3, PAPER)
    script = MeetingScript(rng, PAPER, fault=fault)
    assert _status(diag, "sonar") == ["unknown"] * 3
    run_meetings(diag, script, [(0, 1)])  # 0 disagrees with 1: both suspect, 2 untested
    assert _status(diag, "sonar") == ["suspect", "suspect", "unknown"]
    assert _status(diag, "compass") == ["ok", "ok", "unknown"]
    assert diag.report(0)["sonar"] == {"status": "suspect", "kind": None, "magnitude": None, "magnitude_max": None}
    run_meetings(diag, script, [(1, 2)])  # 1 agrees with 2: 1 cleared, 0 isolated
    assert _status(diag, "sonar") == ["faulty", "ok", "ok"]
    assert diag.report(0)["sonar"]["kind"] is None  # one difference against an ok peer: not yet
    run_meetings(diag, script, [(0, 2)])
    rep = diag.report(0)["sonar"]
    assert rep["kind"] == "offset" and rep["magnitude"] == pytest.approx(0.3, abs=0.03)

    # i disagrees with j, then i disagrees with k: i faulty, j and k ok.
    diag.reset()
    script = MeetingScript(np.random.default_rng(6), PAPER, fault=SynthFault(2, "compass_offset", -3.0))
    run_meetings(diag, script, [(1, 2)])
    assert _status(diag, "compass") == ["unknown", "suspect", "suspect"]
    run_meetings(diag, script, [(0, 2)])
    assert _status(diag, "compass") == ["ok", "ok", "faulty"]
    rep = diag.report(2)["compass"]
    assert rep["kind"] == "offset" and rep["magnitude"] == pytest.approx(-3.0, abs=0.3)


def _meet_once(diag: CooperativeDiagnoser, i: int, j: int, d_sonar_m: float) -> None:
    """A one-reading meeting (sample_count=1) whose sonar test sees ``d_sonar_m``; then separation."""
    readings = [Reading(90.0, 3.0) for _ in range(diag.n_robots)]
    readings[i] = Reading(0.0, 1.0 + d_sonar_m, {j: (0.0, None)})
    readings[j] = Reading(180.0, 1.0, {i: (0.0, None)})
    (m,) = diag.step(readings)
    assert m.robots == (min(i, j), max(i, j))
    diag.step([Reading(90.0, 3.0) for _ in range(diag.n_robots)])


def test_evidence_weighing_false_alarm_heals_and_a_coincidence_does_not_undo_isolation():
    diag = CooperativeDiagnoser(3, PAPER_NO_CAMERA, CoopParams(sample_count=1))
    _meet_once(diag, 0, 1, 0.1)  # a lone disagreement
    assert _status(diag, "sonar") == ["suspect", "suspect", "unknown"]
    _meet_once(diag, 0, 2, 0.0)  # 0 agrees with 2: by the paper's rule, 1 is the faulty one
    assert _status(diag, "sonar") == ["ok", "faulty", "ok"]
    for _ in range(3):  # ... but 1 keeps agreeing: after three agreements each, a false alarm
        _meet_once(diag, 1, 2, 0.0)
        _meet_once(diag, 0, 2, 0.0)
    assert _status(diag, "sonar") == ["ok", "ok", "ok"]

    diag.reset()
    for i, j, d in ((0, 1, 0.2), (0, 2, -0.3), (1, 2, 0.0)):
        _meet_once(diag, i, j, d)
    assert _status(diag, "sonar") == ["faulty", "ok", "ok"]
    _meet_once(diag, 0, 1, 0.01)  # a stuck sensor agreeing by chance
    assert _status(diag, "sonar") == ["faulty", "ok", "ok"]
    assert diag.report(0)["sonar"]["kind"] == "stuck"  # 0.2, -0.3 and 0.01 are no one offset


def test_two_robots_only_leave_both_suspect():
    for fault_name in SENSOR_FAULTS:
        rng = np.random.default_rng([7, SENSOR_FAULTS.index(fault_name)])
        params = CoopParams()
        fault = random_fault(rng, fault_name, params, n_robots=2)
        diag = CooperativeDiagnoser(3, PAPER, params)
        script = MeetingScript(rng, PAPER, fault=fault)
        sensor = fault_name.split("_")[0]
        for _ in range(6):
            run_meetings(diag, script, [(0, 1)])
            reps = [diag.report(r)[sensor] for r in range(3)]
            assert all(rep["status"] != "faulty" for rep in reps)
        assert [r["status"] for r in reps] == ["suspect", "suspect", "unknown"], fault
        assert all(r["kind"] is None and r["magnitude"] is None for r in reps)


def test_stuck_is_told_by_inconsistent_differences_without_the_flat_readings_evidence():
    # The paper's rule alone: the differences of a stuck compass vary with the heading.
    params = CoopParams(use_flat_readings=False)
    diag = CooperativeDiagnoser(3, PAPER, params)
    for seed in range(20):
        rng = np.random.default_rng([8, seed])
        for fault in (SynthFault(1, "compass_stuck", rng.uniform(0, 360)), SynthFault(1, "compass_offset", 1.5)):
            diag.reset()
            run_meetings(diag, MeetingScript(rng, PAPER, fault=fault), ROUND)
            rep = diag.report(1)["compass"]
            assert rep["status"] == "faulty" and rep["kind"] == fault.fault.split("_")[1]
    # A stuck sonar met at nearly the same gap twice looks like an offset to that rule; the
    # constant readings give it away.
    fault = SynthFault(0, "sonar_stuck", 1.0)
    for flat, want in ((False, "offset"), (True, "stuck")):
        diag = CooperativeDiagnoser(3, PAPER, CoopParams(use_flat_readings=flat))
        script = MeetingScript(np.random.default_rng(9), PAPER, fault=fault, gap_m=(0.6, 0.6))
        run_meetings(diag, script, ROUND)
        assert diag.report(0)["sonar"]["status"] == "faulty"
        assert diag.report(0)["sonar"]["kind"] == want


# ------------------------------------------------------------------------------------------
# The healthy team
# ------------------------------------------------------------------------------------------


def test_a_thousand_healthy_meetings_fail_tests_at_the_predicted_rate():
    """1,000 healthy meetings (one sonar and one compass test each): failures within the upper
    ALPHA tail of Binomial(1000, P_sonar) + Binomial(1000, P_compass) (0.13 expected, at most 2),
    and every sequence without a failed test ends with every robot ok."""
    diag = CooperativeDiagnoser(3, PAPER, CoopParams())
    n_meetings = failures = 0
    healthy = {"status": "ok", "kind": None, "magnitude": None, "magnitude_max": None}
    for seed in range(100):
        rng = np.random.default_rng([11, seed])
        diag.reset()
        pairs = [tuple(p) for _ in range(4) for p in rng.permutation(ROUND).tolist()][:10]
        run_meetings(diag, MeetingScript(rng, PAPER), pairs)
        assert len(diag.meetings) == 10
        failed = sum(not r.passed for m in diag.meetings for r in m.reports[:2])  # the pair's two tests
        assert failed == sum(not r.passed for m in diag.meetings for r in m.reports[2:])  # seen from both sides
        if failed == 0:
            assert all(diag.report(r) == {"sonar": healthy, "compass": healthy} for r in range(3)), seed
        failures += failed
        n_meetings += len(diag.meetings)
    assert n_meetings == 1000
    predicted = convolve(binomial(1000, diag.false_alarm_sonar), binomial(1000, diag.false_alarm_compass))
    assert failures <= predicted.upper(ALPHA), (failures, predicted.mean)


# ------------------------------------------------------------------------------------------
# Meetings and messages
# ------------------------------------------------------------------------------------------


def test_broken_meeting_counts_for_nothing():
    rng = np.random.default_rng(12)
    diag = CooperativeDiagnoser(3, PAPER)
    script = MeetingScript(rng, PAPER, fault=SynthFault(0, "sonar_offset", 0.4))
    for readings in script.meeting(0, 1, diag.n_readings - 1):
        assert diag.step(readings) == ()
    assert diag.active_meetings == ((0, 1, diag.n_readings - 1),)
    diag.step(script.separation())
    assert diag.active_meetings == () and diag.meetings == ()
    assert _status(diag, "sonar") == ["unknown"] * 3
    run_meetings(diag, script, [(0, 1)])  # a fresh, complete meeting does count
    assert len(diag.meetings) == 1 and _status(diag, "sonar") == ["suspect", "suspect", "unknown"]


def test_holding_still_is_one_test_until_the_pair_separates():
    rng = np.random.default_rng(13)
    diag = CooperativeDiagnoser(3, PAPER)
    script = MeetingScript(rng, PAPER)
    steps = script.meeting(0, 1, 4 * diag.n_readings)
    done = [diag.step(r) for r in steps]
    assert sum(len(d) for d in done) == 1 and len(done[diag.n_readings - 1]) == 1
    diag.step(script.separation())
    for r in script.meeting(0, 1, diag.n_readings):
        diag.step(r)
    assert len(diag.meetings) == 2 and diag.meetings[1].start_step == 4 * diag.n_readings + 1


def test_a_robot_is_in_one_meeting_at_a_time_the_nearer_first():
    diag = CooperativeDiagnoser(3, PAPER_NO_CAMERA, CoopParams(sample_count=2))
    # 0 sees 1 (1.0 m by camera) and 2 (0.6 m) squarely; 1 and 2 both see 0.
    readings = [
        Reading(0.0, 0.6, {1: (2.0, 1.0), 2: (-3.0, 0.6)}),
        Reading(182.0, 1.0, {0: (0.0, 1.0)}),
        Reading(177.0, 0.6, {0: (0.0, 0.6)}),
    ]
    diag.step(readings)
    assert diag.active_meetings == ((0, 2, 1),)
    (m,) = diag.step(readings)
    assert m.robots == (0, 2)
    # (0, 2) has not separated, so it cannot meet again; 0 is free, and (0, 1) may meet.
    assert diag.active_meetings == ((0, 1, 1),)  # started at once, in the step (0, 2) completed


def test_meeting_range_tolerates_one_faulty_sonar():
    diag = CooperativeDiagnoser(3, PAPER_NO_CAMERA, CoopParams(sample_count=1))
    far = [Reading(0.0, 3.0, {1: (0.0, None)}), Reading(180.0, 1.0, {0: (0.0, None)}), Reading(0.0, 3.0)]
    (m,) = diag.step(far)  # 0's sonar reads its maximum (stuck?) but 1's says they are near
    assert m.robots == (0, 1) and not m.reports[0].passed
    both_far = [Reading(0.0, 2.0, {2: (0.0, None)}), Reading(0.0, 3.0), Reading(180.0, 2.0, {0: (0.0, None)})]
    assert diag.step(both_far) == ()
    askew = [Reading(0.0, 1.0, {1: (8.0, None)}), Reading(180.0, 1.0, {0: (0.0, None)}), Reading(0.0, 3.0)]
    assert diag.step(askew) == ()  # 8 deg > the 7.5 deg tolerance


def test_each_robot_tests_its_own_averages_against_the_message():
    rng = np.random.default_rng(14)
    diag = CooperativeDiagnoser(3, PAPER)
    script = MeetingScript(rng, PAPER, fault=SynthFault(1, "compass_offset", 1.2))
    steps = script.meeting(1, 2, diag.n_readings)
    for r in steps:
        diag.step(r)
    (m,) = diag.last_meetings
    msg_1, msg_2 = m.messages
    assert (msg_1.sender, msg_1.receiver, msg_2.sender, msg_2.receiver) == (1, 2, 2, 1)
    own = {
        r: (
            sonar_mean_m([s[r].sonar_m for s in steps[: diag.n_sonar]]),
            angle_mean_deg([s[r].compass_deg for s in steps[: diag.n_compass]]),
            sonar_mean_m([s[r].peers[3 - r].bearing_deg for s in steps[: diag.n_compass]]),
        )
        for r in (1, 2)
    }
    assert (msg_1.sonar_mean_m, msg_1.heading_mean_deg, msg_1.bearing_mean_deg) == pytest.approx(own[1])
    assert (msg_2.sonar_mean_m, msg_2.heading_mean_deg, msg_2.bearing_mean_deg) == pytest.approx(own[2])
    reports = {(r.robot, r.sensor): r for r in m.reports}
    assert reports[(1, "sonar")].difference == pytest.approx(own[1][0] - msg_2.sonar_mean_m)
    assert reports[(2, "compass")].difference == pytest.approx(
        compass_difference(*own[2][1:], msg_1.heading_mean_deg, msg_1.bearing_mean_deg)
    )
    assert reports[(1, "compass")].difference == pytest.approx(1.2, abs=0.5)
    assert not reports[(1, "compass")].passed and not reports[(2, "compass")].passed
    assert reports[(1, "sonar")].passed
    info = m.as_dict()
    assert info["robots"] == [1, 2] and len(info["tests"]) == 4 and info is not m.as_dict()


def test_report_is_fresh_plain_python():
    diag = CooperativeDiagnoser(3, PAPER)
    run_meetings(diag, MeetingScript(np.random.default_rng(15), PAPER, fault=SynthFault(0, "sonar_offset", 0.2)), ROUND)
    a, b = diag.report(0), diag.report(0)
    assert a == b and a is not b and a["sonar"] is not b["sonar"]
    assert type(a["sonar"]["status"]) is str and type(a["sonar"]["magnitude"]) is float
    a["sonar"]["status"] = "mutated"
    assert diag.report(0)["sonar"]["status"] == "faulty"


# ------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"p_n": 1.0}, ValueError, r"p_n: expected a probability in \(0, 1\), got 1.0"),
        ({"p_n": "high"}, TypeError, r"p_n: expected a real number, got str"),
        ({"threshold_sonar_m": 0.0}, ValueError, r"threshold_sonar_m: expected a finite value > 0, got 0.0"),
        ({"threshold_compass_deg": math.nan}, ValueError, r"threshold_compass_deg: expected a finite value"),
        ({"sample_count": "eq15"}, ValueError, r"sample_count: expected 'eq14', 'paper' or an int >= 1, got 'eq15'"),
        ({"sample_count": 0}, ValueError, r"sample_count: expected .* got 0"),
        ({"sample_count": 2.5}, TypeError, r"sample_count: expected .* got 2.5"),
        ({"sample_count": True}, TypeError, r"sample_count: expected .* got True"),
        ({"max_samples": 0}, ValueError, r"max_samples: expected an int >= 1 or None, got 0"),
        (
            {"bearing_tolerance_deg": 95.0},
            ValueError,
            r"bearing_tolerance_deg: expected a value in \(0, 90\), got 95.0",
        ),
        ({"meeting_range_m": -1}, ValueError, r"meeting_range_m: expected a finite value > 0, got -1"),
        ({"consistency_sigmas": 0.0}, ValueError, r"consistency_sigmas: expected a value > 0 or None"),
        ({"missed_detection_prob": 0.0}, ValueError, r"missed_detection_prob: expected a probability"),
        ({"use_flat_readings": 1}, TypeError, r"use_flat_readings: expected a bool, got 1"),
    ],
)
def test_bad_params_raise(kwargs, error, match):
    with pytest.raises(error, match=match):
        CoopParams(**kwargs)


def test_bad_constructor_arguments_and_functions_raise():
    with pytest.raises(ValueError, match=r"n_robots: expected an int >= 2, got 1"):
        CooperativeDiagnoser(1, PAPER)
    with pytest.raises(TypeError, match=r"noise: expected a NoiseParams, got str"):
        CooperativeDiagnoser(3, "paper_layer2")
    with pytest.raises(TypeError, match=r"params: expected a CoopParams or None"):
        CooperativeDiagnoser(3, PAPER, {"p_n": 0.99})
    with pytest.raises(ValueError, match=r"mode: expected one of eq14, paper, got 'eq16'"):
        sample_count(0.1, 0.1, 0.5, 0.9999, "eq16")
    with pytest.raises(ValueError, match=r"threshold: expected a finite value > 0, got -0.5"):
        sample_count(0.1, 0.1, -0.5, 0.9999)
    with pytest.raises(ValueError, match=r"sigma_j: expected a finite standard deviation >= 0, got -0.1"):
        sample_count(0.1, -0.1, 0.5, 0.9999)
    with pytest.raises(ValueError, match=r"p_n: expected a probability in \(0, 1\), got 0"):
        d_p(0)


def test_bad_readings_raise():
    diag = CooperativeDiagnoser(3, PAPER)
    good = Reading(10.0, 1.0)
    with pytest.raises(ValueError, match=r"readings: expected 3 readings \(one per robot\), got 2"):
        diag.step([good, good])
    with pytest.raises(TypeError, match=r"readings\[1\]: expected a Reading, got tuple"):
        diag.step([good, (10.0, 1.0, {}), good])
    with pytest.raises(TypeError, match=r"readings: expected a sequence of 3 Reading, got Reading"):
        diag.step(good)
    with pytest.raises(ValueError, match=r"readings\[0\].peers: expected peer indices in \[0, 3\) other than 0, got 0"):
        diag.step([Reading(0.0, 1.0, {0: (0.0, None)}), good, good])
    with pytest.raises(ValueError, match=r"other than 2, got 5"):
        diag.step([good, good, Reading(0.0, 1.0, {5: (0.0, None)})])
    with pytest.raises(ValueError, match=r"Reading.compass_deg: expected a finite value, got nan"):
        Reading(math.nan, 1.0)
    with pytest.raises(ValueError, match=r"Reading.sonar_m: expected a finite value, got inf"):
        Reading(0.0, math.inf)
    with pytest.raises(ValueError, match=r"Reading.sonar_m: expected a distance >= 0, got -0.1"):
        Reading(0.0, -0.1)
    with pytest.raises(ValueError, match=r"Reading.peers\[1\].bearing_deg: expected a finite value, got nan"):
        Reading(0.0, 1.0, {1: (math.nan, None)})
    with pytest.raises(ValueError, match=r"Reading.peers\[1\].distance_m: expected >= 0 or None, got -2"):
        Reading(0.0, 1.0, {1: (0.0, -2)})
    with pytest.raises(TypeError, match=r"Reading.peers\[1\]: expected \(bearing_deg, distance_m or None\), got 3.0"):
        Reading(0.0, 1.0, {1: 3.0})
    with pytest.raises(TypeError, match=r"Reading.peers: expected int peer indices >= 0, got key 'a'"):
        Reading(0.0, 1.0, {"a": (0.0, None)})
    with pytest.raises(TypeError, match=r"Reading.compass_deg: expected a real number, got str"):
        Reading("north", 1.0)
    with pytest.raises(ValueError, match=r"robot index: expected an int in \[0, 3\), got 3"):
        diag.report(3)
    assert Reading(0.0, 1.0, {1: PeerSighting(2.0)}).peers[1] == (2.0, None)


def test_readings_from_team_arrays():
    visible = np.array([[False, True, False], [True, False, False], [False, False, False]])
    bearing = np.array([[0.0, 2.5, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    readings = readings_from_arrays(np.array([10.0, 190.0, 5.0]), np.array([0.8, 0.81, 3.0]), visible, bearing)
    assert readings[0] == Reading(10.0, 0.8, {1: (2.5, None)})
    assert dict(readings[1].peers) == {0: PeerSighting(-1.0, None)} and dict(readings[2].peers) == {}
    with pytest.raises(ValueError, match=r"expected compass_deg and sonar_m of length n"):
        readings_from_arrays([0.0, 0.0], [1.0, 1.0], visible, bearing)


def test_readings_from_arrays_check_all_at_once_as_one_reading_at_a_time():
    """Arrays are checked at once and their Readings built unchecked; they must be the Readings
    built one at a time, and anything a Reading refuses is still refused with its message."""
    rng = np.random.default_rng(2)
    for _ in range(50):
        visible = rng.random((4, 4)) < 0.5
        np.fill_diagonal(visible, False)
        compass, sonar = rng.uniform(0, 360, 4), rng.uniform(0, 3, 4)
        bearing, dist = rng.uniform(-30, 30, (4, 4)), rng.uniform(0, 3, (4, 4))
        bearing[~visible] = np.nan  # entries of pairs not in view are never read
        one_at_a_time = [
            Reading(float(compass[i]), float(sonar[i]), {j: (float(bearing[i, j]), float(dist[i, j]))
                                                        for j in range(4) if visible[i, j]})
            for i in range(4)
        ]  # fmt: skip
        readings = readings_from_arrays(compass, sonar, visible, bearing, dist)
        assert readings == one_at_a_time
        assert all(type(v) is float for r in readings for p in r.peers.values() for v in p)
    visible = np.array([[False, True], [False, False]])
    with pytest.raises(ValueError, match=r"Reading.sonar_m: expected a distance >= 0, got -0.5"):
        readings_from_arrays(np.zeros(2), np.array([1.0, -0.5]), visible, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"Reading.compass_deg: expected a finite value, got nan"):
        readings_from_arrays(np.array([np.nan, 0.0]), np.ones(2), visible, np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"Reading.peers\[1\].bearing_deg: expected a finite value, got inf"):
        readings_from_arrays(np.zeros(2), np.ones(2), visible, np.array([[0.0, np.inf], [0.0, 0.0]]))
    with pytest.raises(ValueError, match=r"Reading.peers\[1\].distance_m: expected >= 0 or None, got -1.0"):
        readings_from_arrays(np.zeros(2), np.ones(2), visible, np.zeros((2, 2)), -np.ones((2, 2)))


def _ledger(close):
    p = CoopParams()
    return SensorLedger("sonar", 3, -math.log(1 - p.p_n), -math.log(p.missed_detection_prob), 0.0126, 3.89, close)


@pytest.mark.parametrize("close", [True, False])
def test_a_noisy_record_no_fault_explains_is_suspect_not_faulty_in_the_close_meeting(close):
    """Campaign run 882 of the closed-loop campaign: robots 0 and 1 disagree once (a pillar at 0's
    nose), then 0 agrees with 2 and with 1, and 1 with 2. Two passes after one failure are cheaper
    than the false alarm, so the cheapest hypothesis is "0 faulty since that test"; but its
    differences (0.094, then about 0) are no offset and its readings had noise (not stuck). The
    close meeting leaves 0 suspect and blames nobody else; the paper's rules isolate 0 as stuck."""
    ledger = _ledger(close)
    for step, (i, j, passed, d) in enumerate(
        [(0, 2, True, 0.018), (0, 1, False, 0.094), (1, 2, True, -0.011), (0, 2, True, -0.003), (1, 2, True, -0.012)]
    ):
        ledger.add(PairTest(step, step, i, j, passed, d, (False, False), (False, False)))
    statuses = [(s.status, s.kind) for s in ledger.status]
    assert statuses == [("suspect" if close else "faulty", None if close else "stuck"), ("ok", None), ("ok", None)]


def test_the_close_meeting_still_isolates_offsets_and_stuck_sensors():
    ledger = _ledger(True)
    for step, (i, j, passed, d) in enumerate([(0, 1, False, 0.12), (0, 2, False, 0.11), (1, 2, True, 0.0)]):
        ledger.add(PairTest(step, step, i, j, passed, d, (False, False), (False, False)))
    assert (ledger.status[0].status, ledger.status[0].kind) == ("faulty", "offset")
    ledger = _ledger(True)
    for step, (i, j, passed, d, const) in enumerate(
        [(0, 1, False, 0.4, (True, False)), (0, 2, False, -0.3, (True, False)), (1, 2, True, 0.0, (False, False))]
    ):
        ledger.add(PairTest(step, step, i, j, passed, d, (False, False), (False, False), const))
    assert (ledger.status[0].status, ledger.status[0].kind) == ("faulty", "stuck")


@pytest.mark.parametrize("close", [True, False])
def test_one_unclipped_difference_sizes_an_offset_in_the_close_meeting_only(close):
    """Robot 0's sonar, clipped at 0 m against robot 1 (an upper bound, -0.18 m), then read with
    noise against robot 2 (-0.33 m), while 1 and 2 agree. In the close meeting a sensor with noise
    is not stuck, so the one unclipped difference makes it an offset of that size; the paper's
    rule waits for a second difference and keeps the bound."""
    ledger = _ledger(close)
    tests = [
        (0, 1, False, -0.18, (True, False)),
        (1, 2, True, 0.004, (False, False)),
        (0, 2, False, -0.33, (False, False)),
    ]
    for step, (i, j, passed, d, clipped) in enumerate(tests):
        ledger.add(PairTest(step, step, i, j, passed, d, (False, False), clipped))
        if step == 1:  # the clipped test alone: faulty, its size bounded, sizing needed in either mode
            s = ledger.status[0]
            assert (s.status, s.kind, s.magnitude_max, s.sizing) == ("faulty", None, -0.18, True)
    s = ledger.status[0]
    if close:
        assert (s.status, s.kind, s.magnitude, s.magnitude_max, s.sizing) == ("faulty", "offset", -0.33, None, False)
    else:
        assert (s.status, s.kind, s.magnitude, s.magnitude_max, s.sizing) == ("faulty", None, None, -0.18, True)
    assert [t.status for t in ledger.status[1:]] == ["ok", "ok"]


@pytest.mark.parametrize("close", [True, False])
@pytest.mark.parametrize("varied_in", ["none", "onset test", "later test"])
def test_readings_that_changed_between_clipped_tests_make_an_offset_of_unknown_size(close, varied_in):
    """Robot 0's sonar is clipped at 0 m in both its tests (bounds -0.18 and -0.20 m), while 1 and 2
    agree. A stuck sonar repeats one value, so in the close meeting readings that changed between
    two of 0's tests since the onset make it an offset, of unknown size (the bound kept, sizing
    still asked); a change reported with the onset test itself may predate the onset and says
    nothing, and the paper's rules never read the flag. A change since 0's last test counts too."""
    ledger = _ledger(close)
    tests = [
        (0, 1, False, -0.18, "onset test"),
        (1, 2, True, 0.004, None),
        (0, 2, False, -0.20, "later test"),
    ]
    for step, (i, j, passed, d, where) in enumerate(tests):
        clipped = (True, False) if i == 0 else (False, False)
        varied = (where == varied_in, where == varied_in)
        ledger.add(PairTest(step, step, i, j, passed, d, (False, False), clipped, (False, False), varied))
    s = ledger.status[0]
    if close and varied_in == "later test":
        assert (s.status, s.kind, s.magnitude, s.magnitude_max, s.sizing) == ("faulty", "offset", None, -0.20, True)
    else:
        assert (s.status, s.kind, s.magnitude, s.magnitude_max, s.sizing) == ("faulty", None, None, -0.20, True)
    assert [t.status for t in ledger.status[1:]] == ["ok", "ok"]
    ledger.vary(0)  # robot 0 sees its readings change after its last test: that one follows the onset
    s = ledger.status[0]
    assert (s.kind, s.magnitude, s.magnitude_max, s.sizing) == ("offset" if close else None, None, -0.20, True)


def test_the_unseen_changes_a_diagnoser_takes_are_checked():
    diag = CooperativeDiagnoser(3, NoiseParams())
    for bad, got in (
        (np.zeros((3, 2)), "float64 (3, 2)"),
        (np.zeros((2, 2), bool), "bool (2, 2)"),
        ([[True] * 2] * 3, "list"),
    ):
        with pytest.raises(
            ValueError, match=rf"unseen: expected a bool array of shape \(3, 2\) or None, got {re.escape(got)}"
        ):
            diag.idle(1, bad)
    diag.idle(1, np.ones((3, 2), bool))  # still usable
    assert diag.report(0)["sonar"]["status"] == "unknown"
