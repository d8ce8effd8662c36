"""The layer-1 detector plugins: the interface, the bank adapter, the CUSUM detector, loading."""

import collections
import math

import numpy as np
import pytest

from coopfdi_env.fdi.detectors import (
    BankDetector,
    BankPosteriorDetector,
    CusumDetector,
    CusumParams,
    Decision,
    check_decision,
    make_detector,
    resolve_detector,
)
from coopfdi_env.fdi.models import HYPOTHESES, BankParams
from coopfdi_env.runner.layer1 import layer1_env, layer1_rollout, layer1_run
from coopfdi_env.sim.config import RobotParams, noise_preset
from coopfdi_env.sim.faults import ACTUATOR_FAULTS

from helpers.detectors import NeverAlarms
from helpers.layer1 import wrapper_run
from helpers.stats import binomial

ROBOT, NOISE = RobotParams(), noise_preset("paper_layer1")


@pytest.mark.parametrize("cls", [BankDetector, BankPosteriorDetector, CusumDetector])
def test_interface(cls):
    det = cls(robot=ROBOT, dt_s=0.1, noise=NOISE, n_robots=3)
    assert isinstance(det.name, str) and det.latches is True
    det.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        u = rng.uniform(-6, 6, (3, 2))
        y = np.column_stack([0.1875 * (u[:, 0] - u[:, 1]), u]) + rng.normal(0, 0.3, (3, 3))
        dec = check_decision(det.update(y, u), 3, det.name)
        assert len(dec.detected) == len(dec.isolated) == 3
    if det.hypotheses is not None:
        assert det.hypotheses == HYPOTHESES and dec.probabilities.shape == (3, 8)
        assert np.allclose(dec.probabilities.sum(axis=1), 1.0)
    else:
        assert dec.probabilities is None
    with pytest.raises(ValueError, match=r"expected y \(n, 3\)|y: expected shape"):
        det.update(np.zeros((2, 3)), np.zeros((3, 2)))


@pytest.mark.parametrize("plant", ["kinematic", "pymunk"])
def test_bank_adapter_gives_the_wrappers_decisions(plant):
    """The campaign drives the env and the bank directly (and stops once the diagnosis latched);
    the records are those of the ContinuousFDI wrapper run to the end."""
    for k, fault in enumerate((None, *ACTUATOR_FAULTS)):
        rec = layer1_run(500 + k, fault, plant=plant)
        run = wrapper_run(500 + k, fault, plant)
        assert rec.isolated == run.isolated
        if fault is not None:
            assert rec.detection_s == pytest.approx(run.detected_s - rec.onset_s)
            assert rec.isolation_s == pytest.approx(run.isolated_s - rec.onset_s)
        else:
            assert run.detected_s is None and not rec.false_alarm


def test_several_detectors_see_the_same_rollout():
    sim = layer1_env("kinematic").sim
    bank = BankDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise)
    cusum = CusumDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise)
    both = layer1_rollout(7, "left_wheel_stuck", {"bank": bank, "cusum": cusum})
    alone = layer1_rollout(7, "left_wheel_stuck", {"cusum": cusum})
    assert both.outcomes["cusum"] == alone.outcomes["cusum"]
    assert layer1_rollout(7, "left_wheel_stuck", {"bank": bank}).outcomes["bank"] == both.outcomes["bank"]
    never = layer1_rollout(7, "left_wheel_stuck", {"never": NeverAlarms(robot=ROBOT, dt_s=0.1, noise=NOISE)})
    assert never.steps == never.planned_steps  # a detector that does not latch keeps the run to its end
    assert never.outcomes["never"].isolated is None and never.outcomes["never"].detection_s is None


def test_a_probing_detector_runs_alone():
    sim = layer1_env("pymunk").sim
    auto = BankDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise, probe="auto")
    other = CusumDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise)
    with pytest.raises(ValueError, match="bank override the commands .* must run alone"):
        layer1_rollout(1, "right_wheel_stuck", {"bank": auto, "cusum": other}, plant="pymunk")
    alone = layer1_rollout(1, "right_wheel_stuck", {"bank": auto}, plant="pymunk").outcomes["bank"]
    assert alone.probe == "confirmed" and alone.isolated == "right_wheel_stuck"


def test_user_detector_through_layer1_run():
    rec = layer1_run(3, "right_wheel_stuck", detector=NeverAlarms(robot=ROBOT, dt_s=0.1, noise=NOISE))
    assert rec.isolated is None and not rec.false_alarm and rec.probe == "idle"


# The CUSUM campaign's predictions. False alarms: from the detector's own model. A healthy
# robot's D is chi-square(3), so each step adds D - 3 - drift, a walk with mean -drift; by
# Lundberg's inequality one excursion from 0 reaches h with probability at most exp(-theta h),
# theta > 0 the root of E exp(theta (D - 3 - drift)) = (1 - 2 theta)^(-3/2) exp(-theta (3 + drift)) = 1,
# and an alarm needs one of the excursions that start at the healthy steps (at most one per step).
# Accuracy: no prediction from the code (the isolation by signatures is crude), so the published
# campaign's figures, docs/reproduce/results.json (`coopfdi reproduce`, 1,000 runs of the kinematic
# plant, seeds drawn apart from these): 756 of the 865 faulty runs isolated right, the slips
# detected in 191 of 232, every stuck wheel and zeroed encoder detected (611 of 611).
CUSUM_REFERENCE_RIGHT = 756 / 865
CUSUM_REFERENCE_SLIPS_DETECTED = 191 / 232
ALPHA = 1e-3


def _lundberg_theta(drift: float) -> float:
    """The root theta in (0, 1/2) of -1.5 log(1 - 2 theta) = theta (3 + drift), by bisection."""
    lo, hi = 1e-9, 0.5 - 1e-12
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if -1.5 * math.log1p(-2 * mid) < mid * (3 + drift) else (lo, mid)
    return lo


def test_cusum_on_the_kinematic_plant():
    """10 seeded runs per fault and 40 healthy 30 s runs, against the predictions above."""
    sim = layer1_env("kinematic").sim
    det = CusumDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise)
    detected = collections.Counter()
    correct = collections.Counter()
    false_alarms, healthy_steps = 0, 0
    for fault in ACTUATOR_FAULTS:
        for k in range(10):
            run = layer1_rollout(30_000 + k, fault, {"c": det})
            o = run.outcomes["c"]
            detected[fault] += o.detection_s is not None
            correct[fault] += o.isolated == fault
            false_alarms += o.false_alarm
            healthy_steps += round(run.onset_s / sim.dt_s)
    for k in range(40):
        run = layer1_rollout(31_000 + k, None, {"c": det})
        false_alarms += run.outcomes["c"].false_alarm
        healthy_steps += run.planned_steps
        assert run.outcomes["c"].isolated is None
    p = det.params
    p_false_alarm = min(1.0, healthy_steps * math.exp(-_lundberg_theta(p.drift) * p.threshold))
    assert p_false_alarm < 0.02  # 14,000 healthy steps at 1.2e-6 each
    assert false_alarms == 0  # wrong with probability < p_false_alarm
    for fault in ACTUATOR_FAULTS[2:]:  # the reference missed none of these
        assert detected[fault] == 10, (fault, dict(detected))
    slips = detected["right_wheel_slip"] + detected["left_wheel_slip"]
    assert slips >= binomial(20, CUSUM_REFERENCE_SLIPS_DETECTED).lower(ALPHA), dict(detected)
    assert sum(correct.values()) >= binomial(70, CUSUM_REFERENCE_RIGHT).lower(ALPHA), dict(correct)


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        (dict(drift=-1.0), ValueError, "CusumParams.drift: expected a value > 0"),
        (dict(threshold="high"), TypeError, "CusumParams.threshold: expected a finite real"),
        (dict(window_steps=0), ValueError, "window_steps: expected an int >= 1"),
        (dict(isolate_steps=20), ValueError, "isolate_steps: expected at most window_steps"),
        (dict(isolate="yes"), TypeError, "isolate: expected a bool"),
    ],
)
def test_bad_cusum_params(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        CusumParams(**kwargs)


@pytest.mark.parametrize("cls", [BankDetector, BankPosteriorDetector, CusumDetector])
@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        (dict(robot="robot"), TypeError, "robot: expected a RobotParams"),
        (dict(noise="paper_layer1"), TypeError, "noise: expected a NoiseParams"),
        (dict(dt_s=0.0), ValueError, "dt_s: expected a finite control interval > 0"),
        (dict(n_robots=0), ValueError, "n_robots: expected an int >= 1"),
        (dict(params={"p_detect": 0.1}), TypeError, "params: expected a"),
    ],
)
def test_bad_detector_arguments(cls, kwargs, exc, match):
    args = dict(robot=ROBOT, dt_s=0.1, noise=NOISE, n_robots=1) | kwargs
    with pytest.raises(exc, match=match):
        cls(**args)


def test_bank_params_reach_the_bank():
    """Down to the Kalman bank the adapter drives: its decision thresholds and its residual."""
    det = make_detector("bank", robot=ROBOT, dt_s=0.1, noise=NOISE, params=BankParams(p_isolate=0.9))
    post = make_detector("bank_posterior", robot=ROBOT, dt_s=0.1, noise=NOISE, params=BankParams(p_isolate=0.9))
    assert post.name == "bank_posterior"
    for d, residual in ((det, "innovation"), (post, "posterior")):
        assert d.detector.params.p_isolate == 0.9 and d.detector.bank.params.residual == residual
    # the residuals differ, so the same data gives different likelihoods
    rng = np.random.default_rng(0)
    for _ in range(5):
        y, u = rng.normal(size=(1, 3)), rng.uniform(-6, 6, (1, 2))
        det.update(y, u), post.update(y, u)
    assert not np.allclose(det.detector.bank.log_likelihoods, post.detector.bank.log_likelihoods)


@pytest.mark.parametrize(
    "spec,match",
    [
        ("kalman", "expected 'bank' or 'bank_posterior' or 'cusum' or 'module:Class', got 'kalman'"),
        ("", "expected 'bank' or 'bank_posterior' or 'cusum'"),
        ("no_such_module_xyz:Detector", "cannot import module 'no_such_module_xyz'"),
        ("coopfdi_env.fdi.detectors:Nope", "has no attribute 'Nope'"),
        ("coopfdi_env.fdi.detectors:Decision", "expected a class with reset\\(\\) and update"),
        ("coopfdi_env.fdi.detectors:check_decision", "expected a class"),
    ],
)
def test_resolve_detector_errors(spec, match):
    with pytest.raises(ValueError, match=match):
        resolve_detector(spec)


def test_resolve_detector():
    assert resolve_detector("cusum") is CusumDetector
    assert resolve_detector("coopfdi_env.fdi.detectors:BankDetector") is BankDetector
    assert resolve_detector("helpers.detectors:NeverAlarms").name == "never"


@pytest.mark.parametrize(
    "decision,match",
    [
        (Decision([True], ["wheel_fell_off"]), "isolated: expected None or one of right_wheel_slip"),
        (Decision([True, False], [None, None]), "expected detected and isolated of length 1"),
        (Decision([False], [None], None, ["spinning"]), "probe: expected one of idle"),
        ("detected", "expected a Decision"),
    ],
)
def test_check_decision(decision, match):
    with pytest.raises((ValueError, TypeError), match=match):
        check_decision(decision, 1, "det")
