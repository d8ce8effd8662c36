"""CooperativeFDI on the PettingZoo and Gymnasium envs: conformance, the info contract, campaigns.

The campaigns run ``coopfdi_env.runner.layer2.layer2_run``: three robots brought together in pairs
inside one episode of the real env (teleported into meeting poses, paper section 4.2's "the
robots are close together whenever a sensor check is made"), every reading from the robots'
own sensors through the wrapper.
"""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec
from pettingzoo.utils.wrappers import BaseParallelWrapper

import coopfdi_env
from coopfdi_env.control.meeting import MeetingPolicy
from coopfdi_env.fdi.cooperative import SENSORS, STATUSES, CoopParams
from coopfdi_env.runner.layer2 import layer2_run
from coopfdi_env.sim.config import ArenaParams
from coopfdi_env.sim.faults import SENSOR_FAULTS
from coopfdi_env.sim.world import meeting_poses
from coopfdi_env.wrappers import ContinuousFDI, CooperativeFDI, find_diagnoser

from helpers.envs import rollout, same
from helpers.stats import binomial, convolve

SENSOR_KEYS = {"status", "kind", "magnitude", "magnitude_max"}
TRUTH_KEYS = {"fault", "onset_s", "magnitude", "in_collision"}
VARIANTS = [dict(), dict(observe=True), dict(sample_count="paper", observe=True), dict(sample_count=4)]
N_FEATURES = 2 * len(STATUSES) + 3 * 2  # status one-hots, then per peer: in view, bearing, distance


def _check_report(rep: dict) -> None:
    assert set(rep) == {"sonar", "compass"}
    for sensor in ("sonar", "compass"):
        r = rep[sensor]
        assert set(r) == SENSOR_KEYS
        assert r["status"] in STATUSES and type(r["status"]) is str
        assert r["kind"] in (None, "offset", "stuck")
        for key in ("magnitude", "magnitude_max"):
            assert r[key] is None or type(r[key]) is float


# ------------------------------------------------------------------------------------------
# Conformance
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kw", VARIANTS)
def test_parallel_api_wrapped(kw):
    parallel_api_test(CooperativeFDI(coopfdi_env.parallel_env(), **kw), num_cycles=300)


@pytest.mark.parametrize("kw", [dict(observe=True), dict(observe=True, sample_count="paper")])
def test_aec_api_wrapped_checks_bounds(kw):
    api_test(parallel_to_aec(CooperativeFDI(coopfdi_env.parallel_env(), **kw)), num_cycles=300)


@pytest.mark.parametrize("kw", [dict(), dict(observe=True)])
def test_gym_checkers_wrapped(kw):
    env = CooperativeFDI(gym.make("coopfdi_env/CoopRobots-v0").unwrapped, **kw)
    check_env(env, skip_render_check=True)
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3_checker.check_env(env, warn=True)


def test_gym_make_stack_and_spaces():
    env = CooperativeFDI(gym.make("coopfdi_env/CoopRobots-v0"), observe=True)
    assert env.observation_space.shape == (3 * (11 + N_FEATURES),) and env.action_space.shape == (6,)
    assert np.isfinite(env.observation_space.low).all() and np.isfinite(env.observation_space.high).all()
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for a in ("robot_0", "robot_1", "robot_2"):
        _check_report(info[a]["fdi"]["cooperative"])
    obs, *_, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(obs)
    # the constructor arguments are recorded for Gymnasium's wrapper stack: gym.make(spec) rebuilds it
    assert env.spec.additional_wrappers[-1].kwargs == {
        "sample_count": None,
        "observe": True,
        "params": None,
        "meeting": "close",
    }
    rebuilt = gym.make(env.spec)
    assert type(rebuilt) is type(env) and rebuilt.observation_space == env.observation_space
    assert np.array_equal(rebuilt.reset(seed=3)[0], env.reset(seed=3)[0])


def test_observe_features_follow_a_meeting():
    base = coopfdi_env.parallel_env(noise="paper_layer2")
    env = CooperativeFDI(base, observe=True)
    space = env.observation_space("robot_0")
    assert space.shape == (11 + N_FEATURES,) and space is env.observation_space("robot_0")
    obs, _ = env.reset(seed=5, options={"faults": []})
    unknown = np.array([1, 0, 0, 0] * 2, np.float32)
    assert all(np.array_equal(o[11:19], unknown) for o in obs.values())
    sim = env.unwrapped.sim
    env.unwrapped.sim.teleport(
        meeting_poses(np.random.default_rng(0), (0, 1), 0.2, sim.arena, sim.robot, layout=sim.layout)
    )
    rest = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(find_diagnoser(env).n_readings):
        obs, *_ = env.step(rest)
        assert all(space.contains(o) for o in obs.values())
    ok = np.array([0, 1, 0, 0] * 2, np.float32)
    assert np.array_equal(obs["robot_0"][11:19], ok) and np.array_equal(obs["robot_1"][11:19], ok)
    assert np.array_equal(obs["robot_2"][11:19], unknown)
    # robot_0's peer 0 is robot_1: in view, nearly dead ahead, and ranged by the sonar at ~0.2 m
    in_view, bearing, distance = obs["robot_0"][19:22]
    assert in_view == 1.0 and abs(bearing) <= 1.1 and distance == pytest.approx(0.2, abs=0.1)
    assert obs["robot_0"][24] == sim.robot.sonar_range_m  # robot_2 is not ahead: the sonar's range


def test_wrapped_determinism_random_actions():
    make = lambda: CooperativeFDI(coopfdi_env.parallel_env(max_cycles=150), observe=True)  # noqa: E731
    a, b = rollout(make(), 4, 300), rollout(make(), 4, 300)
    assert same(a, b)
    assert not same(a, rollout(make(), 5, 300))


def _policy_rollout(seed: int, steps: int):
    env = CooperativeFDI(coopfdi_env.parallel_env(noise="paper_layer2", arena=ArenaParams(n_obstacles=0)), observe=True)
    diag = find_diagnoser(env)
    policy = MeetingPolicy(seed=seed, done=lambda i, j: any(set(m.robots) == {i, j} for m in diag.last_meetings))
    faults = [{"agent": "robot_1", "fault": "compass_offset", "onset_s": 0.0, "magnitude": 2.0}]
    obs, infos = env.reset(seed=seed, options={"faults": faults})
    trace = [(obs, infos)]
    for _ in range(steps):
        out = env.step(policy(obs))
        obs = out[0]
        trace.append(out)
    return trace, len(diag.meetings)


def test_wrapped_determinism_through_meetings():
    """The same seeds with meetings (and status changes) in them: identical to the bit."""
    (a, meetings), (b, _) = _policy_rollout(3, 400), _policy_rollout(3, 400)
    assert meetings >= 2
    assert same(a, b)
    assert a[-1][-1]["robot_1"]["fdi"]["cooperative"] != {  # the statuses did move
        "sonar": {"status": "unknown", "kind": None, "magnitude": None, "magnitude_max": None},
        "compass": {"status": "unknown", "kind": None, "magnitude": None, "magnitude_max": None},
    }


def test_layer2_run_is_a_pure_function():
    for fault in (None, "sonar_stuck", "compass_offset"):
        assert layer2_run(7, fault) == layer2_run(7, fault)
    assert layer2_run(7, "sonar_stuck") != layer2_run(8, "sonar_stuck")


def test_info_contract_every_step():
    env = CooperativeFDI(coopfdi_env.parallel_env(noise="paper_layer2"))
    _, infos = env.reset(
        seed=1, options={"faults": [{"agent": "robot_2", "fault": "sonar_offset", "onset_s": 0.0, "magnitude": 0.3}]}
    )
    sim, rng = env.unwrapped.sim, np.random.default_rng(1)
    rest = {a: np.zeros(2, np.float32) for a in env.agents}
    for _k, pair in enumerate([(0, 1), (1, 2), (0, 2)] * 2):
        env.unwrapped.sim.teleport(meeting_poses(rng, pair, 0.2, sim.arena, sim.robot, layout=sim.layout))
        for _ in range(6):
            for _a, info in infos.items():
                assert set(info) == {"truth", "fdi"} and set(info["fdi"]) == {"cooperative"}
                assert set(info["truth"]) == TRUTH_KEYS
                _check_report(info["fdi"]["cooperative"])
            *_, infos = env.step(rest)
    assert infos["robot_2"]["fdi"]["cooperative"]["sonar"]["status"] == "faulty"
    # fresh objects every step (Gymnasium's checker rejects reused ones)
    *_, again = env.step(rest)
    assert again["robot_2"]["fdi"]["cooperative"] is not infos["robot_2"]["fdi"]["cooperative"]


# ------------------------------------------------------------------------------------------
# Composition with ContinuousFDI
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("probe", ["off", "auto"])
@pytest.mark.parametrize("order", ["cooperative_inside", "continuous_inside"])
def test_composes_with_continuous_fdi(order, probe):
    base = coopfdi_env.parallel_env()
    inner_dim = base.observation_space("robot_0").shape[0]
    if order == "cooperative_inside":
        env = ContinuousFDI(CooperativeFDI(base, observe=True), probe=probe, observe=True)
    else:
        env = CooperativeFDI(ContinuousFDI(base, probe=probe, observe=True), observe=True)
    continuous_dim = 12  # 8 probabilities, 4 probe states
    space = env.observation_space("robot_0")
    assert space.shape == (inner_dim + continuous_dim + N_FEATURES,)
    assert env.action_space("robot_0").shape == (2,)
    obs, infos = env.reset(seed=2)
    for _ in range(30):
        for a in env.agents:
            assert set(infos[a]["fdi"]) == {"continuous", "cooperative"}
            _check_report(infos[a]["fdi"]["cooperative"])
            assert space.contains(obs[a])
        obs, _, _, _, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
    # the raw readings lead, then the features in wrapping order (inner first)
    coop = (
        slice(inner_dim, inner_dim + N_FEATURES)
        if order == "cooperative_inside"
        else slice(inner_dim + continuous_dim, None)
    )
    assert np.allclose(obs["robot_0"][coop][:8].reshape(2, 4).sum(axis=1), 1.0)
    parallel_api_test(env, num_cycles=100)


class _Passthrough(BaseParallelWrapper):
    """A foreign PettingZoo wrapper: the adapters above it must use its dict API."""

    def step(self, actions):
        self.calls += 1
        return super().step(actions)


@pytest.mark.parametrize("probe", ["auto", "policy"])
def test_a_foreign_wrapper_between_the_layers_gets_dicts_and_changes_nothing(probe):
    """The adapters pass validated rows straight into a coopfdi env or adapter below them, and the
    dict of actions into anything else: the episode is the same either way, bit for bit."""
    direct = CooperativeFDI(ContinuousFDI(coopfdi_env.parallel_env(), probe=probe, observe=True), observe=True)
    inner = _Passthrough(coopfdi_env.parallel_env())
    middle = _Passthrough(ContinuousFDI(inner, probe=probe, observe=True))
    inner.calls = middle.calls = 0
    through = CooperativeFDI(middle, observe=True)
    assert same(rollout(direct, 4, 650), rollout(through, 4, 650))
    assert inner.calls == middle.calls == 650


def test_composes_on_gym_in_both_orders():
    for make in (
        lambda: ContinuousFDI(CooperativeFDI(gym.make("coopfdi_env/CoopRobots-v0"), observe=True), observe=True),
        lambda: CooperativeFDI(ContinuousFDI(gym.make("coopfdi_env/CoopRobots-v0"), observe=True), observe=True),
    ):
        env = make()
        assert env.observation_space.shape == (3 * (11 + 12 + N_FEATURES),)
        obs, info = env.reset(seed=0)
        obs, *_, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert set(info["robot_1"]["fdi"]) == {"continuous", "cooperative"}


def test_policy_probe_outside_cooperative_fdi():
    env = ContinuousFDI(CooperativeFDI(coopfdi_env.parallel_env()), probe="policy")
    assert env.action_space("robot_0").shape == (3,)
    env.reset(seed=0)
    *_, infos = env.step({a: np.array([0.3, 0.3, -1.0], np.float32) for a in env.agents})
    assert set(infos["robot_0"]["fdi"]) == {"continuous", "cooperative"}


def test_cooperative_outside_a_policy_probe():
    """An outer layer without action components passes the inner layer's through."""
    env = CooperativeFDI(ContinuousFDI(coopfdi_env.parallel_env(plant="kinematic"), probe="policy"))
    assert env.action_space("robot_0").shape == (3,)
    env.reset(seed=0, options={"faults": [{"agent": "robot_0", "fault": "right_wheel_stuck", "onset_s": 0.5}]})
    for k in range(60):
        ask = 1.0 if k == 20 else -1.0
        *_, infos = env.step({a: np.array([0.6, 0.3, ask], np.float32) for a in env.agents})
    assert infos["robot_0"]["fdi"]["continuous"]["isolated"] == "right_wheel_stuck"  # the request got through
    gym_env = CooperativeFDI(ContinuousFDI(gym.make("coopfdi_env/CoopRobots-v0"), probe="policy"))
    assert gym_env.action_space.shape == (9,)
    gym_env.reset(seed=0)
    gym_env.step(np.zeros(9, np.float32))


def test_wrapped_twice_is_refused():
    with pytest.raises(ValueError, match="already wrapped in the same FDI layer"):
        CooperativeFDI(CooperativeFDI(coopfdi_env.parallel_env()))


# ------------------------------------------------------------------------------------------
# Bad input
# ------------------------------------------------------------------------------------------


def test_single_robot_env_is_refused():
    with pytest.raises(ValueError, match="CooperativeFDI needs a team of at least 2 robots, got an env with 1"):
        CooperativeFDI(gym.make("coopfdi_env/SingleRobot-v0"))
    with pytest.raises(ValueError, match="at least 2 robots"):
        CooperativeFDI(coopfdi_env.parallel_env(n_robots=1))


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        (dict(sample_count="eq15"), ValueError, r"sample_count: expected 'eq14', 'paper' or an int >= 1, got 'eq15'"),
        (dict(sample_count=0), ValueError, r"sample_count: expected .* got 0"),
        (dict(sample_count=2.5), TypeError, r"sample_count: expected .* got 2.5"),
        (dict(params={"p_n": 0.99}), TypeError, "params: expected a CoopParams, got dict"),
        (dict(params=CoopParams), TypeError, "params: expected a CoopParams"),
        (dict(observe="yes"), TypeError, "observe: expected a bool, got 'yes'"),
        (dict(observe=1), TypeError, "observe: expected a bool, got 1"),
    ],
)
@pytest.mark.parametrize("api", ["parallel", "gym"])
def test_bad_wrapper_arguments(api, kwargs, exc, match):
    env = coopfdi_env.parallel_env() if api == "parallel" else gym.make("coopfdi_env/CoopRobots-v0")
    with pytest.raises(exc, match=match):
        CooperativeFDI(env, **kwargs)


def test_params_reach_the_diagnoser_and_sample_count_overrides():
    env = CooperativeFDI(
        coopfdi_env.parallel_env(noise="paper_layer2"),
        sample_count="paper",
        params=CoopParams(threshold_sonar_m=0.08, sample_count=9),
    )
    diag = find_diagnoser(env)
    assert diag.params.threshold_sonar_m == 0.08 and diag.params.sample_count == "paper"
    assert (diag.n_sonar, diag.n_compass) == (1, 2)  # one sensor's sigma; D_THs = 8 cm needs one reading


def test_not_a_coopfdi_env():
    with pytest.raises(TypeError, match="expected a coopfdi env"):
        CooperativeFDI(gym.make("CartPole-v1"))


def test_layer2_run_bad_arguments():
    with pytest.raises(ValueError, match="fault: expected None or one of sonar_offset"):
        layer2_run(0, "right_wheel_stuck")
    with pytest.raises(ValueError, match="rounds: expected an int >= 1, got 0"):
        layer2_run(0, None, rounds=0)
    with pytest.raises(ValueError, match="robot_index: expected None or a robot index"):
        layer2_run(0, "sonar_stuck", robot_index=3)
    with pytest.raises(ValueError, match="sample_count"):
        layer2_run(0, None, sample_count="eq16")


# ------------------------------------------------------------------------------------------
# Env-level campaigns (layer2_run)
# ------------------------------------------------------------------------------------------


# The campaigns' bounds (tests/helpers/stats.py), each at a stated error probability ALPHA:
# * healthy tests: a healthy meeting makes one sonar and one compass test, which fail with the
#   diagnoser's predicted rates ``false_alarm_sonar`` and ``false_alarm_compass`` (eq. 16 with the
#   test's n, sigma_d of eq. 14; 7.7e-5 and 5.2e-5 with eq. 14's counts), so the failures of m
#   meetings are Binomial(m, p_sonar) + Binomial(m, p_compass);
# * a sequence of healthy robots can end with a status other than ok only through a failed test;
# * sequences with a fault: no prediction from the code, so the published campaign's rates,
#   docs/reproduce/results.json (`coopfdi reproduce`, eq. 14's counts, seeds drawn apart from
#   these): 2 of its 788 faulty sequences not diagnosed right, 1 false alarm in 1,000 sequences;
# * an offset identified from m >= 2 tests is their mean, of std at most sigma_t / sqrt(2): within
#   D_P sigma_t / sqrt(2) of the truth with probability P_n (the diagnoser's own P_n, 0.9999).
ALPHA = 1e-3
REFERENCE_WRONG = 2 / 788
REFERENCE_FALSE_ALARM = 1 / 1000


def _campaign(fault, runs, **kw):
    return [layer2_run(30_000 + k, fault, **kw) for k in range(runs)]


def _diagnoser(sample_count="eq14"):
    return find_diagnoser(CooperativeFDI(coopfdi_env.parallel_env(noise="paper_layer2"), sample_count=sample_count))


def _predicted_failures(meetings, sample_count="eq14"):
    """The count of failed healthy tests in ``meetings`` healthy meetings, as the diagnoser predicts it."""
    d = _diagnoser(sample_count)
    return convolve(binomial(meetings, d.false_alarm_sonar), binomial(meetings, d.false_alarm_compass))


@pytest.mark.slow
@pytest.mark.parametrize("fault", SENSOR_FAULTS)
def test_each_fault_is_isolated_and_identified_in_the_env(fault):
    """200 seeded sequences per fault, pymunk plant, paper_layer2 noise, eq. 14 counts, 3 rounds:
    diagnosed right and false alarms at the published rates, offsets' sizes within eq. 17's bound."""
    records = _campaign(fault, 200)
    assert all(r.meetings == 9 and r.steps == 45 for r in records)
    correct = sum(r.correct for r in records)
    assert 200 - correct <= binomial(200, REFERENCE_WRONG).upper(ALPHA), [
        (r.seed, r.reports) for r in records if not r.correct
    ][:3]
    assert sum(r.false_alarm for r in records) <= binomial(200, REFERENCE_FALSE_ALARM).upper(ALPHA)
    sensor = fault.split("_")[0]
    if fault.endswith("offset"):
        diag = _diagnoser()
        sigma_t = diag.sigma_test_sonar_m if sensor == "sonar" else diag.sigma_test_compass_deg
        bound = diag.d_p * sigma_t / math.sqrt(2)
        errors = [r.magnitude_error_percent / 100 * abs(r.magnitude) for r in records if r.correct]
        assert len(errors) == correct
        outside = sum(e > bound for e in errors)
        assert outside <= binomial(len(errors), 1 - diag.params.p_n).upper(ALPHA), (outside, max(errors), bound)
    else:
        assert all(r.reports[r.robot][sensor]["magnitude"] is None for r in records if r.correct)


@pytest.mark.slow
def test_kinematic_plant_campaign():
    """The same on the kinematic plant, 25 sequences per fault: layer 2 reads sensors at rest,
    so the plant changes nothing (test_runner's test_layer2_does_not_depend_on_the_plant)."""
    for fault in SENSOR_FAULTS:
        records = _campaign(fault, 25, plant="kinematic")
        assert 25 - sum(r.correct for r in records) <= binomial(25, REFERENCE_WRONG).upper(ALPHA), fault
        assert sum(r.false_alarm for r in records) <= binomial(25, REFERENCE_FALSE_ALARM).upper(ALPHA), fault


HEALTHY_SEEDS = range(20_000, 20_334)  # 334 healthy sequences of 9 meetings: 3,006 meetings


@pytest.fixture(scope="module")
def healthy_eq14():
    return [layer2_run(seed, None) for seed in HEALTHY_SEEDS]


@pytest.fixture(scope="module")
def healthy_paper():
    return [layer2_run(seed, None, sample_count="paper") for seed in HEALTHY_SEEDS]


def _check_healthy(records, sample_count):
    """The failed healthy tests within the prediction's upper tail; no sequence without one ends
    with a status other than ok; so at most one false-alarm sequence per failure."""
    meetings = sum(r.meetings for r in records)
    assert meetings == 3006 and sum(r.healthy_tests for r in records) == 2 * meetings
    failures = sum(r.healthy_test_failures for r in records)
    assert failures <= _predicted_failures(meetings, sample_count).upper(ALPHA), failures
    for r in records:
        if r.healthy_test_failures == 0:
            assert not r.false_alarm and all(rep[s]["status"] == "ok" for rep in r.reports for s in SENSORS), r.seed
    assert sum(r.false_alarm for r in records) <= failures
    return failures


@pytest.mark.slow
def test_eq14_healthy_failures_over_3006_meetings(healthy_eq14):
    """Eq. 14's counts (n = 5 sonar, 3 compass) over 3,006 healthy meetings: 0.39 failed tests
    predicted, at most 3 at ALPHA; a failure at a robot's last meetings cannot be outvoted and
    ends its sequence with a false alarm, any other sequence ends with every status ok."""
    _check_healthy(healthy_eq14, "eq14")


@pytest.mark.slow
def test_the_papers_sample_counts_fail_more_healthy_tests(healthy_eq14, healthy_paper):
    """sample_count="paper" (n = 3 sonar, 2 compass: one sensor's sigma in eq. 16) over the same
    3,006 healthy meetings fails healthy tests at its predicted, higher rate (9.5 failures
    predicted, against 0.39 for eq. 14): within the prediction's two-sided interval, and more than
    eq. 14's counts on the same seeds (under the two predictions, the paper's counts fail no more
    often than eq. 14's with probability below ALPHA: computed below)."""
    paper = _check_healthy(healthy_paper, "paper")
    predicted = _predicted_failures(3006, "paper")
    assert predicted.lower(ALPHA / 2) <= paper <= predicted.upper(ALPHA / 2), (paper, predicted.mean)
    eq14 = _predicted_failures(3006, "eq14")
    p_not_more = sum(eq14.pmf[k] * predicted.cdf(eq14.offset + k) for k in range(len(eq14.pmf)))
    assert p_not_more < ALPHA
    assert paper > sum(r.healthy_test_failures for r in healthy_eq14)


@pytest.mark.parametrize("meeting", ["paper", "close"])
@pytest.mark.parametrize("fault", SENSOR_FAULTS)
def test_two_robots_only_leave_both_suspect_never_faulty(fault, meeting):
    """Only robots 0 and 1 ever meet (six times): a fault on either leaves both suspect, never
    faulty, at every step; robot 2, never tested, stays unknown. The one exception, in the
    close-range meeting only: a stuck sensor reads one constant, which is evidence against that
    robot alone, so it is isolated (its peer ends ok) even with two robots."""
    sensor = fault.split("_")[0]
    self_evident = meeting == "close" and fault.endswith("_stuck")
    for seed, faulty in ((0, 0), (1, 1)):
        env = CooperativeFDI(coopfdi_env.parallel_env(noise="paper_layer2"), meeting=meeting)
        magnitude = {"sonar_offset": 0.3, "sonar_stuck": 2.2, "compass_offset": -2.5, "compass_stuck": 40.0}[fault]
        _, infos = env.reset(
            seed=seed,
            options={"faults": [{"agent": f"robot_{faulty}", "fault": fault, "onset_s": 0.0, "magnitude": magnitude}]},
        )
        sim, diag, rng = env.unwrapped.sim, find_diagnoser(env), np.random.default_rng(seed)
        rest = {a: np.zeros(2, np.float32) for a in env.agents}
        for _ in range(6):
            poses = meeting_poses(rng, (0, 1), float(rng.uniform(0.12, 0.2)), sim.arena, sim.robot, layout=sim.layout)
            away = {a: (x, y, h + 180.0) for a, (x, y, h) in poses.items() if a != "robot_2"}
            env.unwrapped.sim.teleport({**poses, **away})  # back to back for a step: the pair separates
            for pose in (None, poses):
                if pose is not None:
                    env.unwrapped.sim.teleport(pose)
                for _ in range(diag.n_readings if pose is not None else 1):
                    *_, infos = env.step(rest)
                    assert self_evident or all(
                        infos[a]["fdi"]["cooperative"][s]["status"] != "faulty"
                        for a in env.agents
                        for s in ("sonar", "compass")
                    )
        assert len(diag.meetings) == 6 and all(m.robots == (0, 1) for m in diag.meetings)
        reports = [infos[a]["fdi"]["cooperative"][sensor] for a in env.agents]
        if self_evident:
            expected = ["ok", "ok", "unknown"]
            expected[faulty] = "faulty"
            assert [r["status"] for r in reports] == expected and reports[faulty]["kind"] == "stuck", reports
            continue
        assert [r["status"] for r in reports] == ["suspect", "suspect", "unknown"], (fault, reports)
        assert all(r["kind"] is None and r["magnitude"] is None for r in reports)


def test_two_robots_only_through_layer2_run():
    for fault in SENSOR_FAULTS:
        r = layer2_run(4, fault, pairs=((0, 1),), rounds=4, robot_index=1)
        sensor = fault.split("_")[0]
        assert r.meetings == 4 and not r.correct
        assert [rep[sensor]["status"] for rep in r.reports] == ["suspect", "suspect", "unknown"]
