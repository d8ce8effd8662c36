"""The plants' physics: nominal motion against the ideal model, and each fault's signature."""

import math

import numpy as np
import pytest

from coopfdi_env.sim.envs import SingleRobotEnv

MAX_W = 10.0  # RobotParams().max_wheel_speed_rad_s


def drive(plant, command, fault=None, steps=40, pose=(2.0, 2.0, 0.0), noise=None, magnitude=None):
    """Drive one robot with a constant command; returns (forward speed, turn rate, last obs, env)."""
    kwargs = {} if noise is None else {"noise": noise}
    env = SingleRobotEnv(plant=plant, **kwargs)
    faults = []
    if fault is not None:
        spec = {"agent": "robot_0", "fault": fault, "onset_s": 0.0}
        if magnitude is not None:
            spec["magnitude"] = magnitude
        faults.append(spec)
    env.reset(seed=0, options={"faults": faults, "poses": {"robot_0": pose}})
    sim = env.sim
    history, obs = [], None
    for _ in range(steps):
        obs, *_ = env.step(np.asarray(command, dtype=np.float32))
        history.append(sim.plant.pose[0].copy())
    h = np.array(history[9:])  # skip the motor's start-up transient
    t = (len(h) - 1) * sim.dt_s
    path = np.hypot(*np.diff(h[:, :2], axis=0).T).sum()
    return path / t, (h[-1, 2] - h[0, 2]) / t, obs, env


def expected(command, robot_r=0.03, axle=0.16):
    w1, w2 = command[0] * MAX_W, command[1] * MAX_W
    return robot_r * (w1 + w2) / 2, robot_r * (w1 - w2) / axle


@pytest.mark.parametrize("command", [(0.6, 0.6), (1.0, 1.0), (0.5, -0.5), (-0.8, 0.8), (0.8, 0.3)])
def test_nominal_pymunk_matches_kinematic(command):
    v_kin, w_kin, *_ = drive("kinematic", command)
    v_pm, w_pm, *_ = drive("pymunk", command)
    v_ref, w_ref = expected(command)
    assert v_kin == pytest.approx(v_ref, rel=1e-3, abs=1e-9)  # path summed from chords: 1e-3
    assert w_kin == pytest.approx(w_ref, rel=1e-6, abs=1e-9)  # float32 commands
    if v_ref:  # on the spot, the caster's drag makes the centre circle by a few millimetres
        assert v_pm == pytest.approx(v_kin, rel=0.05)
    if w_ref:
        assert w_pm == pytest.approx(w_kin, rel=0.05)
    else:
        assert abs(w_pm) < 1e-3


def test_slip_signature_pymunk():
    """The slipping wheel's encoder reads the command; the body turns less than commanded."""
    v, w, obs, env = drive("pymunk", (0.5, -0.5), "right_wheel_slip", noise="paper_layer2")
    _, w_cmd = expected((0.5, -0.5))
    assert abs(env.sim.plant.wheel_speed[0, 0] - 5.0) < 1e-6
    assert abs(obs[0] - 5.0) < 4 * env.sim.noise.encoder_rad_s
    assert 0.3 * w_cmd < w < 0.85 * w_cmd


@pytest.mark.parametrize("fault,wheel", [("right_wheel_stuck", 0), ("left_wheel_stuck", 1)])
def test_stuck_signature_pymunk(fault, wheel):
    """The stuck wheel's encoder reads ~0 and the robot pivots about that wheel."""
    v, w, obs, env = drive("pymunk", (0.5, 0.5), fault)
    assert env.sim.plant.wheel_speed[0, wheel] == 0.0
    assert abs(obs[wheel]) < 4 * env.sim.noise.encoder_rad_s
    # pivoting about a wheel: the other wheel's rim speed r w over the axle
    b = 0.08
    assert abs(w) == pytest.approx(0.03 * 5.0 / 0.16, rel=0.05)
    assert v == pytest.approx(abs(w) * b, rel=0.05)
    # driving forward about a stuck right wheel turns clockwise (negative), about a left one CCW
    assert math.copysign(1, w) == (-1 if wheel == 0 else 1)


def test_both_stuck_signature_pymunk():
    v, w, obs, env = drive("pymunk", (0.8, 0.8), "both_wheels_stuck")
    assert abs(v) < 1e-3 and abs(w) < 1e-3
    assert np.all(env.sim.plant.wheel_speed[0] == 0.0)


@pytest.mark.parametrize("fault,wheel", [("right_encoder_zero", 0), ("left_encoder_zero", 1)])
@pytest.mark.parametrize("plant", ["pymunk", "kinematic"])
def test_encoder_zero_signature(plant, fault, wheel):
    """The wheel turns and the robot drives normally; that wheel's encoder reads 0 plus noise."""
    v, w, obs, env = drive(plant, (0.6, 0.6), fault, noise="paper_layer2")
    assert v == pytest.approx(0.18, rel=0.05)
    readings = []
    for _ in range(200):
        obs, *_ = env.step(np.array([0.6, 0.6], np.float32))
        readings.append(obs[:2])
    readings = np.array(readings)
    assert abs(readings[:, wheel].mean()) < 0.3
    assert readings[:, 1 - wheel].mean() == pytest.approx(6.0, abs=0.3)


def _sensor_series(fault, magnitude, plant="pymunk", steps=100):
    from coopfdi_env.sim.config import ArenaParams

    env = SingleRobotEnv(plant=plant, noise="paper_layer2", arena=ArenaParams(n_obstacles=0))
    faults = [] if fault is None else [{"agent": "robot_0", "fault": fault, "onset_s": 1.0, "magnitude": magnitude}]
    obs, _ = env.reset(seed=3, options={"faults": faults, "poses": {"robot_0": (2.5, 2.0, 0.0)}})
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(np.array([0.0, 0.0], np.float32))  # at rest, facing the far wall
        out.append(obs)
    return np.array(out)


@pytest.mark.parametrize("plant", ["pymunk", "kinematic"])
def test_sensor_fault_signatures(plant):
    healthy = _sensor_series(None, None, plant)
    late = slice(20, None)  # after the onset at 1 s
    # sonar offset: the readings move by the offset, noise stays
    off = _sensor_series("sonar_offset", 0.25, plant)
    assert off[late, 4].mean() - healthy[late, 4].mean() == pytest.approx(0.25, abs=0.01)
    assert off[late, 4].std() > 0.01
    # sonar stuck: one constant value
    stuck = _sensor_series("sonar_stuck", 0.8, plant)
    assert np.all(stuck[late, 4] == np.float32(0.8))
    assert np.all(stuck[:10, 4] != np.float32(0.8))
    # compass offset: heading moves by the offset; the derived rate does not
    c_off = _sensor_series("compass_offset", 3.0, plant)
    diff = (c_off[late, 3] - healthy[late, 3] + 180) % 360 - 180
    assert diff.mean() == pytest.approx(3.0, abs=0.05)
    assert abs(c_off[late, 2].mean()) < 0.2
    # compass stuck: one constant heading, and a rate of pure noise around 0
    c_st = _sensor_series("compass_stuck", 123.0, plant)
    assert np.all(c_st[late, 3] == np.float32(123.0))


def test_collision_with_wall_pymunk():
    """Driving into a wall: in_collision, the wheels keep turning, the body stops."""
    env = SingleRobotEnv(plant="pymunk")
    env.reset(seed=0, options={"faults": [], "poses": {"robot_0": (3.5, 2.0, 0.0)}})
    seen = False
    for _ in range(60):
        obs, _, _, _, info = env.step(np.array([0.8, 0.8], np.float32))
        seen |= info["robot_0"]["truth"]["in_collision"]
    x = env.sim.plant.pose[0, 0]
    assert seen and info["robot_0"]["truth"]["in_collision"]
    assert x <= 4.0 - 0.1 + 0.01
    assert env.sim.plant.wheel_speed[0] == pytest.approx([8.0, 8.0])


def test_robots_collide_with_each_other():
    import coopfdi_env

    env = coopfdi_env.parallel_env()
    env.reset(
        seed=0,
        options={
            "faults": [],
            "poses": {"robot_0": (1.0, 2.0, 0.0), "robot_1": (1.6, 2.0, 180.0), "robot_2": (3.0, 3.5, 0.0)},
        },
    )
    hit = False
    for _ in range(40):
        *_, infos = env.step(
            {
                "robot_0": np.array([0.6, 0.6], np.float32),
                "robot_1": np.array([0.6, 0.6], np.float32),
                "robot_2": np.zeros(2, np.float32),
            }
        )
        hit |= infos["robot_0"]["truth"]["in_collision"] and infos["robot_1"]["truth"]["in_collision"]
    p = env.sim.plant.pose
    assert hit
    assert math.hypot(*(p[0, :2] - p[1, :2])) >= 0.2 - 0.01
