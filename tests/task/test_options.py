"""The option layer (coopfdi_env.task.options): API checkers, determinism, the policy/env equivalence,
bad input, and what the options do."""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

import coopfdi_env  # noqa: F401  (registers the gym ids)
from agents.options import OracleChooser, RandomChooser, make_option_policy
from agents.ppo.parallel import ParallelBatch
from agents.ppo.vec import RobotVecEnv
from coopfdi_env.task import make_task_parallel_env, run_episode
from coopfdi_env.task.options import (
    MEET,
    OPTIONS,
    OPTIONS_ID,
    PROBE,
    GymTeamOptions,
    OptionParams,
    OptionPolicy,
    ParallelTeamOptions,
    option_obs_layout,
)

from helpers.envs import identical as same
from helpers.hand_options import HandOptions

HALF_S = OptionParams(decision_steps=5)  # 0.5 s decisions (60 an episode), for the tests written with them


def test_parallel_api_and_aec():
    parallel_api_test(ParallelTeamOptions(max_cycles=60), num_cycles=12)
    api_test(parallel_to_aec(ParallelTeamOptions(max_cycles=60)), num_cycles=8)


def test_gym_id_passes_the_checkers():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(OPTIONS_ID)
    n = option_obs_layout(3)["all"].stop
    assert env.observation_space.shape == (3 * n,)
    assert env.action_space.nvec.tolist() == [len(OPTIONS)] * 3
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(OPTIONS_ID), warn=True)
    obs, _ = env.reset(seed=5)
    decisions, truncated = 0, False
    while not truncated:
        obs, r, terminated, truncated, _ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(r) and not terminated
        decisions += 1
    assert decisions == 300 // OptionParams().decision_steps


def _episode(env, seed, choices_seed, decisions=None):
    rng = np.random.default_rng(choices_seed)
    obs, _ = env.reset(seed=seed)
    out = [np.stack(list(obs.values()))]
    k = 0
    while env.agents and (decisions is None or k < decisions):
        obs, rew, *_ = env.step({a: int(rng.integers(len(OPTIONS))) for a in env.agents})
        out.append(np.concatenate([np.stack(list(obs.values())).ravel(), list(rew.values())]))
        k += 1
    return out


def test_same_seed_same_episode_over_many_decisions():
    a = _episode(ParallelTeamOptions(params=HALF_S), 11, 0, decisions=40)
    b = _episode(ParallelTeamOptions(params=HALF_S), 11, 0, decisions=40)
    c = _episode(ParallelTeamOptions(params=HALF_S), 12, 0, decisions=40)
    assert len(a) == 41 and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_observations_stay_in_bounds():
    env = ParallelTeamOptions()
    space = env.observation_space("robot_0")
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=2)
    while env.agents:
        assert all(space.contains(o) for o in obs.values())
        obs, *_ = env.step({a: int(rng.integers(len(OPTIONS))) for a in env.agents})


def test_a_policy_through_the_driver_is_the_option_env():
    """run_episode with OptionPolicy on the task env gives the records of the option env driven by the same choices."""
    task = make_task_parallel_env()
    policy = OptionPolicy(RandomChooser(len(OPTIONS), seed=0))
    via_policy = [r.as_dict() for r in run_episode(task, policy, 31)]

    env = ParallelTeamOptions()
    chooser = RandomChooser(len(OPTIONS))
    chooser.reset(31)
    obs, _ = env.reset(seed=31)
    while env.agents:
        c = chooser(np.stack(list(obs.values())), None)
        obs, *_ = env.step({a: int(v) for a, v in zip(env.possible_agents, c)})
    assert via_policy == [r.as_dict() for r in env.records]


@pytest.mark.parametrize("params,cycles", [(None, 300), (OptionParams(decision_steps=7), 95)])
def test_the_option_layer_is_the_task_driven_by_hand(params, cycles):
    """ParallelTeamOptions and TeamOptions-v1 equal the scalar task env driven by the option driver by hand
    (tests.helpers.hand_options): observations, rewards, ends, nested infos, records and seeds, to
    the bit, over two episodes of two seeds (reset(seed), then reset()), the last decision cut short
    when the episode is not a whole number of decisions; after the end, step raises until reset."""
    last_steps = cycles % (params or OptionParams()).decision_steps or (params or OptionParams()).decision_steps
    rewarded = 0
    for seed in (3, 4):
        env, hand = ParallelTeamOptions(params, max_cycles=cycles), HandOptions(params, max_cycles=cycles)
        gym_env = GymTeamOptions(params, max_cycles=cycles)
        rng = np.random.default_rng(seed)
        for episode in range(2):
            s = seed if episode == 0 else None
            a, b, g = env.reset(seed=s), hand.reset(seed=s), gym_env.reset(seed=s)
            assert same(a, b) and env.episode_seed == hand.task.episode_seed
            assert same(g[0], np.concatenate(list(b[0].values()))) and same(g[1], b[1])
            while env.agents:
                masks = env.action_masks()
                choice = {ag: int(rng.choice(np.flatnonzero(masks[ag]))) for ag in env.agents}
                a, b, g = env.step(choice), hand.step(choice), gym_env.step(np.array(list(choice.values())))
                assert same(a, b)
                assert same(g[0], np.concatenate(list(b[0].values()))) and g[1] == sum(b[1].values())
                assert g[2:4] == (any(b[2].values()), any(b[3].values())) and same(g[4], b[4])
                assert [r.as_dict() for r in env.records] == [r.as_dict() for r in hand.task.records]
                rewarded += any(b[1].values())
            assert b[3]["robot_0"] and b[4]["robot_0"]["options"]["steps"] == last_steps
            with pytest.raises(ValueError, match="after the episode ended"):
                env.step(choice)
            with pytest.raises(ValueError, match="after the episode ended"):
                gym_env.step(np.array(list(choice.values())))
    assert rewarded > 10


@pytest.mark.parametrize("copier", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))], ids=["deepcopy", "pickle"])
def test_the_option_layer_copies_and_goes_on_exactly(copier):
    """ParallelTeamOptions and TeamOptions-v1 pickle and deep-copy (the batch replays the episode since its
    reset): copies made before the reset, mid-episode (after a frame was drawn) and after the end go
    on as the original, to the bit, into a reset() without a seed; a batch that resets itself refuses."""
    pytest.importorskip("pygame")
    env = ParallelTeamOptions(max_cycles=60, render_mode="rgb_array")
    before = copier(env)
    faults = {"faults": [{"agent": "robot_2", "fault": "left_wheel_slip", "onset_s": 0.5}]}
    assert same(env.reset(seed=2, options=faults), before.reset(seed=2, options=faults))
    rng = np.random.default_rng(0)
    choose = lambda: {a: int(rng.integers(len(OPTIONS))) for a in env.agents}  # noqa: E731
    c = choose()
    assert same(env.step(c), before.step(c))
    env.render()
    copies = [before, copier(env)]
    while env.agents:
        c = choose()
        out = env.step(c)
        assert all(same(out, other.step(c)) for other in copies)
    assert all(other.render().tobytes() == env.render().tobytes() for other in copies)
    copies.append(copier(env))
    for e in (env, *copies):
        with pytest.raises(ValueError, match="after the episode ended"):
            e.step({a: 0 for a in e.possible_agents})
    first = env.reset()
    assert all(same(first, other.reset()) for other in copies) and first[1]["robot_0"]["task"]["episode_seed"] != 2
    for k in range(4):
        if k == 2:  # mid-episode of a drawn seed: the copy's replay draws it again
            copies.append(copier(env))
        c = choose()
        out = env.step(c)
        assert all(same(out, other.step(c)) and other.records == env.records for other in copies)

    gym_env = GymTeamOptions(max_cycles=60)
    gym_env.reset(seed=5)
    gym_env.step(np.array([2, 5, 6]))
    twin = copier(gym_env)
    for a in ([1, 1, 1], [3, 4, 0], [6, 6, 2]):
        assert same(gym_env.step(np.array(a)), twin.step(np.array(a)))
    from coopfdi_env.task.batched import TeamOptions

    with pytest.raises(TypeError, match="autoreset=False"):
        copier(TeamOptions(1, max_cycles=30))


@pytest.mark.parametrize(
    "actions,error",
    [
        ({"robot_0": 7, "robot_1": 0, "robot_2": 0}, ValueError),
        ({"robot_0": -1, "robot_1": 0, "robot_2": 0}, ValueError),
        ({"robot_0": 1.5, "robot_1": 0, "robot_2": 0}, TypeError),
        ({"robot_0": True, "robot_1": 0, "robot_2": 0}, TypeError),
        ({"robot_0": 0, "robot_1": 0}, ValueError),
        ([0, 0, 0], TypeError),
    ],
)
def test_bad_actions_are_refused_and_the_env_goes_on(actions, error):
    env, ref = ParallelTeamOptions(), ParallelTeamOptions()
    env.reset(seed=4)
    ref.reset(seed=4)
    good = {a: 1 for a in env.possible_agents}
    env.step(good)
    ref.step(good)
    with pytest.raises(error, match="expected"):
        env.step(actions)
    a, b = env.step(good), ref.step(good)
    assert all(np.array_equal(a[0][k], b[0][k]) for k in a[0]) and a[1] == b[1]


def test_the_batch_keywords_are_refused():
    """The envs take the task's keywords (make_task_parallel_env's), not those of the batch beneath."""
    for make in (ParallelTeamOptions, GymTeamOptions):
        with pytest.raises(TypeError, match="expected make_task_parallel_env's keywords, got the batch's own"):
            make(episode_steps=5)
        with pytest.raises(TypeError, match="unexpected keyword"):
            make(foo=1)


def test_bad_gym_action_is_refused():
    env = gym.make(OPTIONS_ID)
    env.reset(seed=0)
    for bad in ([0, 0], [0, 0, 9], [0.5, 0, 0]):
        with pytest.raises(ValueError, match="expected"):
            env.step(np.asarray(bad))
    env.step(np.array([1, 1, 1]))


def test_probe_option_investigates_then_probes():
    """``probe`` on a healthy robot drives straight and asks for nothing; on a slipping one it asks
    once layer 1 alarms on a clear leader, and the probe confirms the slip."""
    env = ParallelTeamOptions()
    lay = option_obs_layout(3)
    env.reset(seed=8, options={"faults": [{"agent": "robot_1", "fault": "right_wheel_slip", "onset_s": 0.5}]})
    for _ in range(6):
        obs, *_ = env.step({"robot_0": PROBE, "robot_1": PROBE, "robot_2": 0})
    assert env.records[0].probes == 0 and obs["robot_0"][lay["probe"]][0] == 1.0  # healthy: idle, never asked
    assert env.records[1].probes == 1 and env.records[1].isolated == "right_wheel_slip"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_two_robots_told_to_meet_do_meet(seed):
    """Robots 0 and 1 choose to meet each other all episode, robot 2 holds: their meeting completes."""
    env = ParallelTeamOptions()
    env.reset(seed=seed, options={"faults": []})
    while env.agents:
        env.step(
            {"robot_0": MEET + 0, "robot_1": MEET + 1, "robot_2": 0}
        )  # 0's peer 1 is robot 1; 1's peer 2 is robot 0
    assert env.records[0].meetings >= 1 and env.records[2].meetings == 0


def test_a_robot_with_a_stuck_wheel_meets_with_the_other():
    """Robot 0's right wheel sticks at 1 s; robots 0 and 1 choose to meet each other all episode. Once
    layer 1 gives P(H3) > 0.99 the driver's wheel commands for robot 0 leave the right wheel at 0
    (its turn on the left one), and the pair still meets after the onset (seeds 0-5 when written: 5 of 6)."""
    env = ParallelTeamOptions()
    fault = [{"agent": "robot_0", "fault": "right_wheel_stuck", "onset_s": 1.0}]
    env.reset(seed=3, options={"faults": fault})
    driver, rights = env.driver, []
    rows = driver.action_rows

    def recorded():  # the driver's commands, as the task env receives them (robot i in row i)
        out = rows()
        if driver.readings.probabilities[0][3] > 0.99:
            rights.append(float(out[0][0]))
        return out

    driver.action_rows = recorded
    while env.agents:
        env.step({"robot_0": MEET + 0, "robot_1": MEET + 1, "robot_2": 0})
    assert rights and all(r == 0.0 for r in rights)
    assert 1 in env.records[0].peers_met_after_onset  # it met robot 1 after its wheel stuck


def test_vec_env_over_options_shares_one_policy():
    venv = RobotVecEnv(ParallelBatch([ParallelTeamOptions, ParallelTeamOptions]))
    venv.seed(3)
    obs = venv.reset()
    assert obs.shape == (6, option_obs_layout(3)["all"].stop)
    obs, rew, dones, infos = venv.step(np.zeros(6, dtype=np.int64))
    assert obs.shape[0] == 6 and rew.shape == (6,) and not dones.any()
    venv.close()


def test_oracle_reads_the_truth_and_policies_build():
    task = make_task_parallel_env()
    for name in ("oracle", "options-random"):
        policy = make_option_policy(name, task, seed=0)
        records = run_episode(task, policy, 300000)
        assert len(records) == 3
    assert isinstance(make_option_policy("oracle", task).chooser, OracleChooser)
    with pytest.raises(ValueError, match="expected one of"):
        make_option_policy("nope", task)


def test_a_pair_that_keeps_meeting_tests_again():
    """Robots 0 and 1 keep choosing to meet each other (face to face from the start): layer 2 counts
    one test per meeting until the pair parts, so the behaviour parts them now and then, and a pair
    that stays together is tested again and again (a fault that begins later is seen)."""
    env = ParallelTeamOptions(params=HALF_S)
    poses = {"robot_0": (1.5, 2.0, 0.0), "robot_1": (1.88, 2.0, 180.0), "robot_2": (3.5, 3.5, -90.0)}
    env.reset(seed=3, options={"faults": [], "poses": poses})
    meet = {
        "robot_0": MEET,
        "robot_1": MEET + 1,
        "robot_2": 0,
    }  # robot 0 meets its peer 1 (robot 1), robot 1 its peer 2 (robot 0); robot 2 holds
    for _ in range(40):  # 20 s
        env.step(meet)
    pair = [r.meetings for r in env.records]
    assert pair[0] >= 4 and pair[1] >= 4 and pair[2] == 0, pair


def test_action_masks_follow_the_alarm_and_the_probe():
    """``probe`` is allowed only with an alarm on a fault the probe tests; while a probe runs, only
    ``probe``; the masks reach the infos, the Gym env and both VecEnvs alike; the peers' options
    show in the observation, one-hot and in bounds."""
    from agents.ppo.vec import RobotVecEnv
    from coopfdi_env.task.batched import TeamOptions
    from coopfdi_env.task.options import EXCITE, GymTeamOptions

    env = ParallelTeamOptions()
    lay = option_obs_layout(3)
    fault = [{"agent": "robot_0", "fault": "right_wheel_stuck", "onset_s": 0.0}]
    obs, infos = env.reset(seed=5, options={"faults": fault})
    masks = env.action_masks()
    assert not any(masks[a][PROBE] for a in env.agents)  # no alarm yet
    assert all(masks[a].dtype == np.int8 and np.array_equal(infos[a]["action_mask"], masks[a]) for a in env.agents)
    # robots 1 and 2 meet each other (robot 1's peer 1 is robot 2, robot 2's peer 2 is robot 1), robot 0 excites
    obs, _, _, _, infos = env.step({"robot_0": EXCITE, "robot_1": MEET + 0, "robot_2": MEET + 1})
    po = lay["peer_options"]
    assert np.array_equal(obs["robot_0"][po].reshape(2, 4), [[0, 1, 0, 0], [0, 1, 0, 0]])
    assert np.array_equal(obs["robot_1"][po].reshape(2, 4), [[1, 0, 0, 0], [0, 0, 1, 0]])
    alarmed = False
    for _ in range(20):  # robot 0 excites its stuck wheel until layer 1 alarms
        p = env.driver.readings.probabilities[0]
        alarm = p[0] < 0.01 and int(np.argmax(p[1:])) + 1 <= 5
        assert infos["robot_0"]["action_mask"][PROBE] == alarm
        if alarm:
            alarmed = True
            break
        obs, _, _, _, infos = env.step({"robot_0": EXCITE, "robot_1": 0, "robot_2": 0})
    assert alarmed
    obs, _, _, _, infos = env.step({"robot_0": PROBE, "robot_1": 0, "robot_2": 0})
    assert env.driver.readings.probe_running[0]  # the probe (15 steps) still runs after the decision's 10
    assert infos["robot_0"]["action_mask"].tolist() == [int(k == PROBE) for k in range(len(OPTIONS))]  # probe alone
    space = ParallelTeamOptions.decision_space(3)
    assert all(space.contains(o) for o in obs.values())

    gym_env = GymTeamOptions()
    gym_env.reset(seed=5, options={"faults": fault})
    assert gym_env.action_masks().shape == (3 * len(OPTIONS),)
    batch = RobotVecEnv(TeamOptions(2))
    batch.seed(9)
    batch.reset()
    venv = RobotVecEnv(ParallelBatch([ParallelTeamOptions, ParallelTeamOptions]))
    venv.seed(9)
    venv.reset()
    for _ in range(12):
        assert np.array_equal(np.stack(batch.env_method("action_masks")), np.stack(venv.env_method("action_masks")))
        choice = np.full(6, PROBE if _ % 2 else EXCITE)
        batch.step(choice)
        venv.step(choice)
    with pytest.raises(AttributeError, match="action_masks"):
        batch.env_method("render")


def test_maskable_ppo_trains_on_the_gym_id_with_no_wrapper():
    """sb3-contrib's MaskablePPO finds the masks on ``gymnasium.make(OPTIONS_ID)`` by itself, and its
    choices keep to them (a robot with a probe running may only go on probing)."""
    sb3_contrib = pytest.importorskip("sb3_contrib")
    env = gym.make(OPTIONS_ID, max_cycles=60)
    model = sb3_contrib.MaskablePPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    obs, _ = env.reset(seed=4, options={"faults": [{"agent": "robot_0", "fault": "left_wheel_stuck", "onset_s": 0.0}]})
    n = len(OPTIONS)
    for _ in range(20):
        masks = env.unwrapped.action_masks()
        action, _ = model.predict(obs, action_masks=masks)
        assert all(masks[k * n + int(a)] for k, a in enumerate(action))
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break


@pytest.mark.parametrize("seed", [4, 7])
def test_excite_keeps_its_direction(seed):
    """``excite`` on a healthy robot for a whole episode: both wheels at ``excite_speed``; it turns
    from ahead to back only with the sonar under ``clear_m`` (at once under ``clear_m / 2``), and a
    direction it turned to lasts ``excite_hold_steps`` unless the sonar reads under ``clear_m / 2``
    ahead; it did turn back at some point (the arena is 4 m across)."""
    from coopfdi_env.task.options import EXCITE

    p = OptionParams()
    env = make_task_parallel_env()
    policy = OptionPolicy(lambda f, pol: np.array([EXCITE, 0, 0]), 3, params=p, seed=seed)
    obs, _ = env.reset(seed=seed, options={"faults": []})
    policy.reset(seed)
    speeds, sonars = [], []
    while env.agents:
        sonars.append(float(obs["robot_0"][4]))  # what the driver reads this step
        actions = policy(obs)  # robot 0 excites, the others hold
        right, left, _ = actions["robot_0"]
        assert right == left and abs(right) == p.excite_speed
        speeds.append(float(right))
        obs, *_ = env.step(actions)
    turns = [k for k in range(1, len(speeds)) if speeds[k] != speeds[k - 1]]
    assert any(speeds[k] < 0 for k in turns)  # it turned back at least once
    for start, k in zip([0] + turns, turns):  # the run of one direction from step start to the turn at step k
        if speeds[k] < 0:  # ahead -> back
            assert sonars[k] < p.clear_m
            assert k - start >= p.excite_hold_steps or sonars[k] < p.clear_m / 2
        else:  # back -> ahead
            assert sonars[k] >= p.clear_m + p.clear_margin_m and k - start >= p.excite_hold_steps


@pytest.mark.parametrize(
    ("leader", "sonar_m", "asks"),
    [(1, 0.1, False), (1, 1.5, True), (2, 0.2, False), (5, 0.1, True), (3, 0.1, True)],
)
def test_probe_backs_off_an_obstacle_before_it_probes_a_slip(leader, sonar_m, asks):
    """Layer 1 alarmed on H``leader`` for 3 steps, the sonar reading ``sonar_m``: ``probe`` asks
    for the probe at once, unless the leader is a slip and the sonar reads an obstacle within
    ``clear_m / 2`` (0.3 m): then it backs off as ``excite`` does, and asks nothing."""
    from coopfdi_env.task.env import obs_layout
    from coopfdi_env.task.options import OptionDriver
    from coopfdi_env.task.readings import TeamReadings

    env = make_task_parallel_env()
    obs, _ = env.reset(seed=2, options={"faults": []})
    lay = obs_layout(3)
    rows = {a: o.copy() for a, o in obs.items()}
    p = np.full(8, 1e-4)
    p[leader] = 1.0 - 7e-4
    rows["robot_0"][lay["probabilities"]] = p
    rows["robot_0"][lay["core"].start + 4] = sonar_m
    driver = OptionDriver(3)
    driver.choose([PROBE, 0, 0])
    for _ in range(3):  # the alarm must last alarm_steps control steps
        driver.observe(TeamReadings.from_task_obs(rows))
        right, left, request = driver.action_rows()[0]
    assert driver.alarmed(0)
    assert (request > 0) == asks
    if not asks:
        assert right == left == -driver.p.excite_speed  # backing off
