"""ParallelVecEnv (coopfdi_env.task.vec) against what stable-baselines3 expects of a VecEnv."""

import numpy as np
import pytest

from coopfdi_env.task import make_task_parallel_env
from coopfdi_env.task.vec import ParallelVecEnv

CYCLES = 12


def _venv(n_envs=2, cycles=CYCLES):
    return ParallelVecEnv([lambda: make_task_parallel_env(max_cycles=cycles) for _ in range(n_envs)])


def _actions(venv, rng):
    return rng.uniform(-1, 1, (venv.num_envs, *venv.action_space.shape)).astype(np.float32)


def test_shapes_and_spaces():
    venv = _venv()
    assert venv.num_envs == 6 and venv.n_agents == 3
    env = venv.envs[0]
    assert venv.observation_space == env.observation_space("robot_0")
    assert venv.action_space == env.action_space("robot_0")
    obs = venv.reset()
    assert obs.shape == (6, 41) and obs.dtype == np.float32
    assert all(venv.observation_space.contains(o) for o in obs)
    assert len(venv.reset_infos) == 6 and "truth" in venv.reset_infos[4]


def test_seeding():
    a, b = _venv(), _venv()
    assert a.seed(5) == [5, 5, 5, 6, 6, 6]
    b.seed(5)
    oa, ob = a.reset(), b.reset()
    assert np.array_equal(oa, ob)
    assert [i["task"]["episode_seed"] for i in a.reset_infos] == [5, 5, 5, 6, 6, 6]
    # the seeds are used once: the next reset goes on from each env's own generator, the same way in both
    ra, rb = a.reset(), b.reset()
    assert np.array_equal(ra, rb) and not np.array_equal(ra, oa)
    # the robots of one env share its episode; the envs differ
    assert a.reset_infos[0]["task"]["episode_seed"] == a.reset_infos[2]["task"]["episode_seed"]
    assert a.reset_infos[0]["task"]["episode_seed"] != a.reset_infos[3]["task"]["episode_seed"]
    # same actions after the same seed: the same trajectory
    a.seed(9), b.seed(9)
    a.reset(), b.reset()
    rng_a, rng_b = np.random.default_rng(0), np.random.default_rng(0)
    for _ in range(5):
        sa, sb = a.step(_actions(a, rng_a)), b.step(_actions(b, rng_b))
        assert np.array_equal(sa[0], sb[0]) and np.array_equal(sa[1], sb[1])


def test_terminal_observation_truncation_and_auto_reset():
    venv = _venv()
    venv.seed(1)
    venv.reset()
    rng = np.random.default_rng(1)
    for step in range(1, CYCLES + 1):
        obs, rewards, dones, infos = venv.step(_actions(venv, rng))
        assert rewards.shape == (6,) and rewards.dtype == np.float32 and np.isfinite(rewards).all()
        assert all("TimeLimit.truncated" in i for i in infos)
        if step < CYCLES:
            assert not dones.any()
            assert not any("terminal_observation" in i for i in infos)
            last = obs
    assert dones.all()
    for k, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        term = info["terminal_observation"]
        assert term.shape == (41,) and venv.observation_space.contains(term)
        assert term[35] == pytest.approx(1.0)  # progress: the episode's last step
        assert obs[k][35] == 0.0  # the returned observation is the next episode's first
        assert not np.array_equal(term, last[k])
    # the new episodes run on
    obs, rewards, dones, infos = venv.step(_actions(venv, rng))
    assert not dones.any()


def test_ppo_learns_on_it_for_a_few_hundred_steps():
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    venv = _venv(n_envs=1, cycles=40)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=384)
    assert model.num_timesteps >= 384
    actions, _ = model.predict(venv.reset(), deterministic=True)
    assert actions.shape == (3, 3)


def test_attributes():
    venv = _venv()
    assert venv.get_attr("max_cycles") == [CYCLES] * 6  # reaches the core env through the wrappers
    assert venv.get_attr("possible_agents", indices=[4])[0] == ["robot_0", "robot_1", "robot_2"]
    assert venv.env_method("observation_space", "robot_0", indices=0)[0] == venv.observation_space
    assert venv.env_is_wrapped(object) == [False] * 6
    assert venv.render_mode is None


def test_bad_input():
    with pytest.raises(ValueError, match="at least one"):
        ParallelVecEnv([])
    env = make_task_parallel_env()
    with pytest.raises(ValueError, match="same instance"):
        ParallelVecEnv([lambda: env, lambda: env])
    with pytest.raises(TypeError, match="PettingZoo parallel envs"):
        ParallelVecEnv([lambda: object()])
    venv = _venv(n_envs=1)
    venv.reset()
    with pytest.raises(ValueError, match="expected 3 rows"):
        venv.step_async(np.zeros((2, 3), np.float32))
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()
