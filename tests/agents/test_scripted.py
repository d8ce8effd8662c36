"""The scripted policy's variants (agents.scripted): the plain baseline, the investigating one, the huddling one."""

import numpy as np
import pytest

from agents.scripted import INVESTIGATE_BELOW, VARIANTS, ScriptedPolicy, make_scripted
from coopfdi_env.task import make_task_parallel_env, obs_layout

LAY = obs_layout(3)


def _obs(p0: float, leader: int, sonar: float = 2.5, probe_state: int = 0) -> np.ndarray:
    """A task observation with no peer in view: P(H0) = p0, the rest on hypothesis ``leader``."""
    obs = np.zeros(LAY["all"].stop, np.float32)
    obs[4] = sonar
    p = np.full(8, 1e-4)
    p[0], p[leader] = p0, 1.0 - p0 - 6e-4
    obs[LAY["probabilities"]] = p
    obs[LAY["probe"].start + probe_state] = 1.0  # idle, running, collision, confirmed
    return obs


def _act(policy: ScriptedPolicy, obs: np.ndarray) -> np.ndarray:
    return policy.act(0, obs)


def test_the_variants_are_named_and_the_plain_one_is_the_default():
    from coopfdi_env.cli.rl import POLICIES

    assert list(VARIANTS) == ["scripted", "scripted-investigate", "scripted-huddle"] and set(VARIANTS) <= set(POLICIES)
    assert make_scripted().investigate_below is None and make_scripted().name == "scripted"
    inv = make_scripted("scripted-investigate", 3, seed=4)
    assert inv.investigate_below == INVESTIGATE_BELOW and inv.name == "scripted-investigate"
    huddle = make_scripted("scripted-huddle", 3, seed=4)
    assert huddle.investigate_below == INVESTIGATE_BELOW and huddle.meeting_kind == "huddle"
    assert type(huddle.meeting).__name__ == "HuddlePolicy" and type(inv.meeting).__name__ == "MeetingPolicy"
    with pytest.raises(
        ValueError, match="scripted variant: expected one of scripted, scripted-investigate, scripted-huddle, got 'x'"
    ):
        make_scripted("x")


@pytest.mark.parametrize("leader", [1, 2])
def test_a_suspected_slip_makes_the_investigating_robot_drive_straight(leader):
    plain, inv = ScriptedPolicy(3, seed=0), make_scripted("scripted-investigate", seed=0)
    obs = _obs(0.5, leader)
    meeting = _act(plain, obs)
    assert meeting[0] != meeting[1]  # no peer in view: the plain robot scans on the spot
    assert np.array_equal(_act(inv, obs), [1.0, 1.0, -1.0])  # straight ahead, no probe before the alarm
    assert np.array_equal(_act(inv, _obs(0.5, leader, sonar=0.4)), [-1.0, -1.0, -1.0])  # back, near a wall


@pytest.mark.parametrize(
    "obs",
    [_obs(0.97, 1), _obs(0.5, 3), _obs(0.5, 5), _obs(0.5, 6), _obs(0.5, 1, probe_state=3)],
    ids=[
        "P(H0) above the level",
        "a stuck wheel leads",
        "both wheels stuck lead",
        "an encoder leads",
        "a probe confirmed",
    ],
)
def test_otherwise_the_investigating_robot_acts_as_the_plain_one(obs):
    plain, inv = ScriptedPolicy(3, seed=0), make_scripted("scripted-investigate", seed=0)
    assert np.array_equal(_act(inv, obs), _act(plain, obs))


def test_the_alarm_still_starts_a_probe_while_investigating():
    inv = make_scripted("scripted-investigate", seed=0)
    acts = [_act(inv, _obs(0.001, 1)) for _ in range(3)]
    assert [a[2] for a in acts] == [-1.0, -1.0, 1.0]  # the alarm: P(H0) < 0.01 for 3 steps
    assert np.array_equal(acts[0][:2], [1.0, 1.0]) and np.array_equal(acts[2][:2], [0.5, 0.5])
    running = _act(inv, _obs(0.001, 1, probe_state=1))
    assert np.array_equal(running, [0.5, 0.5, -1.0])  # the probe runs: drive ahead, no new request


def test_an_investigating_team_confirms_a_slip():
    env = make_task_parallel_env(max_cycles=150)
    policy = make_scripted("scripted-investigate", seed=3)
    obs, _ = env.reset(seed=3, options={"faults": [{"agent": "robot_2", "fault": "left_wheel_slip", "onset_s": 2.0}]})
    while env.agents:
        obs, *_ = env.step(policy(obs))
    rec = env.records[2]
    assert rec.correct and rec.isolated == "left_wheel_slip" and rec.probes >= 1
    assert all(env.records[i].correct for i in (0, 1))  # healthy, nothing diagnosed


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (
            {"investigate_below": 0.005},
            r"investigate_below: expected None or a P\(H0\) level in \(0.01, 1\), got 0.005",
        ),
        ({"investigate_below": 1.0}, r"investigate_below: expected None or a P\(H0\) level in \(0.01, 1\), got 1.0"),
        ({"investigate_below": "0.9"}, "investigate_below: expected None or a P"),
        ({"investigate_below": True}, "investigate_below: expected None or a P"),
        ({"investigate_speed": 0.0}, r"investigate_speed: expected a wheel command in \(0, 1\], got 0.0"),
        ({"investigate_speed": 1.5}, r"investigate_speed: expected a wheel command in \(0, 1\], got 1.5"),
    ],
)
def test_bad_investigation_settings_are_clear_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ScriptedPolicy(3, **kwargs)


def test_one_wheel_puts_the_turn_on_the_working_wheel():
    from coopfdi_env.control.steering import one_wheel

    p = np.full(8, 1e-4)
    p[0] = 1.0 - 7e-4
    wheels = np.array([0.5, 0.1], np.float32)  # ahead, turning counter-clockwise
    assert one_wheel(wheels, p) is wheels  # no stuck wheel: unchanged
    right_stuck, left_stuck = p[[3, 1, 2, 0, 4, 5, 6, 7]], p[[4, 1, 2, 3, 0, 5, 6, 7]]  # P(H3), P(H4) lead
    # right stuck: the left wheel turns the robot as the pair would (yaw ~ right - left), backward
    assert one_wheel(wheels, right_stuck) == pytest.approx([0.0, -0.4])
    assert one_wheel(wheels, left_stuck) == pytest.approx([0.4, 0.0])
    assert one_wheel(np.array([1.0, -1.0], np.float32), left_stuck) == pytest.approx([1.0, 0.0])  # clipped


def test_a_robot_with_a_stuck_wheel_still_turns_to_meet():
    """Closed loop, scripted-huddle with and without stuck steering: robot_0's right wheel sticks at
    1 s; spread over both wheels its turns are too slow to face a partner (1 meeting in 5 seeded
    episodes when written), on the working wheel alone it meets in most of them (4 of 5)."""
    env = make_task_parallel_env()
    fault = [{"agent": "robot_0", "fault": "right_wheel_stuck", "onset_s": 1.0}]
    met = {}
    for steer in (False, True):
        kw = {**VARIANTS["scripted-huddle"], "stuck_steering": steer}
        met[steer] = 0
        for seed in range(5):
            policy = ScriptedPolicy(3, seed=seed, **kw)
            policy.reset(seed)
            obs, _ = env.reset(seed=seed, options={"faults": fault})
            while env.agents:
                obs, *_ = env.step(policy(obs))
            assert env.records[0].correct  # layer 1 isolates the stuck wheel either way
            met[steer] += env.records[0].meetings > 0
    assert met[True] >= 3 and met[True] > met[False], met


def test_bad_meeting_settings_are_clear_errors():
    from coopfdi_env.control.huddle import HuddleParams

    with pytest.raises(TypeError, match="stuck_steering: expected a bool, got int"):
        ScriptedPolicy(3, stuck_steering=1)
    with pytest.raises(ValueError, match="huddle_params: only with meeting='huddle', got meeting='nearest'"):
        ScriptedPolicy(3, huddle_params=HuddleParams())
    with pytest.raises(TypeError, match="params: expected a MeetingParams or None, got dict"):
        ScriptedPolicy(3, meeting_params={"approach_gain": 4.0})
