"""Bad input: a clear ValueError or TypeError naming what is valid, and the env still works."""

import gymnasium as gym
import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.sim.config import ArenaParams, NoiseParams, RobotParams
from coopfdi_env.sim.faults import FaultDistribution

GOOD = {a: np.array([0.2, 0.3], np.float32) for a in ("robot_0", "robot_1", "robot_2")}


@pytest.fixture
def env():
    env = coopfdi_env.parallel_env()
    env.reset(seed=0)
    env.step(GOOD)
    return env


def still_works(env):
    before = env.sim.step_count
    obs, rew, term, trunc, infos = env.step(GOOD)
    assert env.sim.step_count == before + 1
    assert all(env.observation_space(a).contains(o) for a, o in obs.items())


@pytest.mark.parametrize(
    "bad,exc,match",
    [
        (np.zeros(3, np.float32), ValueError, r"expected shape \(2,\), got \(3,\)"),
        (np.zeros((2, 1)), ValueError, r"expected shape \(2,\)"),
        ("forward", TypeError, "numeric array"),
        (["a", "b"], TypeError, "real numeric"),
        (np.array([np.nan, 0.0]), ValueError, "finite"),
        (np.array([np.inf, 0.0]), ValueError, "finite"),
        (None, TypeError, "numeric array"),
        (np.array([True, False]), TypeError, "real numeric"),
    ],
)
def test_bad_action(env, bad, exc, match):
    step = env.sim.step_count
    with pytest.raises(exc, match=match):
        env.step({**GOOD, "robot_1": bad})
    assert env.sim.step_count == step
    still_works(env)


def test_unknown_and_missing_agent(env):
    with pytest.raises(ValueError, match="unknown agent.*robot_7.*expected robot_0, robot_1, robot_2"):
        env.step({**GOOD, "robot_7": np.zeros(2)})
    with pytest.raises(ValueError, match="missing agent.*robot_2"):
        env.step({k: v for k, v in GOOD.items() if k != "robot_2"})
    with pytest.raises(TypeError, match="expected a dict"):
        env.step([np.zeros(2)] * 3)
    still_works(env)


def test_out_of_range_clipped_and_float64_accepted(env):
    env.step({**GOOD, "robot_0": np.array([5.0, -7.0])})
    assert np.array_equal(env.sim.commands_rad_s[0], [10.0, -10.0])
    env.step({**GOOD, "robot_0": [0.5, 1]})  # a list of python numbers is fine too
    assert np.allclose(env.sim.commands_rad_s[0], [5.0, 10.0])


@pytest.mark.parametrize(
    "faults,exc,match",
    [
        (
            [{"agent": "robot_1", "fault": "wheel_gone", "onset_s": 1.0}],
            ValueError,
            "unknown fault 'wheel_gone'.*right_wheel_slip",
        ),
        (
            [{"agent": "robot_9", "fault": "sonar_stuck", "onset_s": 1.0, "magnitude": 1.0}],
            ValueError,
            "unknown agent 'robot_9'.*robot_0, robot_1, robot_2",
        ),
        (
            [{"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": -1.0}],
            ValueError,
            r"expected onset_s >= 0, got -1.0",
        ),
        (
            [{"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 1.0, "magnitude": 0.3}],
            ValueError,
            "right_wheel_stuck takes no magnitude",
        ),
        (
            [{"agent": "robot_1", "fault": "left_encoder_zero", "onset_s": 1.0, "magnitude": 2.0}],
            ValueError,
            "takes no magnitude",
        ),
        ([{"agent": "robot_1", "fault": "compass_offset", "onset_s": 1.0}], ValueError, "needs a magnitude"),
        (
            [{"agent": "robot_1", "fault": "right_wheel_slip", "onset_s": 1.0, "magnitude": 1.5}],
            ValueError,
            r"traction fraction in \(0, 1\)",
        ),
        ([{"agent": "robot_1", "fault": "compass_stuck", "onset_s": 1.0, "magnitude": 400}], ValueError, r"\[0, 360\)"),
        (
            [{"agent": "robot_1", "fault": "sonar_offset", "onset_s": "soon", "magnitude": 0.1}],
            TypeError,
            "real number",
        ),
        (
            [{"agent": "robot_1", "fault": "sonar_offset", "onset_s": 1.0, "magnitude": 0.1, "size": 2}],
            ValueError,
            "unknown key",
        ),
        (
            [
                {"agent": "robot_1", "fault": "sonar_offset", "onset_s": 1.0, "magnitude": 0.1},
                {"agent": "robot_1", "fault": "sonar_stuck", "onset_s": 1.0, "magnitude": 1.0},
            ],
            ValueError,
            "already has sonar_offset on its sonar; two faults of one robot must be on different components",
        ),
        (
            [
                {"agent": "robot_1", "fault": "sonar_offset", "onset_s": 1.0, "magnitude": 0.1},
                {"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 1.0},
                {"agent": "robot_1", "fault": "compass_stuck", "onset_s": 1.0, "magnitude": 10.0},
            ],
            ValueError,
            "at most 2 per robot",
        ),
        ("right_wheel_stuck", TypeError, "list of fault dicts"),
        ([{"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 1e6}], ValueError, "episode length"),
    ],
)
def test_bad_fault_options(env, faults, exc, match):
    before = env.sim.faults
    with pytest.raises(exc, match=match):
        env.reset(seed=1, options={"faults": faults})
    assert env.sim.faults == before
    still_works(env)


def test_bad_poses(env):
    with pytest.raises(ValueError, match="overlaps"):
        env.reset(seed=1, options={"poses": {"robot_0": (0.05, 2.0, 0.0)}})
    with pytest.raises(ValueError, match="unknown agent"):
        env.reset(seed=1, options={"poses": {"robot_5": (1.0, 1.0, 0.0)}})
    with pytest.raises(TypeError, match=r"\(x_m, y_m, heading_deg\)"):
        env.reset(seed=1, options={"poses": {"robot_0": (1.0, 1.0)}})
    with pytest.raises(ValueError, match="finite"):
        env.reset(seed=1, options={"poses": {"robot_0": (1.0, float("nan"), 0.0)}})
    still_works(env)


def test_unknown_option_warns(env):
    with pytest.warns(UserWarning, match="unknown option.*'fautls'.*faults"):
        env.reset(seed=1, options={"fautls": []})


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        ({"noise": "loud"}, ValueError, "unknown noise preset 'loud'.*paper_layer1, paper_layer2, experiment"),
        ({"noise": 0.1}, TypeError, "preset name"),
        ({"plant": "mujoco"}, ValueError, "unknown plant 'mujoco'.*pymunk, kinematic"),
        ({"dt_s": 0.0}, ValueError, r"dt_s: expected a control interval in \(0, 1\]"),
        ({"physics_substeps": 0}, ValueError, "physics_substeps"),
        ({"physics_substeps": 2.5}, TypeError, "expected an int"),
        ({"max_cycles": -5}, ValueError, "max_steps"),
        ({"render_mode": "ascii"}, ValueError, "render_mode.*human, rgb_array"),
        ({"robot": {"wheel_radius_m": 0.03}}, TypeError, "robot: expected a RobotParams"),
        ({"arena": "big"}, TypeError, "arena: expected a ArenaParams"),
        ({"wheel_radius": 0.03}, TypeError, "unexpected keyword"),
    ],
)
def test_bad_config(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        coopfdi_env.parallel_env(**kwargs)


@pytest.mark.parametrize(
    "make,exc,match",
    [
        (
            lambda: RobotParams(wheel_radius_m=-0.1),
            ValueError,
            r"wheel_radius_m: expected a finite value > 0, got -0.1",
        ),
        (lambda: RobotParams(mass_kg="1"), TypeError, "mass_kg: expected a real number"),
        (lambda: RobotParams(axle_length_m=0.5), ValueError, "wheels must sit under the body"),
        (
            lambda: RobotParams(sonar_half_angle_deg=95),
            ValueError,
            r"sonar_half_angle_deg: expected a value in \(0, 90\)",
        ),
        (lambda: ArenaParams(width_m=0.5), ValueError, "width_m and height_m >= 1.0"),
        (lambda: ArenaParams(n_obstacles=50), ValueError, "n_obstacles: expected 0..12"),
        (lambda: ArenaParams(obstacles=((9.0, 1.0, 0.2),)), ValueError, "outside the arena"),
        (lambda: NoiseParams(sonar_m=-1), ValueError, "sonar_m"),
        (lambda: coopfdi_env.noise_preset("paper_layer1", sonar=0.1), ValueError, "unknown noise field"),
        (lambda: FaultDistribution(p_healthy=0.5), ValueError, "== 1"),
        (lambda: FaultDistribution(actuator_faults=("sonar_stuck",)), ValueError, "subset"),
    ],
)
def test_bad_parameters(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def test_gym_bad_action_leaves_env_usable():
    env = gym.make("coopfdi_env/CoopRobots-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(6,\), got \(2,\)"):
        env.step(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(6, np.nan))
    obs, *_ = env.step(np.zeros(6, np.float32))
    assert env.observation_space.contains(obs)


def test_step_after_end_is_an_error():
    env = coopfdi_env.parallel_env(max_cycles=1)
    env.reset(seed=0)
    env.step(GOOD)
    with pytest.raises(ValueError, match="call reset"):
        env.step(GOOD)
    env.reset(seed=0)
    _, _, _, trunc, _ = env.step(GOOD)
    assert all(trunc.values())


def test_batch_seeds_near_the_int64_limit_wrap():
    """Episode seeds are int64: a reset seed near 2**63 gives the later teams and episodes seeds
    taken modulo 2**63, and a seed outside [0, 2**63) is a named error."""
    from coopfdi_env.sim.batched import SEED_LIMIT, BatchSim

    sim = BatchSim(2, plant="kinematic", max_steps=2)
    sim.reset(SEED_LIMIT - 1)
    assert sim.episode_seed.tolist() == [SEED_LIMIT - 1, 0]
    sim.reset_done(np.array([True, False]))
    assert sim.episode_seed.tolist() == [1, 0]  # (2**63 - 1) + 1 x 2, modulo 2**63
    for bad in (-1, SEED_LIMIT):
        with pytest.raises(ValueError, match=r"\[0, 2\*\*63\)"):
            sim.reset(bad)
