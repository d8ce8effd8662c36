"""Faults beyond the paper (docs/faults.md): incipient and intermittent profiles, two faults on one
robot, magnitudes outside the design range; the default distribution unchanged; bad values named."""

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import coopfdi_env
from coopfdi_env.fdi.cooperative import CoopParams
from coopfdi_env.sim.arrays import FaultTable, actuator_faults
from coopfdi_env.sim.faults import (
    ACTUATOR_FAULTS,
    COMPONENTS,
    INCIPIENT_FAULTS,
    PROFILES,
    FaultDistribution,
    FaultSpec,
    sample_faults,
)
from coopfdi_env.wrappers import FlatInfo

STILL = {a: np.zeros(2, dtype=np.float32) for a in ("robot_0", "robot_1", "robot_2")}


def _readings(faults, steps, seed=3, plant="kinematic"):
    """Every step's readings (float64, the sensor model's) of robot_1 under ``faults``, robots still."""
    env = coopfdi_env.parallel_env(plant=plant, noise="paper_layer2", max_cycles=steps + 1)
    env.reset(seed=seed, options={"faults": faults})
    out = []
    for _ in range(steps):
        env.step(STILL)
        m = env.sim.last
        out.append((env.sim.time_s, m.sonar_m[1], m.compass_deg[1], m.encoders_rad_s[1].copy()))
    return env, out


def test_an_incipient_offset_grows_linearly_over_its_ramp():
    """The same seed with and without the fault: the sonar differs by exactly level x magnitude."""
    fault = {"agent": "robot_1", "fault": "sonar_offset", "onset_s": 1.0, "magnitude": 0.3, "profile": "incipient"}
    _, faulty = _readings([dict(fault, ramp_s=2.0)], 40)
    _, healthy = _readings([], 40)
    for (t, s, *_), (_, h, *_) in zip(faulty, healthy):
        want = 0.3 * min(1.0, max(0.0, (t - 1.0) / 2.0))
        assert s - h == pytest.approx(want, abs=1e-12), t
    assert faulty[-1][1] - healthy[-1][1] == pytest.approx(0.3, abs=1e-12)  # the full magnitude after the ramp


def test_an_incipient_slip_loses_traction_linearly():
    table = FaultTable.from_specs([[FaultSpec(0, "left_wheel_slip", 2.0, 0.6, "incipient", ramp_s=4.0)]], 1)
    for t, want in ((1.9, 1.0), (2.0, 1.0), (3.0, 0.9), (4.0, 0.8), (6.0, 0.6), (50.0, 0.6)):
        transmit, locked = actuator_faults(table, np.array([t]))
        assert transmit[0, 0, 1] == pytest.approx(want, abs=1e-12) and transmit[0, 0, 0] == 1.0, t
        assert not locked.any()
    # at its full level the slip transmits the magnitude itself, as an abrupt one
    assert actuator_faults(table, np.array([6.0]))[0][0, 0, 1] == 0.6


def test_an_intermittent_fault_acts_in_its_on_periods_only():
    fault = {"agent": "robot_1", "fault": "compass_stuck", "onset_s": 1.0, "magnitude": 123.0}
    env, out = _readings([dict(fault, profile="intermittent", on_s=0.5, off_s=1.0)], 60)
    seen_on = seen_off = 0
    for t, _, compass, _ in out:
        on = t >= 1.0 and (t - 1.0) % 1.5 < 0.5
        assert bool(compass == 123.0) is on, t
        seen_on, seen_off = seen_on + on, seen_off + (not on and t > 1.0)
        truth = env.sim.truth(1)
    assert seen_on >= 10 and seen_off >= 20
    assert truth["profile"] == "intermittent" and truth["faults"][0]["on_s"] == 0.5


def test_an_intermittent_stuck_wheel_locks_and_frees_the_wheel():
    table = FaultTable.from_specs(
        [[FaultSpec(0, "right_wheel_stuck", 1.0, None, "intermittent", on_s=1.0, off_s=2.0)]], 1
    )
    got = [bool(actuator_faults(table, np.array([t]))[1][0, 0, 0]) for t in (0.5, 1.0, 1.5, 2.5, 4.0, 5.5)]
    assert got == [False, True, True, False, True, False]


def test_two_faults_on_one_robot_both_act_and_both_are_reported():
    faults = [
        {"agent": "robot_1", "fault": "right_encoder_zero", "onset_s": 0.5},
        {"agent": "robot_1", "fault": "compass_offset", "onset_s": 1.0, "magnitude": 0.7},
    ]
    env = coopfdi_env.parallel_env(plant="kinematic", max_cycles=100)
    env.reset(seed=2, options={"faults": faults})
    ref = coopfdi_env.parallel_env(plant="kinematic", max_cycles=100)
    ref.reset(seed=2, options={"faults": []})
    drive = {a: np.array([0.6, 0.6], dtype=np.float32) for a in STILL}
    for _ in range(15):
        env.step(drive)
        ref.step(drive)
    m, h = env.sim.last, ref.sim.last
    assert abs(m.encoders_rad_s[1, 0]) < 0.5 < abs(h.encoders_rad_s[1, 0])  # the zeroed encoder reads noise only
    assert (m.compass_deg[1] - h.compass_deg[1]) % 360.0 == pytest.approx(0.7, abs=1e-9)
    truth = env.sim.truth(1)
    assert truth["fault"] == "right_encoder_zero" and truth["onset_s"] == 0.5  # the first fault, as before
    assert [f["fault"] for f in truth["faults"]] == ["right_encoder_zero", "compass_offset"]
    assert [f["level"] for f in truth["faults"]] == [1.0, 1.0]
    assert set(env.sim.truth(0)) == {"fault", "onset_s", "magnitude", "in_collision"}  # a healthy robot's, as before


@pytest.mark.parametrize(
    "entry,match",
    [
        ({"profile": "gradual"}, "unknown profile 'gradual'; expected one of abrupt, incipient, intermittent"),
        ({"profile": "incipient", "ramp_s": -1.0}, r"expected ramp_s > 0 s"),
        ({"profile": "incipient"}, r"needs ramp_s"),
        ({"profile": "intermittent", "on_s": 1.0}, r"needs on_s, off_s"),
        ({"profile": "intermittent", "on_s": 1.0, "off_s": 0.0}, r"expected off_s > 0 s"),
        ({"ramp_s": 2.0}, r"ramp_s applies only to profile 'incipient', not 'abrupt'"),
        ({"profile": "incipient", "ramp_s": 1.0, "on_s": 1.0}, r"on_s applies only to profile 'intermittent'"),
    ],
)
def test_bad_profile_values_are_named_and_leave_the_env_as_it_was(entry, match):
    env = coopfdi_env.parallel_env(plant="kinematic")
    env.reset(seed=1)
    env.step(STILL)
    before, pose = env.sim.faults, env.sim.plant.pose.copy()
    fault = {"agent": "robot_1", "fault": "sonar_offset", "onset_s": 1.0, "magnitude": 0.1, **entry}
    with pytest.raises(ValueError, match=match):
        env.reset(seed=1, options={"faults": [fault]})
    assert env.sim.faults == before and np.array_equal(env.sim.plant.pose, pose)
    env.step(STILL)


def test_only_slips_and_offsets_can_be_incipient():
    env = coopfdi_env.parallel_env(plant="kinematic")
    fault = {"agent": "robot_0", "fault": "right_wheel_stuck", "onset_s": 1.0, "profile": "incipient", "ramp_s": 1.0}
    with pytest.raises(ValueError, match="cannot be incipient.*right_wheel_slip, left_wheel_slip, sonar_offset"):
        env.reset(seed=1, options={"faults": [fault]})
    both = [
        {"agent": "robot_0", "fault": "both_wheels_stuck", "onset_s": 1.0},
        {"agent": "robot_0", "fault": "left_wheel_slip", "onset_s": 2.0},
    ]
    with pytest.raises(ValueError, match="already has both_wheels_stuck on its left_wheel"):
        env.reset(seed=1, options={"faults": both})


# ---- the distribution -----------------------------------------------------------------------


def _paper_sample_faults(rng, n_robots, dist, sonar_range_m):
    """sample_faults as it was before the options beyond the paper (commit 0bcdea1), for comparison."""
    specs = []
    for robot in range(n_robots):
        u = rng.random()
        if u < dist.p_healthy:
            continue
        if u < dist.p_healthy + dist.p_actuator:
            fault = dist.actuator_faults[rng.integers(len(dist.actuator_faults))]
        else:
            fault = dist.sensor_faults[rng.integers(len(dist.sensor_faults))]
        onset = float(rng.uniform(*dist.onset_range_s))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        if fault.endswith("_slip"):
            magnitude = dist.slip_traction
        elif fault == "sonar_offset":
            magnitude = sign * float(rng.uniform(*dist.sonar_offset_range_m))
        elif fault == "compass_offset":
            magnitude = sign * float(rng.uniform(*dist.compass_offset_range_deg))
        elif fault == "sonar_stuck":
            magnitude = float(rng.uniform(0.0, sonar_range_m))
        elif fault == "compass_stuck":
            magnitude = float(rng.uniform(0.0, 360.0))
        else:
            magnitude = None
        specs.append(FaultSpec(robot, fault, onset, magnitude))
    return tuple(specs)


@pytest.mark.parametrize(
    "dist",
    [FaultDistribution(), FaultDistribution(p_healthy=0.1, p_actuator=0.45, p_sensor=0.45, slip_traction=0.3)],
)
def test_the_default_options_draw_the_paper_faults_from_the_same_numbers(dist):
    for seed in range(300):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        assert sample_faults(a, 3, dist, 3.0) == _paper_sample_faults(b, 3, dist, 3.0)
        assert a.random() == b.random()  # and leave the generator where it left it


def test_the_unseen_preset_draws_every_new_kind_outside_the_design_range():
    dist, params = FaultDistribution.unseen(), CoopParams()
    rng = np.random.default_rng(0)
    profiles, seconds, counts = set(), 0, 0
    for _ in range(400):
        specs = sample_faults(rng, 3, dist, 3.0)
        by_robot: dict[int, list[FaultSpec]] = {}
        for s in specs:
            by_robot.setdefault(s.robot, []).append(s)
            profiles.add(s.profile)
            counts += 1
            if s.fault.endswith("_slip"):
                assert 0.5 <= s.magnitude <= 0.8
            if s.fault == "sonar_offset":
                assert abs(s.magnitude) < 2 * params.threshold_sonar_m
            if s.fault == "compass_offset":
                assert abs(s.magnitude) < 2 * params.threshold_compass_deg
            if s.profile == "incipient":
                assert s.fault in INCIPIENT_FAULTS and 5.0 <= s.ramp_s <= 20.0
            if s.profile == "intermittent":
                assert 0.5 <= s.on_s <= 3.0 and 0.5 <= s.off_s <= 3.0
        for faults in by_robot.values():
            assert len(faults) <= 2
            if len(faults) == 2:
                seconds += 1
                assert not set(COMPONENTS[faults[0].fault]) & set(COMPONENTS[faults[1].fault])
    assert profiles == set(PROFILES)
    assert 0.15 < seconds / (counts - seconds) < 0.45  # p_second_fault = 0.3


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"profiles": ("abrupt", "sudden")}, "profiles: expected a non-empty subset"),
        ({"profiles": "abrupt"}, "tuple of profile names"),
        ({"ramp_range_s": (-1.0, 2.0)}, r"ramp_range_s: expected 0 < low <= high"),
        ({"on_range_s": (2.0, 1.0)}, r"on_range_s: expected 0 < low <= high"),
        ({"p_second_fault": 1.5}, r"p_second_fault: expected a probability in \[0, 1\]"),
        ({"slip_traction_range": (0.5, 1.0)}, r"slip_traction_range: expected None or 0 < low <= high < 1"),
        ({"second_faults": ("right_wheel_slip", "wheel_off")}, "second_faults: expected None or a non-empty subset"),
        ({"second_faults": "sonar_offset"}, "second_faults: expected None or a tuple of fault names"),
    ],
)
def test_bad_distribution_options_are_named(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        FaultDistribution(**kwargs)


def test_second_faults_pool():
    """``second_faults`` limits a robot's second fault to its pool (here the actuator faults, on a
    component the first leaves intact); None keeps the draws of the default pool, bit for bit."""
    dist = FaultDistribution(p_healthy=0.0, p_actuator=1.0, p_sensor=0.0, p_second_fault=1.0)
    only = FaultDistribution(p_healthy=0.0, p_actuator=1.0, p_sensor=0.0, p_second_fault=1.0,
                             second_faults=ACTUATOR_FAULTS)  # fmt: skip
    seconds, sensors_by_default = 0, 0
    for seed in range(200):
        specs = sample_faults(np.random.default_rng(seed), 3, only, 3.0)
        assert all(s.fault in ACTUATOR_FAULTS for s in specs)
        by_robot = {}
        for s in specs:
            by_robot.setdefault(s.robot, []).append(s.fault)
        for faults in by_robot.values():
            if len(faults) == 2:
                seconds += 1
                assert not set(COMPONENTS[faults[0]]) & set(COMPONENTS[faults[1]])
        default = sample_faults(np.random.default_rng(seed), 3, dist, 3.0)
        sensors_by_default += sum(s.fault not in ACTUATOR_FAULTS for s in default)
        assert default == sample_faults(
            np.random.default_rng(seed), 3, dataclasses.replace(dist, second_faults=None), 3.0
        )
    assert seconds > 300 and sensors_by_default > 100  # the default pool draws sensor faults, this one none


# ---- the layers and the checkers on every kind ------------------------------------------------

KINDS = {  # a distribution that draws each new kind on most robots
    "incipient": FaultDistribution(
        p_healthy=0.1, p_actuator=0.45, p_sensor=0.45, profiles=("incipient",), onset_range_s=(0.5, 3.0),
        ramp_range_s=(1.0, 4.0), actuator_faults=("right_wheel_slip", "left_wheel_slip"),
    ),
    "intermittent": FaultDistribution(
        p_healthy=0.1, p_actuator=0.45, p_sensor=0.45, profiles=("intermittent",), onset_range_s=(0.5, 3.0),
        on_range_s=(0.3, 1.0), off_range_s=(0.3, 1.0),
    ),
    "two_faults": FaultDistribution(
        p_healthy=0.1, p_actuator=0.45, p_sensor=0.45, p_second_fault=1.0, onset_range_s=(0.5, 3.0)
    ),
    "out_of_range": FaultDistribution(
        p_healthy=0.1, p_actuator=0.45, p_sensor=0.45, slip_traction_range=(0.5, 0.8),
        sonar_offset_range_m=(0.01, 0.1), compass_offset_range_deg=(0.1, 1.0), onset_range_s=(0.5, 3.0),
    ),
    "unseen": FaultDistribution.unseen(),
}  # fmt: skip


def _finite(tree, where="info"):
    if isinstance(tree, dict):
        for k, v in tree.items():
            _finite(v, f"{where}[{k!r}]")
    elif isinstance(tree, (list, tuple)):
        for k, v in enumerate(tree):
            _finite(v, f"{where}[{k}]")
    elif isinstance(tree, (float, int, np.ndarray, np.number)) and not isinstance(tree, bool):
        assert np.isfinite(np.asarray(tree, dtype=float)).all(), where


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_both_layers_stay_finite_on_every_kind(kind):
    """Both scalar layers and FlatInfo over them, 2 episodes of 250 steps of wandering robots:
    every observation and every number in the infos finite (None where a value is absent)."""
    from coopfdi_env.control.meeting import MeetingPolicy

    dist = KINDS[kind]
    env = coopfdi_env.CooperativeFDI(
        coopfdi_env.ContinuousFDI(
            coopfdi_env.parallel_env(plant="kinematic", faults=dist, max_cycles=250), probe="auto"
        )
    )
    flat = FlatInfo(
        coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(coopfdi_env.parallel_env(plant="kinematic", faults=dist))),
        truth=True,
    )
    kinds_seen = set()
    for seed in (11, 12):
        obs, infos = env.reset(seed=seed)
        flat.reset(seed=seed)
        policy = MeetingPolicy(3, seed=seed)
        for _ in range(250):
            act = policy(obs)
            obs, _, _, _, infos = env.step(act)
            _, _, _, _, flat_infos = flat.step(act)
            for a in obs:
                assert np.isfinite(obs[a]).all()
                _finite(infos[a])
                assert all(np.isfinite(np.asarray(v, dtype=float)).all() for v in flat_infos[a].values())
                t = infos[a]["truth"]
                kinds_seen.update((f["profile"], len(t["faults"])) for f in t.get("faults", []))
    if kind in ("incipient", "intermittent"):
        assert (kind, 1) in kinds_seen or (kind, 2) in kinds_seen
    if kind == "two_faults":
        assert ("abrupt", 2) in kinds_seen


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_the_batch_with_both_layers_stays_finite_on_every_kind(kind):
    batch = coopfdi_env.batched_env(4, plant="kinematic", layers="both", faults=KINDS[kind], max_cycles=150)
    obs, infos = batch.reset(seed=5)
    rng = np.random.default_rng(0)
    for _ in range(200):  # past the end of the first episodes: the auto-reset too
        obs, _, _, _, infos = batch.step(rng.uniform(-1, 1, (4, 3, 2)))
        assert np.isfinite(obs).all() and np.isfinite(infos["probabilities"]).all()
        level = infos["faults_level"]
        assert np.isfinite(level).all() and ((level >= 0) & (level <= 1)).all()
        assert not np.isinf(infos["sensor_magnitude"]).any() and not np.isinf(infos["sensor_magnitude_max"]).any()
        offset = infos["kind"] == 0
        assert np.isfinite(infos["sensor_magnitude"][offset]).all()


@pytest.mark.parametrize("env_id", ["coopfdi_env/SingleRobot-v0", "coopfdi_env/CoopRobots-v0"])
@pytest.mark.parametrize("kind", ["incipient", "intermittent", "two_faults", "unseen"])
def test_gymnasium_check_env_on_every_kind(env_id, kind):
    env = gym.make(env_id, plant="kinematic", faults=KINDS[kind])
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("kind", ["incipient", "intermittent", "two_faults", "unseen"])
def test_parallel_api_on_every_kind(kind):
    parallel_api_test(coopfdi_env.parallel_env(plant="kinematic", faults=KINDS[kind]), num_cycles=300)


def test_a_level_is_what_the_kernels_apply():
    spec = FaultSpec(0, "compass_offset", 2.0, 1.0, "incipient", ramp_s=3.0)
    assert [spec.level(t) for t in (1.0, 2.0, 3.5, 5.0, 9.0)] == [0.0, 0.0, 0.5, 1.0, 1.0]
    spec = FaultSpec(0, "sonar_stuck", 1.0, 1.0, "intermittent", on_s=1.0, off_s=1.0)
    assert [spec.level(t) for t in (0.5, 1.0, 1.5, 2.0, 3.25)] == [0.0, 1.0, 1.0, 0.0, 1.0]
    assert FaultSpec(0, "sonar_stuck", 1.0, 1.0).level(math.inf) == 1.0
    assert all(f in ACTUATOR_FAULTS or f.startswith(("sonar", "compass")) for f in COMPONENTS)


def test_a_spec_as_a_reset_option_parses_back_to_itself():
    from coopfdi_env.sim.faults import parse_faults

    agents = ("robot_0", "robot_1", "robot_2")
    rng = np.random.default_rng(3)
    for _ in range(50):
        specs = sample_faults(rng, 3, FaultDistribution.unseen(), 3.0)
        assert parse_faults([s.option(agents) for s in specs], agents, 3.0) == specs
