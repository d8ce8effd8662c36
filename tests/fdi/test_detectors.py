"""The layer-1 detector plugins: the interface, the bank adapter, the CUSUM detector, loading."""

import collections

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
from coopfdi_env.sim.envs import SingleRobotEnv
from coopfdi_env.sim.faults import ACTUATOR_FAULTS
from coopfdi_env.wrappers import ContinuousFDI

from helpers.detectors import NeverAlarms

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


def _wrapper_run(seed, fault, plant):
    """layer1_run as it was written on the ContinuousFDI wrapper (before the plugin interface)."""
    from coopfdi_env.control.wander import WanderPolicy

    rng = np.random.default_rng([seed, 1])
    env = ContinuousFDI(SingleRobotEnv(plant=plant, noise="paper_layer1"), probe="off")
    onset = None if fault is None else float(np.round(rng.uniform(1.0, 6.0), 1))
    faults = [] if fault is None else [{"agent": "robot_0", "fault": fault, "onset_s": onset}]
    steps = 300 if fault is None else int(round((onset + 6.0) / 0.1))
    obs, _ = env.reset(seed=seed, options={"faults": faults})
    policy = WanderPolicy(n_agents=1, seed=seed)
    detected_at = isolated_at = None
    for k in range(1, steps + 1):
        obs, _, _, _, info = env.step(policy.act(0, obs[:5]))
        rep = info["robot_0"]["fdi"]["continuous"]
        if rep["detected"] and detected_at is None:
            detected_at = round(k * 0.1, 6)
        if rep["isolated"] is not None and isolated_at is None:
            isolated_at = round(k * 0.1, 6)
    return rep["isolated"], detected_at, isolated_at


@pytest.mark.parametrize("plant", ["kinematic", "pymunk"])
def test_bank_adapter_gives_the_wrappers_decisions(plant):
    """The campaign drives the env and the bank directly (and stops once the diagnosis latched);
    the records are those of the ContinuousFDI wrapper run to the end."""
    for k, fault in enumerate((None, *ACTUATOR_FAULTS)):
        rec = layer1_run(500 + k, fault, plant=plant)
        isolated, det_at, iso_at = _wrapper_run(500 + k, fault, plant)
        assert rec.isolated == isolated
        if fault is not None:
            assert rec.detection_s == pytest.approx(det_at - rec.onset_s)
            assert rec.isolation_s == pytest.approx(iso_at - rec.onset_s)
        else:
            assert det_at is None and not rec.false_alarm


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


def test_cusum_on_the_kinematic_plant():
    """Measured when written (10 seeded runs per fault, 40 healthy 30 s runs): no false alarm;
    every stuck-wheel and encoder fault detected and isolated right; 7 and 8 of 10 slips
    detected (a slip at low wheel speed moves the innovation too little for drift 2), and every
    detected slip isolated right: 65 of 70."""
    sim = layer1_env("kinematic").sim
    det = CusumDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise)
    detected = collections.Counter()
    correct = collections.Counter()
    false_alarms = 0
    for fault in ACTUATOR_FAULTS:
        for k in range(10):
            o = layer1_rollout(30_000 + k, fault, {"c": det}).outcomes["c"]
            detected[fault] += o.detection_s is not None
            correct[fault] += o.isolated == fault
            false_alarms += o.false_alarm
    for k in range(40):
        o = layer1_rollout(31_000 + k, None, {"c": det}).outcomes["c"]
        false_alarms += o.false_alarm
        assert o.isolated is None
    assert false_alarms == 0
    for fault in ACTUATOR_FAULTS[2:]:
        assert detected[fault] == correct[fault] == 10, (fault, dict(detected), dict(correct))
    assert detected["right_wheel_slip"] + detected["left_wheel_slip"] >= 14, dict(detected)
    assert sum(correct.values()) >= 64, dict(correct)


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
    det = make_detector("bank", robot=ROBOT, dt_s=0.1, noise=NOISE, params=BankParams(p_isolate=0.9))
    assert det.params.p_isolate == 0.9 and det.params.residual == "innovation"
    post = make_detector("bank_posterior", robot=ROBOT, dt_s=0.1, noise=NOISE, params=BankParams(p_isolate=0.9))
    assert post.params.p_isolate == 0.9 and post.params.residual == "posterior" and post.name == "bank_posterior"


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
