"""The scheduled meeting behaviour (coopfdi_env.control.huddle): the schedule, the approach, the rocking, a team."""

import itertools

import numpy as np
import pytest

from agents.scripted import ScriptedPolicy, make_scripted
from coopfdi_env.control.huddle import HuddleParams, HuddlePolicy, round_robin
from coopfdi_env.task import make_task_parallel_env


def _core(peers: dict[int, tuple[float, float]] | None = None, sonar: float = 2.5, compass: float = 90.0) -> np.ndarray:
    """Robot 0's core observation (3 robots): {peer k: (bearing deg, camera range m)} in view, the sonar, the compass."""
    obs = np.zeros(11, np.float32)
    obs[3], obs[4] = compass, sonar
    for k, (bearing, range_m) in (peers or {}).items():
        obs[5 + 3 * k], obs[6 + 3 * k], obs[7 + 3 * k] = 1.0, bearing, range_m
    return obs


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_the_round_robin_meets_every_pair_once_and_nobody_twice_in_a_round(n):
    rounds = round_robin(n)
    pairs = [p for r in rounds for p in r]
    assert sorted(pairs) == list(itertools.combinations(range(n), 2))
    for r in rounds:
        robots = [i for p in r for i in p]
        assert len(robots) == len(set(robots)) and len(r) == n // 2


def test_each_robot_has_one_partner_per_slot_and_the_idle_one_seeks_the_next():
    policy = HuddlePolicy(3, seed=0)
    assert round_robin(3) == [[(1, 2)], [(0, 2)], [(0, 1)]]
    assert [policy.partner(0, s) for s in range(4)] == [None, 2, 1, None]
    policy.act(0, _core({0: (20.0, 1.0)}))  # robot 0, idle in slot 0, sees peer 0 (robot 1) and aims at robot 2
    assert policy.target[0] == 2


def test_a_robot_approaches_faces_and_then_rocks_in_place():
    h = HuddleParams(slot_steps=40, rock_speed=0.6, rock_steps=5, rock_facing=True)  # rocks facing its partner
    policy = HuddlePolicy(3, huddle=h, done=lambda i, j: False, seed=0)
    policy.steps[0] = h.slot_steps  # slot 1: robot 0 meets robot 2, its peer 1
    far = policy.act(0, _core({1: (3.0, 1.7)}, sonar=0.1))  # the sonar's reading plays no part
    assert far[0] > far[1] > 0 and far[0] - far[1] == pytest.approx(2 * 3.0 / 40)  # ahead, turning toward it
    assert (far[0] + far[1]) / 2 == pytest.approx(policy.p.speed)  # far: at full approach speed
    gap = policy.p.distance_m  # both robots of the pair drive to the same gap, by the camera's range
    near = policy.act(0, _core({1: (3.0, gap + 0.2)}))
    assert near[0] == -near[1] and near[0] > 0  # at the gap: turns to face the peer, counter-clockwise
    rock = [policy.act(0, _core({1: (0.5, gap + 0.2)})) for _ in range(8)]
    assert [float(a[0]) for a in rock] == pytest.approx([-0.6, -0.6, -0.6, 0.6, 0.6, 0.6, 0.6, 0.6])  # steps 43-50
    assert all(a[0] == a[1] for a in rock)  # straight: the heading and the bearing stay
    # its partner, robot 2 (higher index), rocks in step with it: ahead while robot 0 backs, so the gap stays
    policy.steps[2] = h.slot_steps + 2
    policy.target[2] = None
    partner = [policy.act(2, _core({0: (0.5, gap + 0.2)})) for _ in range(8)]
    assert [float(a[0]) for a in partner[1:]] == pytest.approx([-x for x in [float(a[0]) for a in rock[1:]]])


def test_after_the_meeting_the_robot_rocks_until_the_next_slot_and_then_turns_to_the_next_partner():
    met = {"now": False}
    policy = HuddlePolicy(3, done=lambda i, j: met["now"] and j == 2, seed=0)
    policy.steps[0] = 40  # slot 1: partner robot 2
    policy.act(0, _core({1: (0.5, 0.4)}))
    met["now"] = True
    a = policy.act(0, _core({1: (0.5, 0.4)}))
    met["now"] = False
    assert policy.finished[0] and policy.holds_completed[0] == 1 and a[0] == a[1]
    for _ in range(79 - policy.steps[0]):
        a = policy.act(0, _core({1: (0.5, 0.4)}))
        assert a[0] == a[1]  # rocking, whatever the peer does
    policy.act(0, _core(compass=90.0))  # step 80, the last of slot 1
    # slot 2: partner robot 1 (peer 0), last seen nowhere: the robot spins to look for it
    turn = policy.act(0, _core(compass=90.0))
    assert policy.target[0] == 1 and turn[0] == -turn[1] and abs(turn[0]) == pytest.approx(0.5)


def test_a_robot_turns_toward_where_the_team_last_placed_its_partner():
    """The team's picture: robot 0 saw robot 1 at -20 deg while heading 100 (so at 80 deg in the
    compass frame, 1.5 m off); out of view later, it turns toward that direction the short way."""
    policy = HuddlePolicy(3, seed=0)
    policy.steps[0] = 80  # slot 2: partner robot 1 (peer 0)
    quiet = [_core(compass=0.0), _core(compass=0.0)]  # robots 1 and 2 see nobody
    policy.observe_team([_core({0: (-20.0, 1.5)}, compass=100.0), *quiet])
    policy.act(0, _core({0: (-20.0, 1.5)}, compass=100.0))
    policy.observe_team([_core(compass=170.0), *quiet])
    right = policy.act(0, _core(compass=170.0))  # now heading 170: robot 1 is 90 deg clockwise
    assert right[0] < 0 < right[1]
    policy.observe_team([_core(compass=10.0), *quiet])
    left = policy.act(0, _core(compass=10.0))  # heading 10: 70 deg counter-clockwise
    assert left[0] > 0 > left[1]
    fresh = HuddlePolicy(3, seed=0)  # never placed: it explores, scanning on the spot
    fresh.steps[0] = 80
    scan = fresh.act(0, _core(compass=170.0))
    assert scan[0] == -scan[1] and abs(scan[0]) == pytest.approx(fresh.p.scan_turn)


@pytest.mark.parametrize(
    "kwargs,error,match",
    [
        ({"slot_steps": 0}, ValueError, r"HuddleParams.slot_steps: expected a finite value > 0, got 0"),
        ({"slot_steps": 4.5}, TypeError, "HuddleParams.slot_steps: expected an int, got float 4.5"),
        ({"rock_speed": -0.1}, ValueError, r"HuddleParams.rock_speed: expected a finite value >= 0, got -0.1"),
        ({"rock_speed": 1.5}, ValueError, r"HuddleParams.rock_speed: expected a wheel command <= 1, got 1.5"),
        ({"clear_m": float("nan")}, ValueError, "HuddleParams.clear_m: expected a finite value > 0"),
        ({"slot_steps": True}, TypeError, "HuddleParams.slot_steps: expected an int, got bool"),
        ({"rock_facing": 1}, TypeError, "HuddleParams.rock_facing: expected a bool, got int"),
    ],
)
def test_bad_settings_are_clear_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        HuddleParams(**kwargs)


def test_bad_arguments_are_clear_errors():
    with pytest.raises(TypeError, match="huddle: expected a HuddleParams or None, got dict"):
        HuddlePolicy(3, huddle={"slot_steps": 10})
    with pytest.raises(ValueError, match="n_agents: expected an int >= 2"):
        HuddlePolicy(1)
    with pytest.raises(ValueError, match="meeting: expected one of nearest, huddle, got 'circle'"):
        ScriptedPolicy(3, meeting="circle")


def test_no_rocking_holds_still():
    policy = HuddlePolicy(3, huddle=HuddleParams(rock_speed=0.0), seed=0)
    policy.steps[0] = 40
    policy.act(0, _core({1: (9.0, 1.0)}))
    gap = policy.p.distance_m
    assert np.array_equal(policy.act(0, _core({1: (0.5, gap + 0.2)})), [0.0, 0.0])


def test_without_rock_facing_it_holds_still_at_its_partner_and_rocks_after_the_meeting():
    done = {"now": False}
    policy = HuddlePolicy(3, huddle=HuddleParams(rock_facing=False), done=lambda i, j: done["now"], seed=0)
    policy.steps[0] = 40  # slot 1: robot 0 meets robot 2, its peer 1
    gap = policy.p.distance_m
    facing = [policy.act(0, _core({1: (0.5, gap + 0.2)})) for _ in range(6)]
    assert all(np.array_equal(a, [0.0, 0.0]) for a in facing)  # arrived: still, so the partner can close in
    done["now"] = True
    after = [policy.act(0, _core({1: (0.5, gap + 0.2)})) for _ in range(6)]
    assert any(a[0] != 0.0 for a in after) and all(a[0] == a[1] for a in after)  # met: rocks straight


def test_a_brisker_approach_gain_closes_the_last_centimetres_faster():
    from coopfdi_env.control.meeting import MeetingParams

    gap = MeetingParams().distance_m + 0.05
    slow, brisk = (HuddlePolicy(3, params=MeetingParams(approach_gain=g), seed=0) for g in (1.5, 4.0))
    for policy in (slow, brisk):
        policy.steps[0] = 40
    a, b = slow.act(0, _core({1: (0.0, gap + 0.2)})), brisk.act(0, _core({1: (0.0, gap + 0.2)}))
    assert a == pytest.approx([0.08, 0.08]) and b == pytest.approx([0.2, 0.2])  # max(0.08, gain x 0.05 m)


def test_a_huddling_team_meets_and_isolates_a_sonar_offset():
    """One seeded episode, as an example: both meeting behaviours meet several times in 30 s, and the
    huddling team isolates and sizes a sonar offset (the figures over the validation episodes are in
    docs/rl_baseline.md)."""
    faults = [{"agent": "robot_1", "fault": "sonar_offset", "onset_s": 2.0, "magnitude": 0.2}]
    env = make_task_parallel_env()
    meetings = {}
    for variant in ("scripted-investigate", "scripted-huddle"):
        policy = make_scripted(variant, seed=1)
        policy.reset(1)
        obs, _ = env.reset(seed=1, options={"faults": faults})
        while env.agents:
            obs, *_ = env.step(policy(obs))
        meetings[variant] = sum(r.meetings for r in env.records) // 2
        rec = env.records[1]
    assert min(meetings.values()) >= 4, meetings
    assert rec.correct and rec.sensors["sonar"] == {
        "status": "faulty",
        "kind": "offset",
        "magnitude": pytest.approx(0.2, abs=0.03),
    }
    assert all(env.records[i].correct for i in (0, 2))  # healthy: every sensor ends ok
