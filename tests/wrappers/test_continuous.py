"""ContinuousFDI on the PettingZoo and Gymnasium envs: conformance, the info contract, campaigns."""

import collections

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

import coopfdi_env
from coopfdi_env.fdi.models import HYPOTHESES, BankParams
from coopfdi_env.runner.layer1 import bumper_run, layer1_run
from coopfdi_env.sim.faults import ACTUATOR_FAULTS
from coopfdi_env.wrappers import ContinuousFDI

from helpers.envs import rollout, same

CONTINUOUS_KEYS = {"probabilities", "detected", "isolated", "probe", "virtual_bumper"}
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
    assert np.allclose(obs["robot_0"][9:17].sum(), 1.0, atol=1e-5) and obs["robot_0"][17] == 1.0  # idle
    gym_env = ContinuousFDI(gym.make("coopfdi_env/CoopRobots-v0"), probe="policy", observe=True)
    assert gym_env.observation_space.shape == (3 * 21,) and gym_env.action_space.shape == (9,)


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


def _campaign(plant, runs, residual="innovation"):
    confusion = collections.defaultdict(collections.Counter)
    false_alarms = 0
    for fault in ACTUATOR_FAULTS:
        for k in range(runs):
            r = layer1_run(10_000 + k, fault, plant=plant, residual=residual)
            confusion[fault][r.isolated] += 1
            false_alarms += r.false_alarm
    return confusion, false_alarms


def _healthy(plant, runs):
    records = [layer1_run(20_000 + k, None, plant=plant) for k in range(runs)]
    return sum(r.false_alarm for r in records), sum(r.isolated is not None for r in records)


@pytest.mark.slow
def test_kinematic_campaign_isolates_each_fault():
    """Kinematic plant, paper_layer1 noise, probe off: >= 95 % of 100 seeded runs per fault."""
    confusion, false_alarms = _campaign("kinematic", 100)
    for fault in ACTUATOR_FAULTS:
        assert confusion[fault][fault] >= 95, (fault, dict(confusion[fault]))
    assert false_alarms == 0


@pytest.mark.slow
def test_kinematic_healthy_runs_raise_no_alarm():
    false_alarms, isolations = _healthy("kinematic", 200)
    assert false_alarms == 0 and isolations == 0


@pytest.mark.slow
def test_pymunk_campaign_accuracy_as_measured():
    """The same campaign on the physics plant, asserted at the level measured when it was written:
    697 of 700 correct (right_wheel_stuck -> right_encoder_zero once, left_wheel_stuck ->
    left_encoder_zero twice: the paper's own H3/H6, H4/H7 confusion) and no false alarm."""
    confusion, false_alarms = _campaign("pymunk", 100)
    correct = sum(confusion[f][f] for f in ACTUATOR_FAULTS)
    assert correct >= 697, {f: dict(c) for f, c in confusion.items()}
    for fault in (
        "right_wheel_slip",
        "left_wheel_slip",
        "both_wheels_stuck",
        "right_encoder_zero",
        "left_encoder_zero",
    ):
        assert confusion[fault][fault] == 100, (fault, dict(confusion[fault]))
    assert false_alarms == 0


@pytest.mark.slow
def test_pymunk_healthy_runs_and_the_virtual_bumper():
    """200 healthy 30 s runs on the physics plant, measured: one false alarm (seed 20001, a
    collision taken for a right-wheel slip) with the probe off; with probe="auto" the virtual
    bumper dismisses it and no run ends with an isolation."""
    false_alarms, isolations = _healthy("pymunk", 200)
    assert false_alarms <= 1 and isolations <= 1
    auto = [layer1_run(20_000 + k, None, plant="pymunk", probe="auto") for k in range(200)]
    assert not any(r.isolated for r in auto)


@pytest.mark.slow
def test_virtual_bumper_dismisses_wall_collisions():
    """>= 90 % of 50 seeded wall scenarios end in 'collision' with virtual_bumper, none 'confirmed'."""
    records = [bumper_run(seed) for seed in range(50)]
    collisions = sum(r.outcome == "collision" and r.virtual_bumper for r in records)
    assert collisions >= 45, collections.Counter(r.outcome for r in records)
    assert not any(r.outcome == "confirmed" for r in records)


@pytest.mark.parametrize("fault", ["right_wheel_stuck", "left_wheel_stuck", "both_wheels_stuck"])
def test_virtual_bumper_confirms_a_real_stuck_wheel(fault):
    for seed in range(5):
        r = bumper_run(seed, fault)
        assert r.outcome == "confirmed" and r.isolated == fault and not r.virtual_bumper


def test_custom_thresholds_change_decisions():
    """A stricter P_IS delays isolation: the parameters reach the detector."""
    loose = layer1_run(3, "right_wheel_slip", params=BankParams(p_isolate=0.9))
    strict = layer1_run(3, "right_wheel_slip", params=BankParams(p_isolate=0.9992))
    assert loose.isolation_s is not None
    assert strict.isolation_s is None or strict.isolation_s > loose.isolation_s
