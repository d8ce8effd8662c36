"""The active-diagnosis task (coopfdi_env.task): API checkers, seeding, fault draws, reward terms, summary."""

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

from coopfdi_env.sim.faults import SENSOR_FAULTS
from coopfdi_env.task import (
    DRAWN_SEED_LOW,
    SINGLE_ID,
    TEAM_ID,
    RewardParams,
    RobotRecord,
    TaskFaults,
    TaskScorer,
    make_task_gym_env,
    make_task_parallel_env,
    obs_layout,
    register_task_envs,
    summarise,
)

from helpers.envs import identical
from helpers.hand_task import HandTask
from helpers.stats import Count, binomial, convolve

register_task_envs()


def test_parallel_api_and_aec_bounds():
    parallel_api_test(make_task_parallel_env(max_cycles=40), num_cycles=40)
    api_test(parallel_to_aec(make_task_parallel_env(max_cycles=40)), num_cycles=20)


@pytest.mark.parametrize("env_id,obs_dim,act_dim", [(TEAM_ID, 3 * 43, 9), (SINGLE_ID, 18, 3)])
def test_gym_ids_pass_the_checkers(env_id, obs_dim, act_dim):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id)
    assert env.observation_space.shape == (obs_dim,) and env.action_space.shape == (act_dim,)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(env_id), warn=True)
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    total, steps, truncated = 0.0, 0, False
    while not truncated:
        obs, r, terminated, truncated, info = env.step(env.action_space.sample())
        total += r
        steps += 1
        assert not terminated
    assert steps == 300 and np.isfinite(total)
    assert set(info["robot_0"]["task"]["terms"]) >= {"correct_isolation", "probe", "undiagnosed"}


def test_spaces_and_layout():
    env = make_task_parallel_env()
    lay = obs_layout(3)
    space = env.observation_space("robot_0")
    assert space.shape == (lay["all"].stop,) == (43,)
    assert env.observation_space("robot_2") is space
    assert env.action_space("robot_1").shape == (3,)
    obs, infos = env.reset(seed=0)
    o = obs["robot_0"]
    assert space.contains(o)
    assert o[lay["probabilities"]].sum() == pytest.approx(1.0, abs=1e-5)
    assert o[lay["probe"]].tolist() == [1.0, 0.0, 0.0, 0.0]  # idle
    assert o[lay["progress"]][0] == 0.0 and o[lay["since_met"]].tolist() == [1.0, 1.0]
    assert o[lay["last_partner"]].tolist() == [0.0, 0.0]


def _rollout(env, seed, steps=60):
    rng = np.random.default_rng(seed)
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos)]
    for _ in range(steps):
        out = env.step({a: rng.uniform(-1, 1, 3).astype(np.float32) for a in env.agents})
        trace.append(out)
    return trace


def _equal(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


@pytest.mark.parametrize("n_robots", [3, 1])
def test_the_task_envs_are_the_task_by_hand(n_robots):
    """The parallel env (the team) and the gym ids, 2 episodes of 120 steps (the second from reset()
    without a seed), random actions with probe requests: observations, rewards, ends, nested infos
    and records equal to the bit the task by hand on the scalar FDI stack (tests.helpers.hand_task);
    the gym ids' observation is the robots' concatenated, the reward their sum."""
    cycles = 120
    hand = HandTask(max_cycles=cycles, n_robots=n_robots)
    envs = [gym.make(TEAM_ID if n_robots == 3 else SINGLE_ID, max_cycles=cycles, max_episode_steps=cycles)]
    if n_robots == 3:
        envs.append(make_task_parallel_env(max_cycles=cycles))
    agents = hand.possible_agents
    rng = np.random.default_rng(5)
    for episode in range(2):
        seed = 17 if episode == 0 else None
        want = hand.reset(seed=seed)
        for env in envs:
            got = env.reset(seed=seed)
            if hasattr(env, "possible_agents"):
                assert identical(got, want) and env.episode_seed == hand.episode_seed
            else:
                assert identical(got[0], np.concatenate([want[0][a] for a in agents])) and identical(got[1], want[1])
        for t in range(cycles):
            acts = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in agents}
            want = hand.step(acts)
            for env in envs:
                if hasattr(env, "possible_agents"):
                    assert identical(env.step(acts), want), (episode, t)
                else:
                    o, r, te, tr, info = env.step(np.concatenate([acts[a] for a in agents]))
                    assert identical(o, np.concatenate([want[0][a] for a in agents])), (episode, t)
                    assert identical(r, float(np.sum([want[1][a] for a in agents]))) and identical(info, want[3 + 1])
                    assert te is want[2][agents[0]] and tr is want[3][agents[0]]
        assert not hand.agents and all(env.unwrapped.records == hand.records for env in envs)
    assert any(r.fault is not None for r in hand.records)


def test_same_seed_same_episode_and_faults_from_the_seed_alone():
    t1 = _rollout(make_task_parallel_env(), 11)
    t2 = _rollout(make_task_parallel_env(), 11)
    assert _equal(t1, t2)
    other = _rollout(make_task_parallel_env(), 12, steps=1)
    assert not _equal(t1[0][0], other[0][0])
    assert t1[0][1]["robot_0"]["task"]["episode_seed"] == 11


def test_unseeded_resets_draw_from_the_training_range_and_follow_the_seed():
    env = make_task_parallel_env(max_cycles=5)
    env.reset(seed=4)
    drawn = []
    for _ in range(3):
        _, infos = env.reset()
        drawn.append(infos["robot_0"]["task"]["episode_seed"])
    assert all(DRAWN_SEED_LOW <= s < 2**62 for s in drawn) and len(set(drawn)) == 3
    env.reset(seed=4)
    assert [env.reset()[1]["robot_0"]["task"]["episode_seed"] for _ in range(3)] == drawn


def test_fault_draws_keep_one_faulty_sensor_of_each_type():
    faults = TaskFaults()
    agents = ("robot_0", "robot_1", "robot_2")
    kinds = {"healthy": 0, "actuator": 0, "sensor": 0}
    for seed in range(400):
        drawn = faults.sample(seed, agents, 3.0)
        sensors = [f["fault"].split("_")[0] for f in drawn if f["fault"] in SENSOR_FAULTS]
        assert len(sensors) == len(set(sensors)), drawn
        assert all(1.0 <= f["onset_s"] <= 10.0 for f in drawn)
        kinds["healthy"] += 3 - len(drawn)
        kinds["sensor"] += len(sensors)
        kinds["actuator"] += len(drawn) - len(sensors)
        assert faults.sample(seed, agents, 3.0) == drawn
        alone = faults.sample(seed, ("robot_0",), 3.0, sensors=False)
        assert all(f["fault"] not in SENSOR_FAULTS for f in alone)
    # The counts against their predicted distributions, each within its two-sided 1e-3 interval.
    # A robot is healthy with p_healthy, independently of the others: Binomial(1200, p_healthy).
    # It draws a sensor fault with p_sensor; the second of a type moves to the free type and a
    # third becomes an actuator fault, so an episode holds min(K, 2) sensor faults, K ~
    # Binomial(3, p_sensor); the 400 episodes' total is the sum of 400 of those.
    assert sum(kinds.values()) == 1200
    healthy = binomial(1200, faults.p_healthy)
    k = binomial(3, faults.p_sensor).pmf  # P(K = 0..3)
    episode = Count(0, np.array([k[0], k[1], k[2] + k[3]]))
    sensors = convolve(*[episode] * 400)
    for name, count in (("healthy", healthy), ("sensor", sensors)):
        assert count.lower(5e-4) <= kinds[name] <= count.upper(5e-4), (name, kinds, count.mean)


def test_given_faults_override_the_draw():
    env = make_task_parallel_env(max_cycles=5)
    _, drawn = env.reset(seed=1)
    assert all(drawn[a]["truth"]["fault"] is not None for a in env.possible_agents)  # seed 1 draws three
    _, infos = env.reset(seed=1, options={"faults": []})
    assert all(infos[a]["truth"]["fault"] is None for a in env.possible_agents)
    given = [{"agent": "robot_2", "fault": "left_encoder_zero", "onset_s": 0.5}]
    _, infos = env.reset(seed=1, options={"faults": given})
    assert [infos[a]["truth"]["fault"] for a in env.possible_agents] == [None, None, "left_encoder_zero"]


def test_scripted_team_isolates_a_stuck_wheel_and_is_rewarded():
    from agents.scripted import ScriptedPolicy

    env = make_task_parallel_env(max_cycles=120)
    policy = ScriptedPolicy(3, seed=0)
    obs, _ = env.reset(seed=5, options={"faults": [{"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 1.0}]})
    got = None
    while env.agents:
        obs, rewards, _, _, infos = env.step(policy(obs))
        terms = infos["robot_1"]["task"]["terms"]
        if terms["correct_isolation"]:
            got = terms
        assert rewards["robot_1"] == pytest.approx(sum(terms.values()))
    rec = env.records[1]
    assert got is not None and got["correct_isolation"] == 5.0
    assert rec.correct and rec.isolated == "right_wheel_stuck" and rec.probes >= 1
    assert rec.correct_s is not None and rec.correct_s - 1.0 < 8.0
    assert env.records[0].correct and env.records[2].correct  # healthy, nothing diagnosed


# ---- the scorer on synthetic infos: each term ----------------------------------------------


def _info(fault=None, onset=None, iso=None, probe="idle", contact=False, sonar="unknown", kind=None):
    return {
        "truth": {"fault": fault, "onset_s": onset, "magnitude": None, "in_collision": contact},
        "fdi": {
            "continuous": {
                "probabilities": [1.0] + [0.0] * 7,
                "detected": False,
                "isolated": iso,
                "probe": probe,
                "virtual_bumper": probe == "collision",
            },
            "cooperative": {
                "sonar": {"status": sonar, "kind": kind, "magnitude": None, "magnitude_max": None},
                "compass": {"status": "ok", "kind": None, "magnitude": None, "magnitude_max": None},
            },
        },
    }


def test_scorer_terms():
    p = RewardParams()
    sc = TaskScorer(["robot_0", "robot_1"], p, cooperative=True)
    faults = [dict(fault="left_wheel_slip", onset=1.0), dict(fault="sonar_offset", onset=0.0)]
    sc.reset([_info(**f) for f in faults])
    # before the slip's onset: only the sonar fault is undiagnosed (a team term: both robots pay)
    r = sc.step([_info(**faults[0]), _info(**faults[1])], 0.5, 0.6)
    assert r.tolist() == pytest.approx([p.undiagnosed_per_step] * 2)
    # a probe starts on robot 0 while in contact
    infos = [_info(**faults[0], probe="running", contact=True), _info(**faults[1])]
    r = sc.step(infos, 1.0, 1.1)
    t = infos[0]["task"]["terms"]
    assert t["probe"] == p.probe and t["collision"] == p.collision and t["contact"] == p.contact_per_step
    assert t["undiagnosed"] == pytest.approx(2 * p.undiagnosed_per_step)
    # confirmed: the right fault; the sonar marked faulty with the right kind (team terms)
    infos = [
        _info(**faults[0], probe="confirmed", iso="left_wheel_slip"),
        _info(**faults[1], sonar="faulty", kind="offset"),
    ]
    r = sc.step(infos, 1.1, 1.2)
    t0, t1 = infos[0]["task"]["terms"], infos[1]["task"]["terms"]
    assert t0["correct_isolation"] == p.correct_isolation and t1["correct_isolation"] == 0.0
    assert t0["correct_sensor"] == t1["correct_sensor"] == p.correct_sensor
    assert t0["correct_kind"] == t1["correct_kind"] == p.correct_kind
    assert t0["undiagnosed"] == t1["undiagnosed"] == 0.0
    # the status withdrawn: the team terms come back out
    infos = [_info(**faults[0], probe="confirmed", iso="left_wheel_slip"), _info(**faults[1], sonar="suspect")]
    sc.step(infos, 1.2, 1.3)
    assert infos[1]["task"]["terms"]["correct_sensor"] == -p.correct_sensor
    assert sc.records[0].correct and not sc.records[1].correct and sc.records[1].sensor_isolated_s == pytest.approx(1.2)
    assert sc.records[0].correct_s == pytest.approx(1.2)


def test_scorer_meeting_terms_and_repeated_partners():
    p = RewardParams(meeting=2.0, repeat_meeting=-1.0)
    sc = TaskScorer(["robot_0", "robot_1", "robot_2"], p, cooperative=True)
    sc.reset([_info() for _ in range(3)])
    seen = []
    for k, meetings in enumerate([[(0, 1)], [(0, 1)], [(1, 2)]]):
        infos = [_info() for _ in range(3)]
        sc.step(infos, 0.1 * k, 0.1 * (k + 1), meetings)
        seen.append([(i["task"]["terms"]["meeting"], i["task"]["terms"]["repeat_meeting"]) for i in infos])
    assert seen == [
        [(2.0, 0.0), (2.0, 0.0), (0.0, 0.0)],
        [(0.0, -1.0), (0.0, -1.0), (0.0, 0.0)],  # the same pair again
        [(0.0, 0.0), (2.0, 0.0), (2.0, 0.0)],
    ]  # robot 1 with a new partner
    assert [r.meetings for r in sc.records] == [2, 3, 1] and [r.repeat_meetings for r in sc.records] == [1, 1, 0]
    s = summarise([sc.records])
    assert s["meetings_per_episode"] == 3 and s["repeat_meetings_per_episode"] == 2


def test_scorer_wrong_isolation_after_contact_is_a_misdiagnosed_collision_and_dismissals():
    p = RewardParams()
    sc = TaskScorer(["robot_0", "robot_1"], p, cooperative=False)
    sc.reset([_info(), _info(fault="right_wheel_stuck", onset=0.0)])
    sc.step(
        [_info(contact=True, probe="running"), _info(fault="right_wheel_stuck", onset=0.0, probe="running")], 0, 0.1
    )
    infos = [_info(probe="collision"), _info(fault="right_wheel_stuck", onset=0.0, probe="collision")]
    sc.step(infos, 0.1, 0.2)
    assert infos[0]["task"]["terms"]["dismissal"] == p.dismissal
    assert infos[1]["task"]["terms"]["wrong_dismissal"] == p.wrong_dismissal
    infos = [_info(iso="right_wheel_slip"), _info(fault="right_wheel_stuck", onset=0.0)]
    sc.step(infos, 0.2, 0.3)
    assert infos[0]["task"]["terms"]["wrong_isolation"] == p.wrong_isolation
    assert sc.records[0].misdiagnosed_collisions == 1 and sc.records[0].dismissals == 1
    assert sc.records[0].diagnoses() == ["right_wheel_slip"] and not sc.records[0].correct


def test_an_isolation_before_the_onset_is_a_false_alarm_even_when_it_names_the_later_fault():
    """Layer-1 isolations latch: one made during normal operation stays, and the fault that begins
    later may be the one it named. It is still a false alarm (paper section 5), not a diagnosis."""
    p = RewardParams()
    sc = TaskScorer(["robot_0", "robot_1"], p, cooperative=False)
    faults = [dict(fault="right_wheel_slip", onset=2.0), dict(fault="right_wheel_slip", onset=0.5)]
    sc.reset([_info(**f) for f in faults])
    infos = [_info(**faults[0], iso="right_wheel_slip"), _info(**faults[1], iso="right_wheel_slip")]
    sc.step(infos, 1.0, 1.1)  # robot 0 before its onset, robot 1 after its own
    assert infos[0]["task"]["terms"]["wrong_isolation"] == p.wrong_isolation
    assert infos[1]["task"]["terms"]["correct_isolation"] == p.correct_isolation
    for k in range(11, 30):  # past robot 0's onset, the latched isolation now names its fault
        infos = [_info(**faults[0], iso="right_wheel_slip"), _info(**faults[1], iso="right_wheel_slip")]
        sc.step(infos, k / 10, (k + 1) / 10)
    assert infos[0]["task"]["terms"]["undiagnosed"] == p.undiagnosed_per_step  # still undiagnosed
    assert infos[1]["task"]["terms"]["undiagnosed"] == 0.0
    false, right = sc.records
    assert false.false_alarm and false.diagnoses() == ["right_wheel_slip"]
    assert not false.correct and false.correct_s is None
    assert not right.false_alarm and right.correct and right.correct_s == pytest.approx(1.1)
    s = summarise([sc.records])
    assert s["false_alarms_per_episode"] == 1 and s["accuracy"]["wheel_slip"] == {"n": 2, "accuracy": 0.5}
    assert s["time_to_correct_s"]["wheel_slip"] == pytest.approx(0.6)
    # censored: robot 0 counts from its onset (2 s) to the end (3 s)
    assert s["time_to_diagnosis_s"]["wheel_slip"] == pytest.approx((0.6 + 1.0) / 2)


def test_a_reading_fault_counts_from_the_step_whose_readings_show_it():
    """A dead encoder shows in the readings at the end of the step its onset falls in, so layer 1
    may name it in that step: a diagnosis. A stuck wheel acts on the motion only from the next step
    (the step is simulated with the faults active at its start): an isolation in its onset's step
    came before any evidence of it, a false alarm."""
    p = RewardParams()
    sc = TaskScorer(["robot_0", "robot_1"], p, cooperative=False)
    faults = [dict(fault="right_encoder_zero", onset=1.05), dict(fault="right_wheel_stuck", onset=1.05)]
    sc.reset([_info(**f) for f in faults])
    infos = [_info(**faults[0], iso="right_encoder_zero"), _info(**faults[1], iso="right_wheel_stuck")]
    sc.step(infos, 1.0, 1.1)
    assert infos[0]["task"]["terms"]["correct_isolation"] == p.correct_isolation
    assert infos[1]["task"]["terms"]["wrong_isolation"] == p.wrong_isolation
    encoder, wheel = sc.records
    assert encoder.correct and not encoder.false_alarm and encoder.correct_s == pytest.approx(1.1)
    assert wheel.false_alarm and not wheel.correct


def test_a_withdrawn_isolation_takes_its_terms_back_and_leaves_the_record():
    """Layer 1 isolates a slip on a robot whose compass is stuck, then withdraws it once layer 2
    finds the compass: the wrong isolation's -5 is given back, the record keeps the withdrawal, and
    the final diagnosis is the sensor alone (exactly right)."""
    p = RewardParams()
    sc = TaskScorer(["robot_0", "robot_1"], p, cooperative=True)
    stuck = dict(fault="compass_stuck", onset=0.0)
    sc.reset([_info(**stuck), _info()])
    infos = [_info(**stuck, iso="left_wheel_slip"), _info()]
    sc.step(infos, 0.0, 0.1)
    assert infos[0]["task"]["terms"]["wrong_isolation"] == p.wrong_isolation
    infos = [_info(**stuck), _info()]
    infos[0]["fdi"]["cooperative"]["compass"] = {
        "status": "faulty",
        "kind": "stuck",
        "magnitude": None,
        "magnitude_max": None,
    }
    sc.step(infos, 0.1, 0.2)
    t = infos[0]["task"]["terms"]
    assert t["wrong_isolation"] == -p.wrong_isolation and t["correct_sensor"] == p.correct_sensor
    rec = sc.records[0]
    assert rec.isolated is None and rec.isolated_s is None and rec.withdrawn == "left_wheel_slip"
    assert rec.diagnoses() == ["compass_stuck"] and rec.correct and rec.correct_s == pytest.approx(0.2)
    assert sc.records[1].withdrawn is None


def test_summarise():
    ok = RobotRecord(
        "right_wheel_stuck",
        2.0,
        isolated="right_wheel_stuck",
        isolated_s=3.0,
        correct_s=3.0,
        episode_return=4.0,
        end_s=30.0,
    )
    miss = RobotRecord(
        "sonar_stuck",
        1.0,
        sensors={
            "sonar": {"status": "faulty", "kind": None, "magnitude": None, "magnitude_max": None},
            "compass": {"status": "ok", "kind": None, "magnitude": None, "magnitude_max": None},
        },
        sensor_isolated_s=5.0,
        episode_return=-1.0,
        end_s=30.0,
    )
    healthy = RobotRecord(None, None, episode_return=0.5, collisions=2, end_s=30.0)
    s = summarise([[ok, miss, healthy]])
    assert s["accuracy"]["wheel_stuck"] == {"n": 1, "accuracy": 1.0}
    assert s["accuracy"]["sonar"] == {"n": 1, "accuracy": 0.0}
    assert s["accuracy"]["healthy"]["accuracy"] == 1.0 and s["accuracy"]["compass"]["accuracy"] is None
    assert s["accuracy_faulty"] == 0.5 and s["sensor_isolated"] == 1.0
    assert s["time_to_correct_s"]["overall"] == pytest.approx(1.0)
    # censored: the sonar fault never diagnosed right counts from its onset (1 s) to the end (30 s)
    assert s["time_to_diagnosis_s"]["wheel_stuck"] == pytest.approx(1.0)
    assert s["time_to_diagnosis_s"]["sonar"] == pytest.approx(29.0)
    assert s["time_to_diagnosis_s"]["overall"] == pytest.approx(15.0)
    assert s["time_to_diagnosis_s"]["compass"] is None
    assert s["episode_return"]["mean"] == pytest.approx(3.5) and s["collisions_per_episode"] == 2
    assert s["layer1_right"] == {"wheel_slip": None, "wheel_stuck": 1.0, "encoder_zero": None}
    assert s["false_sensor_isolations_per_episode"] == 0  # the faulty sonar is the robot's own fault


def test_summarise_splits_the_layers():
    """A slip isolated right beside a healthy sonar marked faulty: layer 1 right, not the diagnosis."""
    faulty, ok = (
        {"status": "faulty", "kind": "stuck", "magnitude": None, "magnitude_max": None},
        {"status": "ok", "kind": None, "magnitude": None, "magnitude_max": None},
    )
    slip = RobotRecord(
        "left_wheel_slip",
        2.0,
        isolated="left_wheel_slip",
        isolated_s=3.0,
        correct_s=3.0,
        sensors={"sonar": faulty, "compass": ok},
        end_s=30.0,
    )
    wrong = RobotRecord("left_wheel_slip", 2.0, isolated="right_wheel_slip", isolated_s=3.0, end_s=30.0)
    early = RobotRecord(
        "left_wheel_stuck", 9.0, isolated="left_wheel_stuck", isolated_s=1.0, false_alarm=True, end_s=30.0
    )
    healthy = RobotRecord(None, None, sensors={"sonar": ok, "compass": faulty}, end_s=30.0)
    s = summarise([[slip, wrong, healthy], [early]])
    assert s["accuracy"]["wheel_slip"]["accuracy"] == 0.0 and s["accuracy"]["healthy"]["accuracy"] == 0.0
    assert s["layer1_right"] == {"wheel_slip": 0.5, "wheel_stuck": 0.0, "encoder_zero": None}
    assert s["false_sensor_isolations_per_episode"] == 1.0  # two in two episodes


def test_bad_arguments():
    with pytest.raises(TypeError, match="RewardParams.probe: expected a real number"):
        RewardParams(probe="high")
    with pytest.raises(ValueError, match="p_healthy"):
        TaskFaults(p_healthy=-0.1)
    with pytest.raises(ValueError, match="n_robots: expected 3"):
        make_task_gym_env(n_robots=2)
    with pytest.raises(TypeError, match="the batch's own"):
        make_task_parallel_env(episode_steps=10)  # the gym ids' TimeLimit is not the parallel env's
    with pytest.raises(TypeError, match="options: expected a dict or None, got int"):
        make_task_parallel_env().reset(seed=0, options=3)
    with pytest.raises(ValueError, match="memory_steps"):
        make_task_parallel_env(memory_steps=0)
    with pytest.raises(TypeError):
        make_task_parallel_env(nosie="paper_layer1")  # a typo is not swallowed
    with pytest.raises(ValueError, match="seed: expected an int >= 0"):
        make_task_parallel_env().reset(seed=-3)


def test_summarise_says_why_sensor_faults_ended_wrong():
    """Each wrong sensor fault under its first reason: no meeting after the onset, the kind unknown,
    left suspect, a layer-1 isolation beside the right sensor; and the right offsets of unknown size."""

    def sensors(status, kind=None):
        return {"sonar": {"status": status, "kind": kind, "magnitude": None, "magnitude_max": None}}

    ep = [
        RobotRecord("sonar_offset", 1.0, sensors=sensors("unknown")),  # never met
        RobotRecord("sonar_offset", 1.0, sensors=sensors("faulty"), peers_met_after_onset=[1]),  # kind unknown
        RobotRecord("sonar_stuck", 1.0, sensors=sensors("suspect"), peers_met_after_onset=[2]),  # suspect
        RobotRecord(
            "sonar_stuck",
            1.0,
            isolated="left_wheel_slip",
            sensors=sensors("faulty", "stuck"),
            peers_met_after_onset=[0, 2],
        ),
        RobotRecord("sonar_stuck", 1.0, sensors=sensors("faulty", "stuck"), peers_met_after_onset=[1]),  # right
        RobotRecord(
            "sonar_offset", 1.0, sensors=sensors("faulty", "offset"), peers_met_after_onset=[1]
        ),  # right, unsized
    ]
    assert summarise([ep])["sensor_wrong"] == {
        "n": 6,
        "never_met": 1,
        "kind_unknown": 1,
        "suspect": 1,
        "layer1_beside": 1,
        "other": 0,
        "offset_unsized": 1,
    }
