"""Layer-1 decisions (section 3.2) and the virtual-bumper probe (section 3.4) on synthetic data."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from coopfdi_env.fdi.continuous import PROBE_MODES, ContinuousDetector
from coopfdi_env.fdi.models import HYPOTHESES, BankParams
from coopfdi_env.sim.config import RobotParams, noise_preset

from helpers.stats import binomial
from helpers.synth import DT_S, RandomCommands, SynthPlant, run_detector

ROBOT = RobotParams()
NOISE = noise_preset("paper_layer1", ROBOT)
FAULTS = HYPOTHESES[1:]


def detector(n, probe="off", backend="numpy", **params):
    return ContinuousDetector(ROBOT, DT_S, NOISE, BankParams(**params), n_robots=n, backend=backend, probe=probe)


class PushRight(RandomCommands):
    """Random commands whose right wheel always pushes forward (3..10 rad/s)."""

    def __call__(self):
        u = super().__call__()
        u[:, 0] = 3.0 + 7.0 * (u[:, 0] + 10.0) / 20.0
        return u


def closed_loop(det, plant, commands, n_steps, requests=None, on_step=None):
    """Run det on plant as the env wrapper does; returns the per-step probe states."""
    states = []
    for k in range(n_steps):
        u_cmd = commands()
        u_keep = u_cmd.copy()
        u = det.command_override(u_cmd)
        np.testing.assert_array_equal(u_cmd, u_keep)  # the input is not modified
        assert u is not u_cmd
        if on_step is not None:
            on_step(k, det, u_cmd, u)
        det.step(plant.step(u), u, None if requests is None else requests(k, det))
        states.append(det.probe)
    return states


# ---- the paper's plain setting: isolation accuracy and false alarms ------------------------
# The bank isolates fault j only when P(H_j) > P_IS = 0.99: a calibrated bank names a wrong fault
# at most 1 - P_IS = 1 % of the time (and the synthetic plant is exactly the bank's model). A
# campaign of n runs checks that rate, counting a run without the right isolation as a failure:
# at most the upper ALPHA tail of Binomial(n, 0.01) (5 of 100). False alarms: the paper's none.
ALPHA = 1e-3
P_WRONG = 1.0 - BankParams().p_isolate


@pytest.mark.slow
@pytest.mark.parametrize("residual", ["innovation", "posterior"])
@pytest.mark.parametrize("fault", FAULTS)
def test_each_fault_is_isolated_at_the_rate_p_isolate_promises(fault, residual):
    """100 seeded runs (one robot each, onset 1-5 s, 15 s per run, random commands), probe off."""
    n = 100
    j = HYPOTHESES.index(fault)
    rng = np.random.default_rng(100 + j)
    onsets = rng.integers(10, 51, n)
    plant = SynthPlant([fault] * n, onsets, seed=200 + j)
    det = detector(n, residual=residual)
    result = run_detector(det, plant, RandomCommands(n, seed=300 + j), 150)
    right = [i for i in range(n) if result["isolated"][i] == fault and result["isolate"][i] >= onsets[i]]
    wrong = Counter(result["isolated"][i] for i in range(n) if i not in right)
    detect_s = np.mean(result["detect"][right] - onsets[right] + 1) * DT_S
    isolate_s = np.mean(result["isolate"][right] - onsets[right] + 1) * DT_S
    print(
        f"{fault} ({residual}): {len(right)}/{n} right, detection {detect_s:.2f} s, isolation {isolate_s:.2f} s, other {dict(wrong)}"
    )
    assert n - len(right) <= binomial(n, P_WRONG).upper(ALPHA), f"{fault}: {len(right)}/{n} right; {dict(wrong)}"
    assert isolate_s < 3.0


@pytest.mark.slow
@pytest.mark.parametrize("residual", ["innovation", "posterior"])
def test_no_false_alarm_in_200_healthy_runs(residual):
    n = 200
    plant = SynthPlant(["nominal"] * n, [10**9] * n, seed=17)
    det = detector(n, residual=residual)
    result = run_detector(det, plant, RandomCommands(n, seed=18), 300)  # 30 s each
    false_alarms = int((result["detect"] >= 0).sum())
    print(f"healthy ({residual}): {false_alarms} false alarms in {n} runs of 30 s")
    assert false_alarms == 0
    assert all(name is None for name in result["isolated"])
    assert np.all(det.probabilities[:, 0] > 0.5)


def test_detection_needs_consecutive_steps():
    """A fault lasting fewer steps than detect_steps is never detected; P(H0) still dips."""
    det = detector(1, detect_steps=50)
    plant = SynthPlant(["both_wheels_stuck"], [10], seed=1)
    result = run_detector(det, plant, RandomCommands(1, seed=2), 40)
    assert result["detect"][0] == -1 and det.probabilities[0, 0] < 0.01
    det = detector(1)
    plant = SynthPlant(["both_wheels_stuck"], [10], seed=1)
    result = run_detector(det, plant, RandomCommands(1, seed=2), 40)
    assert 12 <= result["detect"][0] <= 20
    assert det.isolated == ("both_wheels_stuck",) and det.probe == ("idle",)


def test_isolation_latches_until_reset():
    det = detector(1)
    plant = SynthPlant(["right_encoder_zero"], [5], seed=3)
    run_detector(det, plant, RandomCommands(1, seed=4), 40)
    assert det.isolated == ("right_encoder_zero",) and det.detected[0]
    # the same robot healthy again: the diagnosis stays
    plant.onsets[:] = 10**9
    run_detector(det, plant, RandomCommands(1, seed=5), 60)
    assert det.probabilities[0, 0] > 0.9
    assert det.isolated == ("right_encoder_zero",) and det.detected[0]
    det.reset()
    assert det.isolated == (None,) and not det.detected[0] and det.probe == ("idle",)
    np.testing.assert_allclose(det.probabilities[0], [1 - 7e-4] + [1e-4] * 7)


def test_reset_makes_runs_repeatable_and_backends_agree():
    def run(det):
        plant = SynthPlant(["right_wheel_stuck", "left_encoder_zero", "nominal"], [10, 20, 10**9], seed=5)
        states = closed_loop(det, plant, RandomCommands(3, seed=6), 60)
        reports = [det.report(i) for i in range(3)]
        for rep in reports:
            del rep["probabilities"]
        return states, reports, det.probabilities

    fast = detector(3, probe="auto")
    first = run(fast)
    fast.reset()
    again = run(fast)
    reference = run(detector(3, probe="auto", backend="filterpy"))
    for other in (again, reference):
        assert other[0] == first[0] and other[1] == first[1]
        np.testing.assert_allclose(other[2], first[2], rtol=0, atol=1e-9)
    assert [r["isolated"] for r in first[1]] == ["right_wheel_stuck", "left_encoder_zero", None]


# ---- the virtual bumper, probe="auto" -----------------------------------------------------


@pytest.mark.parametrize(
    "fault, sign",
    [
        ("right_wheel_stuck", (-1, 1)),
        ("left_wheel_stuck", (1, -1)),
        ("both_wheels_stuck", (-1, -1)),
        ("right_wheel_slip", (-1, 1)),
        ("left_wheel_slip", (1, -1)),
    ],
)
def test_auto_probe_reverses_the_affected_wheels_and_confirms_a_real_fault(fault, sign):
    """The random commands change every step; the probed wheels are held at the opposite of the
    last command before the probe for the whole window."""
    det = detector(1, probe="auto")
    plant = SynthPlant([fault], [10], seed=7)
    seen, before = [], []
    reversed_ = np.array(sign) < 0

    def check(k, det, u_cmd, u):
        if det.probe[0] != "running":
            np.testing.assert_array_equal(u, u_cmd)
            before[:] = [u[0].copy()]
        else:
            held = -np.sign(before[0]) * np.maximum(np.abs(before[0]), 2.0)
            np.testing.assert_array_equal(u[0], np.where(reversed_, held, u_cmd[0]))
        seen.append(det.probe[0])

    states = closed_loop(det, plant, RandomCommands(1, seed=8), 120, on_step=check)
    running = [s[0] == "running" for s in states]
    assert sum(running) == BankParams().probe_steps  # one window, then confirmed
    assert states[-1] == ("confirmed",)
    assert det.isolated == (fault,) and det.detected[0] and not det.virtual_bumper[0]
    assert "running" in seen


def test_auto_probe_on_a_stuck_wheel_in_100_runs():
    n = 100
    det = detector(n, probe="auto")
    plant = SynthPlant(["right_wheel_stuck"] * n, np.random.default_rng(1).integers(10, 40, n), seed=9)
    closed_loop(det, plant, RandomCommands(n, seed=10), 150)
    outcomes = Counter(det.probe)
    print("auto probe, real right_wheel_stuck:", dict(outcomes), dict(Counter(det.isolated)))
    # a stuck wheel reversed is still stuck: never dismissed; confirmed and isolated at P_IS's rate
    assert outcomes["collision"] == 0 and not det.virtual_bumper.any()
    right = sum(p == "confirmed" and iso == "right_wheel_stuck" for p, iso in zip(det.probe, det.isolated))
    assert n - right <= binomial(n, P_WRONG).upper(ALPHA), (dict(outcomes), dict(Counter(det.isolated)))


def test_auto_probe_turns_a_wall_into_a_virtual_bumper():
    """The right wheel is blocked (lambda = 0) only while its command is positive."""
    det = detector(1, probe="auto")
    plant = SynthPlant(["right_wall"], [10], seed=11)
    commands = lambda: np.array([[6.0, 6.0]])  # noqa: E731 - driving into the wall
    first = None
    for k in range(80):
        u = det.command_override(commands())
        if det.probe[0] == "running":
            assert u[0, 0] == -6.0 and u[0, 1] == 6.0
        det.step(plant.step(u), u)
        if det.probe[0] == "collision":
            first = k
            break
    assert first is not None, "the probe never reported a collision"
    rep = det.report(0)
    assert rep["probe"] == "collision" and rep["virtual_bumper"] is True
    assert rep["detected"] is False and rep["isolated"] is None  # detection re-armed
    np.testing.assert_array_equal(det.command_override(np.array([[6.0, 6.0]])), [[6.0, 6.0]])
    # pushing on into the wall detects again and starts a new probe; the bumper holds until then
    for _ in range(40):
        u = det.command_override(commands())
        det.step(plant.step(u), u)
        if det.probe[0] == "running":
            break
        assert det.virtual_bumper[0]
    assert det.probe[0] == "running" and not det.virtual_bumper[0]


# Walls: no rate from the code. Reversing the blocked wheel frees it, and the probe ends
# "collision" once P(H0) climbs above p_recover; but a slow reversal (a few rad/s) shows a free
# wheel and a slipping one (H1) only about one sigma of the rate channel apart per step, and
# starting from the floor the 15-step window can end with H1 still above P_IS: the wall is then
# confirmed as a slip. The rates measured on 1,000 other runs (seeds 1000-1009, 100 robots each,
# commands PushRight(100, seed + 5000)): 989 first outcomes "collision", 9 "confirmed", 2 none.
WALL_COLLISION, WALL_CONFIRMED = 989 / 1000, 9 / 1000


def test_wall_collisions_in_100_runs():
    n = 100
    det = detector(n, probe="auto")
    plant = SynthPlant(["right_wall"] * n, [10] * n, seed=12)
    first = [None] * n

    def note(k, det, u_cmd, u):
        for i, s in enumerate(det.probe):
            if first[i] is None and s in ("collision", "confirmed"):
                first[i] = s

    closed_loop(det, plant, PushRight(n, seed=13), 100, on_step=note)
    outcomes = Counter(first)
    print("auto probe, right wheel against a wall: first outcomes", dict(outcomes))
    assert outcomes["collision"] >= binomial(n, WALL_COLLISION).lower(ALPHA), dict(outcomes)
    assert outcomes["confirmed"] <= binomial(n, WALL_CONFIRMED).upper(ALPHA), dict(outcomes)


# ---- probe="policy" ------------------------------------------------------------------------


def test_policy_mode_needs_a_request_to_isolate_a_stuck_wheel():
    det = detector(1, probe="policy")
    plant = SynthPlant(["right_wheel_stuck"], [10], seed=14)
    commands = RandomCommands(1, seed=15)
    closed_loop(det, plant, commands, 100)
    assert det.detected[0] and det.isolated == (None,) and det.probe == ("idle",)
    assert det.probabilities[0, 3] > 0.99
    # one request (repeated requests while it runs are ignored) confirms the fault
    states = closed_loop(det, plant, commands, 40, requests=lambda k, det: np.array([True]))
    running = [s[0] for s in states].count("running")
    assert running == BankParams().probe_steps
    assert det.probe == ("confirmed",) and det.isolated == ("right_wheel_stuck",)
    # after isolation, requests are ignored
    closed_loop(det, plant, commands, 5, requests=lambda k, det: np.array([True]))
    assert det.probe == ("confirmed",)


def test_policy_mode_isolates_encoder_faults_without_a_probe():
    det = detector(1, probe="policy")
    plant = SynthPlant(["left_encoder_zero"], [10], seed=16)
    states = closed_loop(det, plant, RandomCommands(1, seed=17), 60)
    assert det.isolated == ("left_encoder_zero",) and all(s == ("idle",) for s in states)


def test_policy_probe_before_detection_and_on_a_healthy_robot():
    det = detector(2, probe="policy")
    plant = SynthPlant(["right_wheel_stuck", "nominal"], [10, 10**9], seed=18)

    def requests(k, det):  # robot 0 right after the onset, before any detection; robot 1 at 3 s
        return np.array([k == 12, k == 30])

    states = closed_loop(det, plant, RandomCommands(2, seed=19), 80, requests=requests)
    assert states[12][0] == "running" and not any(s[0] == "running" for s in states[:12])
    assert det.report(0)["probe"] == "confirmed" and det.report(0)["isolated"] == "right_wheel_stuck"
    assert states[30][1] == "running"
    rep = det.report(1)  # nothing fault-like to explain: inconclusive, back to idle, no bumper
    assert rep["probe"] == "idle" and rep["virtual_bumper"] is False and rep["detected"] is False


def test_policy_probe_finds_a_wall():
    det = detector(1, probe="policy")
    plant = SynthPlant(["right_wall"], [10], seed=20)
    commands = lambda: np.array([[6.0, 6.0]])  # noqa: E731
    for _ in range(60):
        u = det.command_override(commands())
        det.step(plant.step(u), u, probe_request=np.array([bool(det.detected[0])]))
        if det.probe[0] == "collision":
            break
    assert det.probe == ("collision",) and det.virtual_bumper[0] and det.isolated == (None,)


@pytest.mark.parametrize("during", [(-6.0, 6.0), (0.0, 6.0), (-1.0, 6.0)], ids=["backwards", "stopped", "slow"])
def test_the_controller_cannot_undo_the_probe(during):
    """Against a wall, a controller that commands the probed wheel backwards (a sign flip would
    drive it into the wall again) or stops it still gets the reversal, and the collision found."""
    det = detector(1, probe="policy")
    plant = SynthPlant(["right_wall"], [10], seed=20)
    for _ in range(60):
        running = det.probe[0] == "running"
        u = det.command_override(np.array([during if running else (6.0, 6.0)]))
        if running:
            np.testing.assert_array_equal(u, [[-6.0, 6.0]])  # the opposite of the last command
        det.step(plant.step(u), u, probe_request=np.array([bool(det.detected[0])]))
        if det.probe[0] not in ("running", "idle"):
            break
    assert det.probe == ("collision",) and det.isolated == (None,)


@pytest.mark.parametrize("minimum", [2.0, 0.0])
def test_the_probe_speed_and_direction_for_slow_and_unused_wheels(minimum):
    """The last nonzero command sets the reversal (a stop just before the probe does not); a slow
    wheel is held at least ``probe_min_speed_rad_s`` fast, a never-commanded one backwards.

    Both wheels stuck, driven at (5, -5) for 2 s: both_wheels_stuck (H5) leads H1..H5, so a
    requested probe reverses both wheels; the last commands before it are (5, -0.5), then a stop."""
    det = detector(1, probe="policy", probe_min_speed_rad_s=minimum)
    plant = SynthPlant(["both_wheels_stuck"], [0], seed=21)
    for u in [[[5.0, -5.0]]] * 20 + [[[5.0, -0.5]], [[0.0, 0.0]]]:
        det.step(plant.step(np.array(u)), np.array(u))
    assert det.probabilities[0].argmax() == HYPOTHESES.index("both_wheels_stuck")
    det.step(plant.step(np.zeros((1, 2))), np.zeros((1, 2)), probe_request=np.array([True]))
    assert det.probe == ("running",)
    np.testing.assert_array_equal(det.command_override(np.array([[1.0, 9.0]])), [[-5.0, max(0.5, minimum)]])
    # a robot that never moved: the probe (of whichever of H1..H5 leads) holds its wheel(s) backwards
    fresh = detector(1, probe="policy", probe_min_speed_rad_s=minimum)
    plant = SynthPlant(["nominal"], [10**9], seed=22)
    fresh.step(plant.step(np.zeros((1, 2))), np.zeros((1, 2)), probe_request=np.array([True]))
    assert fresh.probe == ("running",)
    u = fresh.command_override(np.array([[1.0, 9.0]]))
    held = u[0] != [1.0, 9.0]
    assert held.any(), u  # every probe reverses at least one wheel
    np.testing.assert_array_equal(u[0][held], -minimum)


def test_requests_are_ignored_outside_policy_mode():
    for mode in ("off", "auto"):
        det = detector(1, probe=mode)
        plant = SynthPlant(["nominal"], [10**9], seed=21)
        states = closed_loop(det, plant, RandomCommands(1, seed=22), 30, requests=lambda k, det: np.array([True]))
        assert all(s == ("idle",) for s in states)


# ---- the report and bad input ----------------------------------------------------------------


def test_report_is_exact_and_fresh():
    det = detector(3)
    plant = SynthPlant(["left_wheel_stuck", "nominal", "nominal"], [5, 10**9, 10**9], seed=23)
    run_detector(det, plant, RandomCommands(3, seed=24), 40)
    rep = det.report(0)
    assert set(rep) == {
        "probabilities",
        "detected",
        "isolated",
        "probe",
        "virtual_bumper",
        "rate_channel",
        "withdrawn",
        "withdrawn_reason",
    }
    assert rep["rate_channel"] == "used" and rep["withdrawn"] is None and rep["withdrawn_reason"] is None
    assert isinstance(rep["probabilities"], list) and len(rep["probabilities"]) == 8
    assert all(type(v) is float for v in rep["probabilities"])
    assert abs(sum(rep["probabilities"]) - 1) < 1e-12
    assert type(rep["detected"]) is bool and type(rep["virtual_bumper"]) is bool
    assert rep["isolated"] == "left_wheel_stuck" and rep["probe"] == "idle"
    assert det.report(1)["isolated"] is None and det.report(1)["detected"] is False
    rep["probabilities"][0] = 99.0
    again = det.report(0)
    assert again["probabilities"][0] != 99.0 and again is not rep
    assert again["probabilities"] is not rep["probabilities"]


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"probe: expected one of off, auto, policy, got 'always'"):
        detector(3, probe="always")
    assert PROBE_MODES == ("off", "auto", "policy")
    with pytest.raises(ValueError, match=r"backend: expected one of numpy, filterpy, got 'jax'"):
        detector(3, backend="jax")
    with pytest.raises(ValueError, match=r"expected p_detect in \(0, 1\), got 2\.0"):
        detector(3, p_detect=2.0)
    with pytest.raises(ValueError, match=r"expected p_isolate in \(p_detect, 1\)"):
        detector(3, p_detect=0.5, p_isolate=0.5)
    with pytest.raises(ValueError, match=r"expected prob_floor in \(0, 1/8\)"):
        detector(3, prob_floor=-1.0)
    with pytest.raises(ValueError, match=r"residual: expected one of innovation, posterior"):
        detector(3, residual="smoothed")
    with pytest.raises(ValueError, match=r"probe_min_speed_rad_s: expected a value in \[0, measurement_clip\)"):
        detector(3, probe_min_speed_rad_s=-1.0)
    with pytest.raises(TypeError, match=r"probe_min_speed_rad_s: expected a real number, got bool"):
        detector(3, probe_min_speed_rad_s=True)
    det = detector(3, probe="policy")
    with pytest.raises(ValueError, match=r"i: expected a robot index in 0\.\.2, got 3"):
        det.report(3)
    with pytest.raises(TypeError, match=r"i: expected a robot index \(int\)"):
        det.report(True)
    with pytest.raises(ValueError, match=r"u_cmd: expected shape \(3, 2\)"):
        det.command_override(np.zeros(2))
    for unit in (0.0, -1.0, float("nan"), True, "10"):
        with pytest.raises(ValueError, match=r"unit_rad_s: expected a real number > 0"):
            det.command_override(np.zeros((3, 2)), unit)
    with pytest.raises(ValueError, match=r"probe_request: expected a bool array of shape \(3,\)"):
        det.step(np.zeros((3, 3)), np.zeros((3, 2)), probe_request=np.array([True]))
    with pytest.raises(TypeError, match=r"probe_request: expected a bool array, got dtype"):
        det.step(np.zeros((3, 3)), np.zeros((3, 2)), probe_request=np.array([1, 0, 1]))
    with pytest.raises(ValueError, match=r"y: expected shape \(3, 3\)"):
        det.step(np.zeros((3,)), np.zeros((3, 2)))


def test_drop_rate_withdraws_the_isolation_and_starts_again():
    """A right-wheel slip isolated on robot 0; its compass then found faulty (drop_rate): the isolation
    is withdrawn with its reason, the robot starts again from the prior, the rate no longer counts;
    robot 1, healthy and untouched, goes on. Bad input names what was expected."""
    det = detector(2)
    plant = SynthPlant(["right_wheel_slip", "nominal"], [5, 10**9], seed=3)
    run_detector(det, plant, RandomCommands(2, seed=4), 80)
    assert det.isolated[0] == "right_wheel_slip"
    before = det.report(1)
    det.drop_rate(np.array([True, False]))
    rep = det.report(0)
    assert rep["isolated"] is None and not rep["detected"] and rep["probe"] == "idle"
    assert rep["withdrawn"] == "right_wheel_slip" and rep["withdrawn_reason"] == "compass_faulty"
    assert rep["rate_channel"] == "dropped" and rep["probabilities"][0] == pytest.approx(1 - 7e-4)
    assert det.report(1) == before and det.report(1)["rate_channel"] == "used"
    det.drop_rate([0])  # again: nothing changes
    assert det.report(0) == rep
    run_detector(det, plant, RandomCommands(2, seed=5), 80)  # the slip goes on: it no longer shows
    assert det.isolated[0] is None and det.withdrawn_index.tolist() == [1, 0]
    with pytest.raises(ValueError, match="reason: expected one of compass_faulty, got 'bored'"):
        det.drop_rate([0], reason="bored")
    with pytest.raises(ValueError, match=r"rows: expected a bool mask of shape \(2,\)"):
        det.drop_rate(np.array([True]))
    det.reset()
    assert det.report(0)["rate_channel"] == "used" and det.report(0)["withdrawn"] is None
