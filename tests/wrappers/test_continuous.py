"""ContinuousFDI on the PettingZoo and Gymnasium envs: conformance, the info contract, campaigns."""

import collections

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

import coopfdi_env
from coopfdi_env.fdi.continuous import PROBE_WHEELS
from coopfdi_env.fdi.models import HYPOTHESES, BankParams
from coopfdi_env.runner.layer1 import bumper_run, layer1_run
from coopfdi_env.sim.faults import ACTUATOR_FAULTS
from coopfdi_env.wrappers import ContinuousFDI

from helpers.envs import rollout, same
from helpers.layer1 import wrapper_run
from helpers.stats import binomial

CONTINUOUS_KEYS = {
    "probabilities",
    "detected",
    "isolated",
    "probe",
    "virtual_bumper",
    "rate_channel",
    "withdrawn",
    "withdrawn_reason",
}
VARIANTS = [dict(probe="off"), dict(probe="auto", observe=True), dict(probe="policy", observe=True)]


@pytest.mark.parametrize("kw", VARIANTS)
def test_parallel_api_wrapped(kw):
    parallel_api_test(ContinuousFDI(coopfdi_env.parallel_env(), **kw), num_cycles=300)


@pytest.mark.parametrize("kw", VARIANTS)
def test_aec_api_wrapped_checks_bounds(kw):
    api_test(parallel_to_aec(ContinuousFDI(coopfdi_env.parallel_env(), **kw)), num_cycles=200)


@pytest.mark.parametrize("env_id", ["coopfdi_env/SingleRobot-v0", "coopfdi_env/CoopRobots-v0"])
@pytest.mark.parametrize("kw", VARIANTS)
def test_gym_checkers_wrapped(env_id, kw):
    env = ContinuousFDI(gym.make(env_id).unwrapped, **kw)
    check_env(env, skip_render_check=True)
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(env, warn=True)


@pytest.mark.parametrize("kw", VARIANTS)
def test_wrapped_determinism(kw):
    make = lambda: ContinuousFDI(coopfdi_env.parallel_env(max_cycles=200), **kw)  # noqa: E731
    a, b = rollout(make(), 4, 300), rollout(make(), 4, 300)
    assert same(a, b)


def test_info_contract_every_step():
    env = ContinuousFDI(coopfdi_env.parallel_env(), probe="auto")
    _, infos = env.reset(seed=1)
    for _ in range(50):
        for _a, info in infos.items():
            rep = info["fdi"]["continuous"]
            assert set(rep) == CONTINUOUS_KEYS
            assert len(rep["probabilities"]) == 8 and all(type(p) is float for p in rep["probabilities"])
            assert abs(sum(rep["probabilities"]) - 1) < 1e-9
            assert rep["probe"] in ("idle", "running", "collision", "confirmed")
            assert rep["isolated"] is None or rep["isolated"] in HYPOTHESES[1:]
            assert rep["rate_channel"] == "used" and rep["withdrawn"] is None  # no layer 2 here
            assert set(info["truth"]) == {"fault", "onset_s", "magnitude", "in_collision"}
        *_, infos = env.step({a: np.array([0.5, 0.3], np.float32) for a in env.agents})


def test_observe_spaces_bounded_and_appended():
    base = coopfdi_env.parallel_env()
    env = ContinuousFDI(base, probe="policy", observe=True)
    space = env.observation_space("robot_0")
    assert space.shape == (base.observation_space("robot_0").shape[0] + 12,)
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    assert env.action_space("robot_0").shape == (3,)
    obs, _ = env.reset(seed=0)
    assert np.allclose(obs["robot_0"][11:19].sum(), 1.0, atol=1e-5) and obs["robot_0"][19] == 1.0  # idle
    gym_env = ContinuousFDI(gym.make("coopfdi_env/CoopRobots-v0"), probe="policy", observe=True)
    assert gym_env.observation_space.shape == (3 * 23,) and gym_env.action_space.shape == (9,)


def test_wrapped_twice_is_refused():
    with pytest.raises(ValueError, match="already wrapped in the same FDI layer"):
        ContinuousFDI(ContinuousFDI(coopfdi_env.parallel_env()))


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        (dict(probe="sometimes"), ValueError, "probe: expected one of off, auto, policy"),
        (dict(backend="torch"), ValueError, "backend"),
        (dict(residual="raw"), ValueError, "residual"),
        (dict(observe="yes"), TypeError, "observe: expected a bool"),
        (dict(params={"p_detect": 0.1}), TypeError, "BankParams"),
    ],
)
def test_bad_wrapper_arguments(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        ContinuousFDI(coopfdi_env.parallel_env(), **kwargs)


def test_not_a_coopfdi_env():
    with pytest.raises(TypeError, match="expected a coopfdi env"):
        ContinuousFDI(gym.make("CartPole-v1"))


def test_bad_policy_action_leaves_env_usable():
    env = ContinuousFDI(coopfdi_env.parallel_env(), probe="policy")
    env.reset(seed=0)
    good = {a: np.zeros(3, np.float32) for a in env.agents}
    with pytest.raises(ValueError, match=r"expected shape \(3,\), got \(2,\)"):
        env.step({**good, "robot_0": np.zeros(2)})
    with pytest.raises(ValueError, match="unknown"):
        env.step({**good, "robot_9": np.zeros(3)})
    obs, *_ = env.step(good)
    assert set(obs) == set(env.possible_agents)


def test_filterpy_backend_gives_the_same_diagnoses():
    runs = {b: ContinuousFDI(coopfdi_env.parallel_env(plant="kinematic"), backend=b) for b in ("numpy", "filterpy")}
    faults = [{"agent": "robot_1", "fault": "left_wheel_stuck", "onset_s": 1.0}]
    out = {}
    for b, env in runs.items():
        env.reset(seed=2, options={"faults": faults})
        for _ in range(40):
            *_, infos = env.step({a: np.array([0.6, 0.2], np.float32) for a in env.agents})
        out[b] = infos
    for a in out["numpy"]:
        n, f = out["numpy"][a]["fdi"]["continuous"], out["filterpy"][a]["fdi"]["continuous"]
        assert np.allclose(n["probabilities"], f["probabilities"], atol=1e-9)
        assert n["isolated"] == f["isolated"]
    assert out["numpy"]["robot_1"]["fdi"]["continuous"]["isolated"] == "left_wheel_stuck"


def test_policy_probe_confirms_a_stuck_wheel():
    env = ContinuousFDI(coopfdi_env.parallel_env(plant="kinematic"), probe="policy")
    env.reset(seed=3, options={"faults": [{"agent": "robot_0", "fault": "right_wheel_stuck", "onset_s": 0.5}]})
    states = []
    for k in range(60):
        ask = 1.0 if k == 20 else -1.0
        *_, infos = env.step({a: np.array([0.6, 0.3, ask], np.float32) for a in env.agents})
        states.append(infos["robot_0"]["fdi"]["continuous"]["probe"])
        if k == 19:  # before the request: the slip/stuck hypothesis is not isolated
            assert infos["robot_0"]["fdi"]["continuous"]["isolated"] is None
    assert "running" in states
    assert infos["robot_0"]["fdi"]["continuous"]["isolated"] == "right_wheel_stuck"
    assert states[-1] == "confirmed"


def test_a_policy_cannot_undo_the_probe_in_the_env():
    """Whatever the policy commands during the window, the probed wheel(s) stay at the opposite
    of the last command before the probe; the other wheel follows the policy."""
    env = ContinuousFDI(coopfdi_env.parallel_env(plant="kinematic"), probe="policy")
    env.reset(seed=3)
    sim = env.unwrapped.sim
    before, during = np.array([0.6, 0.3]), np.array([-0.2, 0.8])  # a sign flip would send +2 right
    held_sets = []
    for k in range(30):
        running = env.layer.detector.probe[0] == "running"
        wheels = during if running else before
        env.step({a: np.array([*wheels, 1.0 if k == 5 else -1.0], np.float32) for a in env.agents})
        if running:
            sent = sim.commands_rad_s[0]
            held = np.isclose(sent, -10.0 * before, rtol=1e-6)
            np.testing.assert_allclose(sent[~held], 10.0 * during[~held], rtol=1e-6)
            held_sets.append(tuple(held))
    assert len(held_sets) == BankParams().probe_steps
    assert len(set(held_sets)) == 1 and any(held_sets[0])  # the same wheel(s) held all along


# ---- campaigns: counts against predicted rates (tests/helpers/stats.py) ----------------------
# Isolation: the bank isolates fault j only when P(H_j) > P_IS = 0.99, so a calibrated bank names a
# wrong fault at most 1 - P_IS = 1 % of the time; the campaigns check that rate, counting a run
# that ends without the right isolation (wrong or none) as a failure: per fault, the failures of
# 100 runs within the upper 1e-3 tail of Binomial(100, 0.01) (5), over the seven faults within
# that of Binomial(700, 0.01) (16). Eight assertions at 1e-3: a bank that meets the claim fails
# a campaign with probability below 1 %. (Measured on the published campaign,
# docs/reproduce/results.json, 1,000 runs per plant: 0.6 % on pymunk, 0 on the kinematic plant.)
# False alarms: the paper's none in 1,000 runs; the kinematic plant follows the bank's model.

ALPHA = 1e-3
P_WRONG = 1.0 - BankParams().p_isolate


def _campaign(plant, runs, residual="innovation"):
    confusion = collections.defaultdict(collections.Counter)
    false_alarms = 0
    for fault in ACTUATOR_FAULTS:
        for k in range(runs):
            r = layer1_run(10_000 + k, fault, plant=plant, residual=residual)
            confusion[fault][r.isolated] += 1
            false_alarms += r.false_alarm
    return confusion, false_alarms


def _assert_isolation_rate(confusion, runs):
    per_fault = binomial(runs, P_WRONG).upper(ALPHA)
    for fault in ACTUATOR_FAULTS:
        assert runs - confusion[fault][fault] <= per_fault, (fault, dict(confusion[fault]))
    failures = sum(runs - confusion[f][f] for f in ACTUATOR_FAULTS)
    assert failures <= binomial(len(ACTUATOR_FAULTS) * runs, P_WRONG).upper(ALPHA), {
        f: dict(c) for f, c in confusion.items()
    }


@pytest.mark.slow
def test_kinematic_campaign_isolates_each_fault():
    """Kinematic plant, paper_layer1 noise, probe off: 100 seeded runs per fault, the rates above."""
    confusion, false_alarms = _campaign("kinematic", 100)
    _assert_isolation_rate(confusion, 100)
    assert false_alarms == 0


@pytest.mark.slow
def test_kinematic_healthy_runs_raise_no_alarm():
    records = [layer1_run(20_000 + k, None, plant="kinematic") for k in range(200)]
    assert not any(r.false_alarm for r in records) and not any(r.isolated for r in records)


@pytest.mark.slow
def test_pymunk_campaign_isolates_each_fault():
    """The same campaign on the physics plant, the same rates (its confusions are the paper's own
    kind: a stuck wheel taken for a zeroed encoder, H3/H6, H4/H7), and no false alarm."""
    confusion, false_alarms = _campaign("pymunk", 100)
    _assert_isolation_rate(confusion, 100)
    assert false_alarms == 0


@pytest.mark.slow
def test_pymunk_healthy_runs_and_the_virtual_bumper():
    """200 healthy 30 s runs on the physics plant. With the probe off, a collision can look like a
    slipping or stuck wheel (a wheel turns, the body does not follow) and be isolated: every false
    alarm must be one of those, raised while the robot touches something (in the second before the
    detection), so one the probe can test. How often the wander policy collides, nothing predicts,
    so the test bounds the cause and not the count. With probe="auto" the virtual bumper dismisses
    every such alarm: no run ends with an isolation."""
    seeds = range(20_000, 20_200)
    alarmed = [(seed, r) for seed in seeds if (r := layer1_run(seed, None, plant="pymunk")).false_alarm or r.isolated]
    for seed, r in alarmed:
        run = wrapper_run(seed, None, "pymunk")  # the same run through the wrapper, with the truth
        assert run.isolated == r.isolated and run.detected_s is not None, seed
        assert HYPOTHESES.index(run.isolated) in PROBE_WHEELS, (seed, run.isolated)
        assert any(run.detected_s - 1.0 <= t <= run.detected_s for t in run.collision_s), (seed, run)
    auto = [layer1_run(seed, None, plant="pymunk", probe="auto") for seed in seeds]
    assert not any(r.isolated for r in auto)


@pytest.mark.slow
def test_virtual_bumper_dismisses_wall_collisions():
    """50 seeded wall scenarios, probe="auto": none confirmed as a fault (reversing the wheel frees
    the robot, so the fault-like behaviour cannot stay), and dismissed as collisions at the rate of
    the published campaign (docs/reproduce/results.json: 424 of 501 wall collisions, the others
    inconclusive or without a verdict in the 8 s), within its lower 1e-3 binomial tail."""
    records = [bumper_run(seed) for seed in range(50)]
    collisions = sum(r.outcome == "collision" and r.virtual_bumper for r in records)
    assert collisions >= binomial(50, 424 / 501).lower(ALPHA), collections.Counter(r.outcome for r in records)
    assert not any(r.outcome == "confirmed" for r in records)


@pytest.mark.parametrize("fault", ["right_wheel_stuck", "left_wheel_stuck", "both_wheels_stuck"])
def test_virtual_bumper_confirms_a_real_stuck_wheel(fault):
    """A real stuck wheel is never dismissed as a collision (reversing it changes nothing), and the
    probe confirms it, as the right fault, at the published campaign's rate (496 of 499 real stuck
    wheels, the others inconclusive): 5 seeds, within the lower 1e-3 binomial tail."""
    records = [bumper_run(seed, fault) for seed in range(5)]
    assert not any(r.outcome == "collision" or r.virtual_bumper for r in records), records
    confirmed = sum(r.outcome == "confirmed" and r.isolated == fault for r in records)
    assert confirmed >= binomial(5, 496 / 499).lower(ALPHA), records


def test_custom_thresholds_change_decisions():
    """A stricter P_IS delays isolation: the parameters reach the detector."""
    loose = layer1_run(3, "right_wheel_slip", params=BankParams(p_isolate=0.9))
    strict = layer1_run(3, "right_wheel_slip", params=BankParams(p_isolate=0.9992))
    assert loose.isolation_s is not None
    assert strict.isolation_s is None or strict.isolation_s > loose.isolation_s
