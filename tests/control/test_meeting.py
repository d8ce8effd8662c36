"""Meetings in the simulator: meeting poses, teleporting, and the scripted MeetingPolicy (closed loop)."""

import math

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.control.meeting import MeetingParams, MeetingPolicy
from coopfdi_env.sim.config import ArenaParams, NoiseParams, RobotParams
from coopfdi_env.sim.world import Layout, meeting_poses, pose_is_free
from coopfdi_env.wrappers import ContinuousFDI, CooperativeFDI, find_diagnoser

OPEN = ArenaParams(n_obstacles=0)
SILENT = NoiseParams(0.0, 0.0, 0.0, 0.0, 0.0)
ROBOT = RobotParams()
PLANTS = ["pymunk", "kinematic"]


def _rest(env):
    return {a: np.zeros(2, np.float32) for a in env.possible_agents}


# ------------------------------------------------------------------------------------------
# meeting_poses
# ------------------------------------------------------------------------------------------


def test_meeting_poses_are_valid_and_face_each_other():
    """200 draws, noise-free sensors: a valid reset option, the gap is what both sonars read,
    the misalignment is the bearing each sees its partner at, the third robot is out of view."""
    env = coopfdi_env.parallel_env(noise=SILENT, arena=OPEN)
    rng = np.random.default_rng(0)
    for k in range(200):
        pair = [(0, 1), (1, 2), (0, 2)][k % 3]
        gap = float(rng.uniform(0.3, 1.2))
        poses = meeting_poses(rng, pair, gap, OPEN, ROBOT, misalignment_deg=1.0)
        assert set(poses) == {"robot_0", "robot_1", "robot_2"}
        assert all(0.0 <= h < 360.0 for _, _, h in poses.values())
        env.reset(seed=k, options={"faults": [], "poses": poses})  # raises if any pose overlaps
        m = env.unwrapped.sim.last
        i, j = pair
        third = 3 - i - j
        for a, b in ((i, j), (j, i)):
            assert m.sonar_m[a] == pytest.approx(gap, abs=0.003)
            assert m.visible[a, b] and abs(m.bearing_deg[a, b]) <= 1.0 + 1e-9
            assert not m.visible[a, third]
        (xi, yi, _), (xj, yj, _) = poses[f"robot_{i}"], poses[f"robot_{j}"]
        assert math.hypot(xj - xi, yj - yi) == pytest.approx(gap + 2 * ROBOT.body_radius_m)


def test_meeting_poses_avoid_the_pillars_of_the_episode():
    env = CooperativeFDI(coopfdi_env.parallel_env(noise=SILENT))
    rng = np.random.default_rng(1)
    for seed in range(30):
        env.reset(seed=seed, options={"faults": []})
        sim = env.unwrapped.sim
        assert sim.layout.obstacles  # the default arena draws pillars
        poses = meeting_poses(rng, (0, 2), 1.2, sim.arena, sim.robot, layout=sim.layout)
        env.unwrapped.sim.teleport(poses)  # raises on an overlap
        *_, infos = env.step(_rest(env))
        m = sim.last
        assert m.sonar_m[0] == pytest.approx(1.2, abs=0.003) and m.sonar_m[2] == pytest.approx(1.2, abs=0.003)
        assert all(pose_is_free(x, y, [], sim.layout, sim.arena, sim.robot) for x, y, _ in poses.values())


def test_meeting_poses_repeatable_and_general():
    a = meeting_poses(np.random.default_rng(5), (1, 2), 0.8, OPEN, ROBOT)
    b = meeting_poses(np.random.default_rng(5), (1, 2), 0.8, OPEN, ROBOT)
    assert a == b
    four = meeting_poses(np.random.default_rng(5), (3, 0), 0.5, OPEN, ROBOT, n_robots=4)
    assert set(four) == {"robot_0", "robot_1", "robot_2", "robot_3"}
    fixed = ArenaParams(obstacles=((2.0, 2.0, 0.3),))
    poses = meeting_poses(np.random.default_rng(6), (0, 1), 1.0, fixed, ROBOT)
    layout = Layout(fixed.obstacles)
    assert all(pose_is_free(x, y, [], layout, fixed, ROBOT) for x, y, _ in poses.values())


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        (dict(pair=(1, 1)), ValueError, r"pair: expected two different robot indices in \[0, 3\), got \(1, 1\)"),
        (dict(pair=(0, 3)), ValueError, r"pair: expected two different robot indices"),
        (dict(pair=5), TypeError, r"pair: expected two robot indices"),
        (dict(distance_m=0.0), ValueError, r"distance_m: expected a gap in \(0, 3.0\) m, got 0.0"),
        (dict(distance_m=3.5), ValueError, r"distance_m: expected a gap"),
        (dict(misalignment_deg=8.0), ValueError, r"misalignment_deg: expected a value in \[0, 7.5\)"),
        (dict(arena=ArenaParams()), ValueError, r"draws its pillars from each episode's seed; pass layout="),
        (dict(layout=((1.0, 1.0, 0.2),)), TypeError, r"layout: expected a Layout"),
        (dict(robot="small"), TypeError, r"robot: expected a RobotParams"),
        (dict(n_robots=1), ValueError, r"n_robots: expected an int >= 2"),
    ],
)
def test_meeting_poses_bad_arguments(kwargs, exc, match):
    args = dict(pair=(0, 1), distance_m=0.6, arena=OPEN, robot=ROBOT)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        meeting_poses(np.random.default_rng(0), **args)


def test_meeting_poses_gives_up_clearly():
    tiny = ArenaParams(width_m=1.0, height_m=1.0, n_obstacles=0)
    with pytest.raises(ValueError, match="found no placement for pair"):
        meeting_poses(np.random.default_rng(0), (0, 1), 0.9, tiny, ROBOT, max_attempts=50)


# ------------------------------------------------------------------------------------------
# teleport
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("plant", PLANTS)
def test_teleport_moves_robots_in_the_running_episode(plant):
    env = CooperativeFDI(coopfdi_env.parallel_env(plant=plant, noise="paper_layer2", arena=OPEN))
    env.reset(
        seed=3, options={"faults": [{"agent": "robot_0", "fault": "compass_offset", "onset_s": 0.0, "magnitude": 3.0}]}
    )
    sim, diag = env.unwrapped.sim, find_diagnoser(env)
    rng = np.random.default_rng(3)
    for _ in range(5):  # the robots drive about; the episode and the fault go on
        env.step({a: np.array([0.8, 0.2], np.float32) for a in env.agents})
    for step, pair in enumerate([(0, 1), (1, 2), (0, 2)]):
        poses = meeting_poses(rng, pair, 0.2, OPEN, ROBOT)
        env.unwrapped.sim.teleport(poses)
        for _ in range(diag.n_readings):
            *_, infos = env.step(_rest(env))
        target = np.array([(x, y, math.radians(h)) for x, y, h in poses.values()])
        assert np.allclose(sim.plant.pose[:, :2], target[:, :2], atol=1e-6)
        assert np.allclose(np.cos(sim.plant.pose[:, 2] - target[:, 2]), 1.0, atol=1e-9)
        assert len(diag.meetings) == step + 1 and diag.meetings[-1].robots == pair
    assert sim.step_count == 5 + 3 * diag.n_readings and sim.time_s > 0  # no reset happened
    assert infos["robot_0"]["fdi"]["cooperative"]["compass"]["status"] == "faulty"
    assert infos["robot_0"]["fdi"]["cooperative"]["compass"]["magnitude"] == pytest.approx(3.0, abs=0.3)


@pytest.mark.parametrize("plant", PLANTS)
def test_teleport_refuses_overlaps_and_changes_nothing(plant):
    env = coopfdi_env.parallel_env(plant=plant, arena=OPEN)
    with pytest.raises(ValueError, match="call reset"):
        env.unwrapped.sim.teleport({})
    env.reset(seed=0)
    before = env.unwrapped.sim.plant.pose.copy()
    x, y, _ = before[1]
    with pytest.raises(ValueError, match="robot_0 at .* would overlap a wall, a pillar or a robot"):
        env.unwrapped.sim.teleport({"robot_0": (x + 0.05, y, 0.0)})
    with pytest.raises(ValueError, match="would overlap"):
        env.unwrapped.sim.teleport({"robot_2": (0.05, 2.0, 0.0)})
    with pytest.raises(ValueError, match="unknown agent 'robot_7'"):
        env.unwrapped.sim.teleport({"robot_7": (1.0, 1.0, 0.0)})
    with pytest.raises(TypeError, match=r"poses\['robot_0'\]: expected \(x_m, y_m, heading_deg\)"):
        env.unwrapped.sim.teleport({"robot_0": (1.0, 1.0)})
    with pytest.raises(ValueError, match="finite"):
        env.unwrapped.sim.teleport({"robot_0": (1.0, math.nan, 0.0)})
    assert np.array_equal(env.unwrapped.sim.plant.pose, before)
    env.step(_rest(env))


def test_find_diagnoser_through_a_wrapper_stack():
    inner = CooperativeFDI(coopfdi_env.parallel_env())
    stack = ContinuousFDI(inner)
    assert find_diagnoser(stack) is find_diagnoser(inner)
    with pytest.raises(TypeError, match="expected an env wrapped in CooperativeFDI"):
        find_diagnoser(ContinuousFDI(coopfdi_env.parallel_env()))


# ------------------------------------------------------------------------------------------
# MeetingPolicy, closed loop through the env and the wrapper
# ------------------------------------------------------------------------------------------


def _closed_loop(seed, steps, n_robots=3, arena=OPEN, faults=(), callback=True, until_all_pairs=True):
    """Run MeetingPolicy; returns (step of the first completed meeting, step when every pair had met, diag)."""
    env = CooperativeFDI(
        coopfdi_env.parallel_env(n_robots=n_robots, noise="paper_layer2", arena=arena, max_cycles=steps)
    )
    diag = find_diagnoser(env)
    done = (lambda i, j: any(set(m.robots) == {i, j} for m in diag.last_meetings)) if callback else None
    policy = MeetingPolicy(n_agents=n_robots, seed=seed, done=done)
    obs, _ = env.reset(seed=seed, options={"faults": list(faults)})
    first = every = None
    pairs = set()
    for t in range(1, steps + 1):
        obs, *_ = env.step(policy(obs))
        if diag.last_meetings and first is None:
            first = t
        pairs.update(m.robots for m in diag.last_meetings)
        if len(pairs) == n_robots * (n_robots - 1) // 2:
            every = t
            if until_all_pairs:
                break
    return first, every, diag


@pytest.mark.parametrize("seed", range(5))
def test_policy_brings_two_robots_into_a_completed_meeting(seed):
    """Two robots from random poses in the open pymunk arena: a completed meeting within 30 s
    (measured when written, seeds 0-9: 3-20 s)."""
    first, _, diag = _closed_loop(seed, 300, n_robots=2)  # the episode ends at 300 steps
    assert first is not None
    (m,) = diag.meetings[:1]
    assert m.robots == (0, 1) and all(r.passed for r in m.reports)  # healthy sensors agree


def test_policy_meets_among_the_pillars():
    """The default arena (pillars drawn from the seed): a first meeting within 40 s (measured: 2-19 s)."""
    for seed in range(5):
        first, _, _ = _closed_loop(seed, 400, arena=ArenaParams(), until_all_pairs=False)
        assert first is not None, seed


@pytest.mark.slow
def test_policy_rotates_the_pairs():
    """Three robots: every pair has met within 80 s (measured for seeds 0-9: 13-72 s), the healthy
    sensors passing every test. Without the completion callback (holding for hold_steps) a robot
    counts an unanswering peer as met, and a tight triangle can cycle through two pairs (seed 4:
    robots 1 and 2 never meet in 130 s); every robot still meets a peer within 60 s (measured for
    seeds 0-9: 9-18 s)."""
    for seed in range(5):
        _, every, diag = _closed_loop(seed, 800)
        assert every is not None, seed
        assert all(r.passed for m in diag.meetings for r in m.reports), seed
        _, _, diag = _closed_loop(seed, 600, callback=False, until_all_pairs=False)
        assert {r for m in diag.meetings for r in m.robots} == {0, 1, 2}, seed
        assert all(r.passed for m in diag.meetings for r in m.reports), seed


@pytest.mark.parametrize("fault,magnitude", [("sonar_stuck", 2.5), ("sonar_stuck", 0.3), ("sonar_offset", 0.4)])
def test_policy_still_meets_with_a_faulty_sonar(fault, magnitude):
    """The policy steers by the camera's range, not by the sonar under test: with that sonar faulty
    (stuck far, stuck near, offset) it gets to a meeting as with a healthy one."""
    faults = [{"agent": "robot_0", "fault": fault, "onset_s": 0.0, "magnitude": magnitude}]
    met = 0
    for seed in range(3):
        first, _, diag = _closed_loop(seed, 400, n_robots=2, faults=faults, until_all_pairs=False)
        met += first is not None
    assert met == 3, (fault, magnitude)


def test_policy_is_deterministic_and_reads_its_own_observation_only():
    env = coopfdi_env.parallel_env(arena=OPEN)
    obs, _ = env.reset(seed=2)
    a, b = MeetingPolicy(seed=2), MeetingPolicy(seed=2)
    for _ in range(100):
        act_a, act_b = a(obs), b(obs)
        assert all(np.array_equal(act_a[k], act_b[k]) for k in act_a)
        assert all(act.dtype == np.float32 and act.shape == (2,) and np.all(np.abs(act) <= 1) for act in act_a.values())
        obs, *_ = env.step(act_a)
    # it acts on an observation alone, and on wrapped observations (which only append features)
    wrapped = CooperativeFDI(coopfdi_env.parallel_env(arena=OPEN), observe=True)
    obs, _ = wrapped.reset(seed=2)
    assert set(MeetingPolicy(seed=2)(obs)) == set(wrapped.possible_agents)


def test_policy_bad_arguments():
    with pytest.raises(ValueError, match="n_agents: expected an int >= 2"):
        MeetingPolicy(n_agents=1)
    with pytest.raises(ValueError, match=r"MeetingParams.distance_m: expected a finite value > 0, got -0.2"):
        MeetingParams(distance_m=-0.2)
    with pytest.raises(
        ValueError, match=r"MeetingParams.distance_tol_m: expected less than distance_m \(0.18\), got 0.3"
    ):
        MeetingParams(distance_tol_m=0.3)
    with pytest.raises(TypeError, match=r"MeetingParams.hold_steps: expected an int, got float 2.5"):
        MeetingParams(hold_steps=2.5)
    with pytest.raises(ValueError, match=r"MeetingParams.speed: expected a finite value > 0, got -0.2"):
        MeetingParams(speed=-0.2)
    with pytest.raises(TypeError, match="params: expected a MeetingParams or None, got dict"):
        MeetingPolicy(params={"distance_m": 0.2})
    with pytest.raises(TypeError, match="done: expected a callable"):
        MeetingPolicy(done=True)


def test_the_approach_passes_a_peer_in_the_way():
    """Robot 0 approaches robot 2 (gap 1.0 m, bearing 0); robot 1 stands nearer, just left of the
    line: robot 0 steers right of it, at most detour_deg off; robot 1 off the line (or farther
    than the target) changes nothing."""
    policy = MeetingPolicy(seed=0)
    p = policy.p
    aim = policy._aim({2: (0.0, 1.0), 1: (3.0, 0.3)}, 2)
    assert -p.detour_deg <= aim < 0.0
    assert aim == -p.detour_deg  # a disc 0.5 m off needs asin(0.25 / 0.5) - 3 = 27 deg: capped
    assert policy._aim({2: (0.0, 1.0), 1: (-3.0, 0.3)}, 2) == p.detour_deg  # right of the line: pass on its left
    assert policy._aim({2: (0.0, 1.0), 1: (40.0, 0.3)}, 2) == 0.0  # clear of the line
    assert policy._aim({2: (0.0, 0.5), 1: (1.0, 0.9)}, 2) == 0.0  # beyond the target


# ------------------------------------------------------------------------------------------
# What the team shares: the picture, a partner that cannot turn, exploring
# ------------------------------------------------------------------------------------------


def _row(compass, seen=(), right=0.0, left=0.0, sonar=2.0, n=3):
    """A core observation row: {peer k: (bearing, range)} in ``seen``."""
    row = [right, left, 0.0, compass, sonar] + [0.0] * (3 * (n - 1))
    for k, (bearing, range_m) in dict(seen).items():
        row[5 + 3 * k : 8 + 3 * k] = [1.0, bearing, range_m]
    return row


def test_the_picture_places_peers_by_sightings_relays_and_odometry():
    from coopfdi_env.control.team import TeamPicture

    pic = TeamPicture(3)
    # robot 0 (heading 90) sees robot 1 1 m ahead and robot 2 at +90 deg, 2 m: 1 and 2 learn of each other
    pic.update([_row(90.0, {0: (0.0, 1.0), 1: (90.0, 2.0)}), _row(10.0), _row(20.0)])
    assert pic.vector(0, 1) == pytest.approx((0.0, 1.0), abs=1e-9) and pic.vector(1, 0) == pytest.approx(
        (0.0, -1.0), abs=1e-9
    )
    assert pic.vector(1, 2) == pytest.approx((-2.0, -1.0), abs=1e-9)  # through robot 0's two sightings
    b, d, age = pic.locate(1, 2)  # robot 1 heads 10 deg
    assert d == pytest.approx(math.hypot(2.0, 1.0)) and age == 0
    assert b == pytest.approx((math.degrees(math.atan2(-1.0, -2.0)) - 10.0 + 180.0) % 360.0 - 180.0)
    # robot 1 drives 10 steps at 5 rad/s heading 10 deg: 0.15 m along it, the vectors follow
    for k in range(10):
        noisy = 0.01 * (k + 1)  # compass noise: no reading repeats to the bit
        pic.update([_row(90.0 + noisy), _row(10.0 - noisy, right=5.0, left=5.0), _row(20.0 + noisy)])
    step = 0.03 * 5.0 * 0.1 * 10
    along = (step * math.cos(math.radians(10.0)), step * math.sin(math.radians(10.0)))
    assert pic.vector(0, 1) == pytest.approx((along[0], 1.0 + along[1]), abs=1e-3)  # the headings have noise
    assert pic.locate(0, 1)[2] == 10 and pic.locate(0, 1, max_age=5) is None


def test_a_frozen_compass_turns_by_the_wheels_and_is_not_shared():
    from coopfdi_env.control.team import TeamPicture

    pic = TeamPicture(3)
    pic.update([_row(40.0), _row(100.0), _row(200.0)])
    for k in range(5):  # robot 0's compass reads 123.0 to the bit, while its wheels turn it left
        noisy = 0.01 * (k + 1)  # the others' readings have noise
        pic.update([_row(123.0, {0: (0.0, 1.0)}, right=2.0, left=-2.0), _row(100.0 + noisy), _row(200.0 - noisy)])
    assert not pic.compass_ok[0] and pic.compass_ok[1]
    turn = math.degrees(0.03 * 4.0 / 0.16 * 0.1)  # per step
    # from the last reading before the repeats (40 deg), by the wheels: the jump to 123 is not believed
    assert pic.heading(0) == pytest.approx(40.0 + 5 * turn)
    assert pic.vector(0, 1) is not None  # its own sighting serves it
    assert pic.vector(1, 0) is None  # but the others take none of a frame they do not share


def test_a_partner_that_cannot_turn_is_met_at_its_front():
    """Robot 1 has both wheels stuck, facing east; robot 0 starts beside or behind it, out of its
    camera's view. Told that robot 1 cannot turn, robot 0 drives round to its front and in along its
    axis until both cameras see each other squarely: a completed meeting, for every start."""
    from coopfdi_env.control.team import CAPABLE, Capability

    stuck = [{"agent": "robot_1", "fault": "both_wheels_stuck", "onset_s": 0.0}]
    caps = [CAPABLE, Capability(drives=False, turns=False)]
    starts = [(1.6, 2.6, -60.0), (1.3, 1.7, 30.0), (2.0, 1.5, 90.0), (1.5, 2.0, 0.0)]
    for k, start in enumerate(starts):
        env = CooperativeFDI(coopfdi_env.parallel_env(n_robots=2, noise="paper_layer2", arena=OPEN, max_cycles=400))
        diag = find_diagnoser(env)
        policy = MeetingPolicy(
            2, seed=k, done=lambda i, j, d=diag: any(set(m.robots) == {i, j} for m in d.last_meetings)
        )
        obs, _ = env.reset(seed=k, options={"faults": stuck, "poses": {"robot_0": start, "robot_1": (2.2, 2.0, 0.0)}})
        sent = None
        while env.agents and not diag.meetings:
            policy.observe_team([obs["robot_0"], obs["robot_1"]], caps, sent)
            acts = {a: policy.act(int(a[-1]), obs[a]) for a in env.agents}
            sent = [acts["robot_0"], acts["robot_1"]]
            obs, *_ = env.step(acts)
        assert diag.meetings, start


def test_robots_far_apart_find_each_other_by_exploring():
    """Two robots in opposite corners of the open arena, facing the walls, beyond each other's 3 m
    camera range: the scans and the legs toward open space bring them into a completed meeting
    within 40 s, for every seed."""
    for seed in range(3):
        env = CooperativeFDI(coopfdi_env.parallel_env(n_robots=2, noise="paper_layer2", arena=OPEN, max_cycles=400))
        diag = find_diagnoser(env)
        policy = MeetingPolicy(
            2, seed=seed, done=lambda i, j, d=diag: any(set(m.robots) == {i, j} for m in d.last_meetings)
        )
        poses = {"robot_0": (0.4, 0.4, 225.0), "robot_1": (3.6, 3.6, 45.0)}
        obs, _ = env.reset(seed=seed, options={"faults": [], "poses": poses})
        while env.agents and not diag.meetings:
            obs, *_ = env.step(policy(obs))
        assert diag.meetings, seed


def test_the_wander_ignores_a_sonar_it_cannot_trust():
    """A sonar stuck at a short reading: trusted, the wander spins away a few times, then drives
    ahead a while anyway; not trusted, it drives ahead at once."""
    from coopfdi_env.control.wander import WanderPolicy

    obs = np.zeros(11, np.float32)
    obs[4] = 0.2  # something ahead, always
    wander = WanderPolicy(1, seed=0, escape_after=3)
    acts = [wander.act(0, obs) for _ in range(120)]
    spinning = [a[0] == -a[1] for a in acts]
    assert spinning[0] and not all(spinning) and sum(not s for s in spinning) >= wander.escape_steps
    blind = WanderPolicy(1, seed=0, escape_after=3)
    assert blind.act(0, obs, sonar_trusted=False)[0] > 0 and blind.turning[0] == 0


@pytest.mark.parametrize("partner_bearing", [0.0, 20.0])
def test_a_pair_that_gets_no_test_at_the_sizing_gap_asks_no_more(partner_bearing):
    """Robot 0 asks for meetings at the sizing gap (its sonar read 0 m in a close meeting). Facing
    robot 1 squarely there while robot 1 faces it too, and no test completing for
    ``sizing_wait_steps`` (layer 2 sized the offset already and holds no test that far apart), it
    asks no more, and the pair meets at the close gap. A partner that does not face it (20 deg off)
    keeps the request open."""
    from coopfdi_env.control.huddle import HuddlePolicy

    policy = HuddlePolicy(2, seed=0)
    policy.sizing_left[0] = policy.p.sizing_meetings
    centre = policy.p.sizing_gap_m + 2.0 * policy.p.body_radius_m
    rows = [_row(0.0, {0: (0.0, centre)}, n=2), _row(180.0, {0: (partner_bearing, centre)}, n=2)]
    for step in range(2 * policy.p.sizing_wait_steps):
        policy.observe_team(rows)
        for i in range(2):
            policy.toward(i, 1 - i, policy.observe(i, rows[i]), rows[i])
        if step == policy.p.sizing_wait_steps - 2:
            assert policy.sizing_left[0] == policy.p.sizing_meetings  # not yet
    if partner_bearing == 0.0:
        assert policy.sizing_left == [0, 0] and policy.sized[0] == policy.p.sizing_meetings
        assert policy._pair_gap(0, 1) == (policy.p.distance_m, policy.p.distance_tol_m)
    else:
        assert policy.sizing_left[0] == policy.p.sizing_meetings


def test_an_obstructed_test_at_the_sizing_gap_sends_the_robot_round_its_partner():
    """Robot 0 asks for meetings at the sizing gap. A completed test there that robot 1's sonar
    finds obstructed (it reads well short of its camera's gap: layer 2 voids such a test) does not
    count: robot 0 circles robot 1 for ``sizing_relocate_steps`` (k times as many after the k-th,
    alternately either way) so the next test looks along another line, and after
    ``sizing_obstructed_max`` such tests it asks no more. An unobstructed test counts down."""
    from coopfdi_env.control.huddle import HuddlePolicy

    policy = HuddlePolicy(2, seed=0)
    p = policy.p
    policy.sizing_left[0] = p.sizing_meetings
    centre = p.sizing_gap_m + 2.0 * p.body_radius_m
    clear = _row(180.0, {0: (0.0, centre)}, sonar=p.sizing_gap_m, n=2)
    blocked = _row(180.0, {0: (0.0, centre)}, sonar=p.sizing_gap_m - 2.0 * p.obstruction_m, n=2)
    mine = _row(0.0, {0: (0.0, centre)}, sonar=0.3, n=2)
    turns = []
    for k in range(1, p.sizing_obstructed_max):
        policy.observe_team([mine, blocked])
        policy.completed(0, 1, mine)
        assert policy.sizing_left[0] == p.sizing_meetings and policy.relocate[0] == k * p.sizing_relocate_steps
        wheels = policy.toward(0, 1, policy.observe(0, mine), mine)
        turns.append(float(wheels[0] - wheels[1]))  # the partner dead ahead: first a turn of 90 deg
        policy.relocate[0] = 0
    assert all(abs(t) > 0 for t in turns) and turns[0] * turns[1] < 0  # alternately either way
    policy.observe_team([mine, blocked])
    policy.completed(0, 1, mine)
    assert policy.sizing_left[0] == 0 and policy.sized[0] == p.sizing_meetings  # asks no more

    fresh = HuddlePolicy(2, seed=0)
    fresh.sizing_left[0] = fresh.p.sizing_meetings
    fresh.observe_team([mine, clear])
    fresh.completed(0, 1, mine)
    assert fresh.sizing_left[0] == fresh.p.sizing_meetings - 1 and fresh.relocate[0] == 0 and fresh.sized[0] == 1


def test_the_way_to_the_front_of_a_partner_that_cannot_turn_goes_round_what_the_sonar_sees():
    """Robot 0 drives to the point in front of robot 1, which cannot turn and faces it 2 m away.
    With the way clear it drives straight at it; with its trusted sonar reading something 0.1 m
    ahead it turns off the line (a detour), instead of pushing into it."""
    from coopfdi_env.control.huddle import HuddlePolicy
    from coopfdi_env.control.team import CAPABLE, Capability

    caps = [CAPABLE, Capability(drives=False, turns=False)]
    wheels = {}
    for sonar in (2.0, 0.1):
        policy = HuddlePolicy(2, seed=0)
        rows = [_row(0.0, {0: (0.0, 2.0)}, sonar=sonar, n=2), _row(180.0, {0: (0.0, 2.0)}, n=2)]
        policy.observe_team(rows, caps)
        wheels[sonar] = policy.toward(0, 1, policy.observe(0, rows[0]), rows[0])
    assert wheels[2.0][0] == wheels[2.0][1] > 0  # straight ahead
    assert wheels[0.1][0] != wheels[0.1][1]  # off the line
