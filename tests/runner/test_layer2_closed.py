"""Layer 2 where robots drive to meet: the close-range meeting finds real faults and keeps healthy sensors healthy.

Through the real env in closed loop (pymunk, the default arena with its pillars, MeetingPolicy told by
the diagnoser when a check completes): offsets of either sign at 1.0, 1.5 and 3 thresholds and
stuck sensors across their range are still found (the close-range rules mask none of them); and,
in constructed scenes, a pillar beside the line and a third robot in a sonar cone do not fail a
healthy test.
"""

import math

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.fdi.cooperative import CooperativeDiagnoser, CoopParams
from coopfdi_env.fdi.messages import Reading
from coopfdi_env.fdi.pairwise import false_alarm_rate
from coopfdi_env.runner.layer2 import layer2_closed_run
from coopfdi_env.sim.config import ArenaParams, NoiseParams, noise_preset
from coopfdi_env.wrappers import CooperativeFDI, find_diagnoser

from helpers.stats import binomial

THRESHOLD = {"sonar_offset": CoopParams().threshold_sonar_m, "compass_offset": CoopParams().threshold_compass_deg}


def _faulty_report(rec):
    return rec.reports[rec.robot][rec.fault.split("_")[0]]


@pytest.mark.parametrize("fault", ["sonar_offset", "compass_offset"])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_offsets_of_either_sign_are_found(fault, sign):
    """At 1.5 and 3 thresholds each test of the faulty sensor fails with probability 0.977 and
    1 - 1e-9 (the offset is 2 and 8 test sigmas beyond the threshold): every run isolates and sizes
    it. At exactly 1 threshold a test fails with probability 1/2 + Phi(-2 D_TH / sigma_t) ~ 1/2:
    over six runs the share of the faulty sensor's tests that fail must not fall below the
    binomial bound of that prediction at alpha = 1e-3 (a rule that voided or passed its failing
    tests, masking the fault, would)."""
    for level in (1.5, 3.0):
        for seed in (40_000, 40_001):
            rec = layer2_closed_run(seed, fault, magnitude=sign * level * THRESHOLD[fault], robot_index=seed % 3)
            rep = _faulty_report(rec)
            assert rep["status"] == "faulty" and rep["kind"] == "offset" and rec.correct, (level, seed, rep)
            assert rep["magnitude"] == pytest.approx(sign * level * THRESHOLD[fault], rel=0.25)
    tests = failures = 0
    for seed in range(40_010, 40_016):
        rec = layer2_closed_run(seed, fault, magnitude=sign * THRESHOLD[fault], robot_index=seed % 3)
        tests += rec.faulty_tests
        failures += rec.faulty_test_failures
    assert tests >= 20
    assert failures >= binomial(tests, 0.5).lower(1e-3), (failures, tests)


@pytest.mark.parametrize(
    "fault,values",
    [
        ("sonar_stuck", (0.0, 0.15, 0.2, 0.25, 0.5, 3.0)),  # 0.15-0.25: inside the range of meeting gaps
        ("compass_stuck", (0.0, 90.0, 180.0, 270.0, 359.9)),
    ],
)
def test_stuck_sensors_at_any_value_are_found(fault, values):
    """A stuck sensor is isolated whatever its value, one inside the meeting gaps included: the gap
    is drawn anew for every meeting, so a stuck sonar agrees with its peer only by coincidence. A
    sonar stuck at 0 reads like an offset below minus the gap: faulty, its kind left open."""
    for k, value in enumerate(values):
        rec = layer2_closed_run(41_000 + k, fault, magnitude=value, robot_index=k % 3)
        rep = _faulty_report(rec)
        assert rep["status"] == "faulty", (value, rep)
        assert rep["kind"] == "stuck" or (fault == "sonar_stuck" and value == 0.0), (value, rep)


def test_a_closed_loop_run_is_a_pure_function_and_counts_its_meetings():
    a = layer2_closed_run(5, "compass_offset", rounds=1)
    b = layer2_closed_run(5, "compass_offset", rounds=1)
    assert a == b
    assert a.meetings >= 3 and len(a.approach_to_test_s) == a.meetings and a.finished
    assert a.healthy_tests == a.healthy_sonar_tests + a.healthy_compass_tests
    assert all(0.5 <= d <= a.time_s for d in a.approach_to_test_s)  # a meeting takes at least its 5 readings
    with pytest.raises(ValueError, match="max_s: expected a duration >= 0.1 s"):
        layer2_closed_run(5, None, max_s=0.0)
    with pytest.raises(ValueError, match="fault: expected None or one of"):
        layer2_closed_run(5, "left_wheel_stuck")


# ---- constructed scenes: what the close-range rules do, through the env ------------------------

SILENT_RANGE = noise_preset("paper_layer2", camera_range_per_m=0.0)


def _scene(pillars, poses, meeting):
    env = CooperativeFDI(
        coopfdi_env.parallel_env(noise=SILENT_RANGE, arena=ArenaParams(obstacles=pillars)), meeting=meeting
    )
    env.reset(seed=0, options={"faults": [], "poses": poses})
    rest = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(10):
        *_, infos = env.step(rest)
    return find_diagnoser(env), env.unwrapped.sim, infos


def test_a_pillar_beside_the_line_fails_the_papers_test_and_not_the_close_one():
    """Robots 0 and 1 face each other, robot 2 far off. A pillar beside the line between them, clear
    of it by 4 cm, is inside robot 0's sonar cone and nearer than robot 1: the paper's handshake
    meets at a 1 m gap and the healthy sonars disagree; the close-range meeting does not meet there
    (robot 1 does not fill robot 0's cone)."""
    poses = {"robot_0": (1.0, 2.0, 0.0), "robot_1": (2.2, 2.0, 180.0), "robot_2": (3.5, 0.5, 90.0)}
    pillar = ((1.55, 2.16, 0.12),)
    diag, sim, _ = _scene(pillar, poses, "paper")
    assert sim.last.sonar_m[0] < 0.6 and sim.last.visible[0, 1] and sim.last.visible[1, 0]
    assert diag.meetings and not diag.meetings[0].reports[0].passed  # the paper's meeting: a false failure
    diag, _, infos = _scene(pillar, poses, "close")
    assert not diag.meetings and not diag.active_meetings
    assert infos["robot_0"]["fdi"]["cooperative"]["sonar"]["status"] == "unknown"


def test_a_pillar_wedged_between_two_close_robots_voids_the_sonar_test():
    """Robots 0.25 m apart, a pillar beside the line between them (clear of it by 1 cm) inside both
    sonar cones: both sonars read far less than both cameras range, so the sonar test is void (no
    evidence either way); the compass test is made, and passes."""
    poses = {"robot_0": (1.0, 2.0, 0.0), "robot_1": (1.45, 2.0, 180.0), "robot_2": (3.5, 0.5, 90.0)}
    diag, sim, infos = _scene(((1.225, 2.13, 0.12),), poses, "close")
    assert sim.last.sonar_m[:2].max() < 0.15  # both sonars range the pillar, 0.25 m being the gap
    (m,) = diag.meetings
    sonar, compass = m.reports[0], m.reports[1]
    assert sonar.void and not compass.void and compass.passed
    for a in ("robot_0", "robot_1"):
        assert infos[a]["fdi"]["cooperative"] == {
            "sonar": {"status": "unknown", "kind": None, "magnitude": None, "magnitude_max": None},
            "compass": {"status": "ok", "kind": None, "magnitude": None, "magnitude_max": None},
        }


def test_a_third_robot_in_a_sonar_cone_voids_the_samples_and_moving_it_away_lets_the_test_pass():
    """Robots 0 and 1 0.2 m apart face each other; robot 2 stands beside the line between them,
    its disc inside robot 0's sonar cone and nearer than robot 1, and robot 0's camera sees it
    there: no sample is taken, so no test is made. Moved away, the meeting completes and both
    tests pass."""
    poses = {"robot_0": (1.0, 2.0, 0.0), "robot_1": (1.4, 2.0, 180.0), "robot_2": (1.2, 2.11, 0.0)}
    env = CooperativeFDI(coopfdi_env.parallel_env(noise=SILENT_RANGE, arena=ArenaParams(n_obstacles=0)))
    env.reset(seed=0, options={"faults": [], "poses": poses})
    sim, diag = env.unwrapped.sim, find_diagnoser(env)
    rest = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(10):
        env.step(rest)
    assert sim.last.visible[0, 2] and sim.last.sonar_m[0] < 0.2  # robot 0 sees robot 2, and ranges it
    assert diag.active_meetings and all(k == 0 for *_, k in diag.active_meetings) and not diag.meetings
    sim.teleport({"robot_2": (3.5, 0.5, 90.0)})
    for _ in range(diag.n_readings + 1):
        env.step(rest)
    (m,) = diag.meetings
    assert all(r.passed and not r.void for r in m.reports)


# ---- the diagnoser alone: the close-range rules on synthetic readings ---------------------------


def _close(**kw):
    return CooperativeDiagnoser(3, NoiseParams(camera_bearing_deg=0.0), CoopParams(meeting="close", **kw))


def _readings(gap_0=0.2, gap_1=0.2, bearing=0.0, sonar=(0.2, 0.2), third=None):
    """Robots 0 and 1 facing each other; ``third``: (bearing, gap) of robot 2 in robot 0's camera."""
    peers0 = {1: (bearing, gap_0)}
    if third is not None:
        peers0[2] = third
    return [
        Reading(0.0, sonar[0], peers0),
        Reading(180.0, sonar[1], {0: (-bearing, gap_1)}),
        Reading(90.0, 3.0, {}),
    ]


def test_the_close_meeting_needs_the_peer_to_fill_both_cones():
    """D sin(half-angle + |bearing|) <= cone_fill x radius, D the centre distance from the camera:
    at 0.6 x 0.10 m and 7.5 deg, an aligned peer fills the cone up to a gap of 0.26 m; at a 2 deg
    bearing up to 0.16 m."""
    d = _close()
    for gap, bearing, meets in ((0.25, 0.0, True), (0.27, 0.0, False), (0.155, 2.0, True), (0.17, 2.0, False)):
        d.reset()
        d.step(_readings(gap, gap, bearing))
        assert bool(d.active_meetings) == meets, (gap, bearing)
    d.reset()
    d.step(_readings(0.15, 0.9))  # one robot's camera ranges the other far: no meeting
    assert not d.active_meetings
    p = CoopParams()  # the 0.26 m of the docs, from the defaults: cone_fill r / sin(half-angle) - 2 r
    limit = p.cone_fill * p.body_radius_m / math.sin(math.radians(p.sonar_half_angle_deg)) - 2 * p.body_radius_m
    assert math.isclose(limit, 0.2597, abs_tol=1e-3)


def test_a_third_robot_in_the_cone_voids_the_step_unless_clearly_farther():
    d = _close()
    for third, counted in (((10.0, 0.1), False), ((40.0, 0.1), True), ((10.0, 0.6), True)):
        d.reset()
        for _ in range(d.n_readings - 1):
            d.step(_readings(third=third))
        (meeting,) = d.active_meetings
        assert (meeting[2] > 0) == counted, third


def test_a_sonar_test_is_void_only_when_both_sonars_read_short():
    """Both sonars far below both cameras: void. One sonar short (a negative offset, or stuck
    low): a failed test, as ever, so that no single faulty sonar can void its own test."""
    for sonar, void, passed in (((0.1, 0.1), True, True), ((0.1, 0.2), False, False), ((0.2, 0.2), False, True)):
        d = _close()
        for _ in range(d.n_readings):
            d.step(_readings(sonar=sonar))
        (m,) = d.meetings
        assert m.reports[0].void == void and m.reports[2].void == void, sonar
        assert m.reports[0].passed == passed, sonar
    assert false_alarm_rate(0.02, 0.02, 0.05, 5) < 1e-4  # the design: a healthy pair fails below 1e-4


def test_one_meeting_with_constant_readings_names_a_stuck_sensor():
    """The close-range meeting: robot 0's sonar reads one value n times over (stuck), robot 1's is
    noisy: after that one meeting robot 0's sonar is faulty and stuck, robot 1's ok. Pinned at 0 m
    (an offset below minus the gap reads so too), the kind is left open."""
    rng = np.random.default_rng(3)
    for stuck, kind in ((0.5, "stuck"), (0.0, None)):
        d = _close()
        for _ in range(d.n_readings):
            d.step(_readings(sonar=(stuck, 0.2 + 0.02 * rng.standard_normal())))
        (m,) = d.meetings
        assert m.reports[0].constant and not m.reports[2].constant
        # pinned at 0 m, the difference bounds the offset from above, and the sonar needs sizing
        bound = m.reports[0].difference if kind is None else None
        assert d.report(0)["sonar"] == {"status": "faulty", "kind": kind, "magnitude": None, "magnitude_max": bound}
        assert d.needs_sizing(0) == (kind is None) and not d.needs_sizing(1)
        assert d.report(1)["sonar"]["status"] == "ok"


def test_a_sonar_clipped_at_0_is_sized_at_a_longer_gap():
    """Robot 0's sonar is offset by -0.35 m: at the close gap (0.2 m) it reads 0, so the test isolates
    it with an upper bound (the difference) and its size open (an offset: its readings changed after
    the test, as a stuck sonar's do not), and it needs sizing. Pairs with it may
    then meet 0.6-1.5 m apart (by the cameras) and the 5-degree bearing a close meeting refuses; two
    such tests against ok peers size the offset. Without a sonar to size, no pair meets that far."""
    rng = np.random.default_rng(4)
    offset, far = -0.35, 0.7

    def readings(pair, gap, bearing=0.0):
        noisy = [max(0.0, gap + 0.02 * rng.standard_normal() + (offset if r == 0 else 0.0)) for r in pair]
        out = [Reading(h, 3.0, {}) for h in (0.0, 180.0, 90.0)]
        (a, b), (sa, sb) = pair, noisy
        out[a] = Reading(out[a].compass_deg, sa, {b: (bearing, gap)})
        out[b] = Reading(out[b].compass_deg, sb, {a: (-bearing, gap)})
        return out

    d = _close()
    d.step(readings((1, 2), far))  # a healthy pair at 0.7 m: no meeting in the close mode
    assert not d.active_meetings
    d.reset()
    for pair in ((0, 1), (1, 2)):  # 0 reads 0 against 1; 1 and 2 agree: 0 faulty, its size open
        for _ in range(d.n_readings):
            d.step(readings(pair, 0.2))
        d.step([Reading(h, 3.0, {}) for h in (0.0, 180.0, 90.0)])  # the pair separates
    rep = d.report(0)["sonar"]
    assert rep["status"] == "faulty" and rep["kind"] == "offset" and rep["magnitude"] is None
    assert rep["magnitude_max"] < -0.15
    assert d.needs_sizing(0) and not d.needs_sizing(1) and not d.needs_sizing(2)
    d.step(readings((1, 2), far))  # still no long meeting for a pair without a sonar to size
    assert not d.active_meetings
    for pair in ((0, 1), (0, 2)):  # robot 0 at the longer gap, 5 deg off: meetings, unclipped
        for _ in range(d.n_readings):
            d.step(readings(pair, far, bearing=5.0))
        d.step([Reading(h, 3.0, {}) for h in (0.0, 180.0, 90.0)])
    rep = d.report(0)["sonar"]
    assert rep["status"] == "faulty" and rep["kind"] == "offset" and rep["magnitude_max"] is None
    assert rep["magnitude"] == pytest.approx(offset, abs=0.04) and not d.needs_sizing(0)


@pytest.mark.parametrize("offset", [-0.4, -0.25])
def test_a_large_negative_sonar_offset_is_sized_in_closed_loop(offset):
    """Closed loop: a sonar offset more negative than the close meeting's gap reads 0 m there; the
    team then meets in the paper's geometry and sizes it: the mean of at least two tests' differences,
    within 4 of its standard deviations (sigma_t / sqrt 2 with sigma_t one test's, eqs. 14-15; a miss
    once in 1.6e4 runs)."""
    sigma_t = CooperativeDiagnoser(3, noise_preset("paper_layer2"), CoopParams(meeting="close")).sigma_test_sonar_m
    for seed in (50_001, 50_002):
        rec = layer2_closed_run(seed, "sonar_offset", magnitude=offset, robot_index=seed % 3)
        rep = _faulty_report(rec)
        assert rep["status"] == "faulty" and rep["kind"] == "offset" and rec.correct, (seed, rep)
        assert abs(rep["magnitude"] - offset) <= 4.0 * sigma_t / math.sqrt(2.0), (seed, rep)


def test_two_robots_touching_read_0_and_blame_nobody():
    """Both sonars pinned at 0 m (the robots touch): each robot's readings are all one value, but
    neither peer ranges a gap, so neither is evidence against its sonar: both ok. Against a peer
    that ranges 0.2 m, they are a stuck (or clipped) sonar's signature and robot 0 is faulty."""
    rng = np.random.default_rng(5)
    for peer_gap, expected in ((0.0, ["ok", "ok"]), (0.2, ["faulty", "ok"])):
        d = _close()
        for _ in range(d.n_readings):
            peer = max(0.0, peer_gap + 0.02 * rng.standard_normal()) if peer_gap else 0.0
            d.step(_readings(gap_0=max(peer_gap, 0.01), gap_1=max(peer_gap, 0.01), sonar=(0.0, peer)))
        assert [d.report(i)["sonar"]["status"] for i in (0, 1)] == expected, peer_gap
