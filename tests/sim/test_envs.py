"""Conformance of the envs with Gymnasium, SB3 and PettingZoo, seeding, determinism, pickling."""

import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test, render_test
from pettingzoo.utils.conversions import parallel_to_aec

import coopfdi_env

from helpers.envs import rollout, same

GYM_IDS = ["coopfdi_env/SingleRobot-v0", "coopfdi_env/CoopRobots-v0"]
PLANTS = ["pymunk", "kinematic"]


@pytest.mark.parametrize("env_id", GYM_IDS)
@pytest.mark.parametrize("plant", PLANTS)
def test_gymnasium_check_env(env_id, plant):
    env = gym.make(env_id, plant=plant)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", GYM_IDS)
def test_sb3_check_env(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = gym.make(env_id)
    sb3_checker.check_env(env.unwrapped, warn=True)


def test_registered_with_time_limit():
    for env_id in GYM_IDS:
        assert gym.spec(env_id).max_episode_steps == coopfdi_env.MAX_EPISODE_STEPS


@pytest.mark.parametrize("plant", PLANTS)
def test_parallel_api(plant):
    parallel_api_test(coopfdi_env.parallel_env(plant=plant), num_cycles=1000)


def test_aec_api_checks_bounds():
    api_test(parallel_to_aec(coopfdi_env.parallel_env()), num_cycles=300)


def test_render_through_aec():
    render_test(lambda render_mode=None: parallel_to_aec(coopfdi_env.parallel_env(render_mode=render_mode)))


def test_spaces_identical_and_stable():
    env = coopfdi_env.parallel_env()
    spaces = [env.observation_space(a) for a in env.possible_agents]
    assert all(s == spaces[0] for s in spaces)
    assert env.observation_space("robot_1") is env.observation_space("robot_1")
    assert all(env.action_space(a) == gym.spaces.Box(-1, 1, (2,), np.float32) for a in env.possible_agents)
    assert spaces[0].dtype == np.float32 and np.isfinite(spaces[0].low).all() and np.isfinite(spaces[0].high).all()


@pytest.mark.parametrize("plant", PLANTS)
def test_multistep_determinism(plant):
    """Two envs, same seed, 500 steps (with a reset in between): identical to the bit."""
    a = rollout(coopfdi_env.parallel_env(plant=plant, max_cycles=300), 7, 500)
    b = rollout(coopfdi_env.parallel_env(plant=plant, max_cycles=300), 7, 500)
    assert same(a, b)
    c = rollout(coopfdi_env.parallel_env(plant=plant, max_cycles=300), 8, 500)
    assert not same(a, c)


_CHILD = """
import pickle, sys, numpy as np
sys.path.insert(0, {tests!r})  # the tests folder: the helpers package
import coopfdi_env
from helpers.envs import rollout
trace = rollout(coopfdi_env.parallel_env(plant={plant!r}, max_cycles=300), 7, 500)
sys.stdout.buffer.write(pickle.dumps(trace))
"""


@pytest.mark.parametrize("plant", PLANTS)
def test_determinism_across_processes(plant):
    import os

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run(
        [sys.executable, "-c", _CHILD.format(tests=here, plant=plant)], capture_output=True, check=True
    )
    other = pickle.loads(out.stdout)
    mine = rollout(coopfdi_env.parallel_env(plant=plant, max_cycles=300), 7, 500)
    assert same(mine, other)


def _schedule(infos):
    return {a: (i["truth"]["fault"], i["truth"]["onset_s"], i["truth"]["magnitude"]) for a, i in infos.items()}


def test_fault_schedule_independent_of_other_draws():
    """The faults come from their own child of the episode seed: giving the poses (no pose draw),
    fixing the pillars (no layout draw) or drawing from the env's generator (as a wrapper might)
    leaves the seed's schedule as it is; another seed changes it."""
    env = coopfdi_env.parallel_env()
    obs, infos = env.reset(seed=3)
    schedule = _schedule(infos)
    assert any(f is not None for f, _, _ in schedule.values())  # a seed that draws faults
    poses = {"robot_0": (0.5, 0.5, 0.0), "robot_1": (3.5, 0.5, 90.0), "robot_2": (2.0, 3.5, 180.0)}
    obs_posed, infos = env.reset(seed=3, options={"poses": poses})
    assert _schedule(infos) == schedule and np.allclose(env.sim.plant.pose[0, :2], (0.5, 0.5))
    assert not same(obs_posed, obs)
    env.np_random.random(100)
    _, infos = env.reset(seed=3)
    assert _schedule(infos) == schedule
    fixed = coopfdi_env.parallel_env(arena=coopfdi_env.ArenaParams(obstacles=((2.0, 2.0, 0.3),)))
    _, infos = fixed.reset(seed=3, options={"poses": poses})
    assert _schedule(infos) == schedule and fixed.sim.layout != env.sim.layout
    assert _schedule(env.reset(seed=4)[1]) != schedule


def test_unseeded_resets_follow_the_first_seed():
    a, b = coopfdi_env.parallel_env(), coopfdi_env.parallel_env()
    a.reset(seed=11)
    b.reset(seed=11)
    assert same(a.reset(), b.reset())


def test_pickling_mid_episode():
    env = coopfdi_env.parallel_env()
    env.reset(seed=5)
    for _ in range(10):
        env.step({a: np.array([0.5, 0.2], np.float32) for a in env.agents})
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(20):
        act = {a: np.array([0.3, -0.4], np.float32) for a in env.agents}
        assert same(env.step(act), clone.step(act))


def test_gym_pickling_and_seeding():
    env = gym.make("coopfdi_env/CoopRobots-v0")
    o1, i1 = env.reset(seed=2)
    clone = pickle.loads(pickle.dumps(env))
    act = np.full(6, 0.4, np.float32)
    assert same(env.step(act), clone.step(act))
    o2, i2 = env.reset(seed=2)
    assert np.array_equal(o1, o2) and i1 == i2


def test_info_keys_stable_and_fresh():
    env = coopfdi_env.parallel_env()
    _, infos = env.reset(
        seed=0, options={"faults": [{"agent": "robot_2", "fault": "sonar_offset", "onset_s": 0.5, "magnitude": 0.2}]}
    )
    keys = {a: set(i["truth"]) for a, i in infos.items()}
    assert keys["robot_0"] == {"fault", "onset_s", "magnitude", "in_collision"}
    assert infos["robot_2"]["truth"]["fault"] == "sonar_offset"
    prev = infos
    for _ in range(20):
        *_, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        assert {a: set(i["truth"]) for a, i in infos.items()} == keys
        assert all(infos[a]["truth"] is not prev[a]["truth"] for a in infos)
        prev = infos


def test_truncation_after_max_cycles():
    env = coopfdi_env.parallel_env(max_cycles=5)
    env.reset(seed=0)
    for _k in range(5):
        _, _, term, trunc, _ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        assert not any(term.values())
    assert all(trunc.values()) and env.agents == []


def test_rgb_array_frame():
    env = coopfdi_env.parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env.close()
    env.close()


def test_no_render_mode_returns_none():
    env = gym.make("coopfdi_env/SingleRobot-v0")
    env.reset(seed=0)
    with pytest.warns(UserWarning):
        assert env.unwrapped.render() is None
