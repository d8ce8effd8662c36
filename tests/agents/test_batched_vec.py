"""The SB3 VecEnv over the batched env: one sub-env per robot, SB3's auto-reset contract, PPO runs on it."""

import numpy as np
import pytest
from stable_baselines3 import PPO

from agents.ppo.vec import RobotVecEnv
from coopfdi_env.wrappers.batched import batched_env


def test_sub_envs_are_robots_and_episodes_end_together():
    venv = RobotVecEnv(batched_env(2, plant="kinematic", seed_mode="fast", layers="continuous", max_cycles=4))
    assert venv.num_envs == 6 and venv.observation_space.shape == (venv.env.obs_dim,)
    assert venv.seed(7) == [7, 7, 7, 8, 8, 8]
    obs = venv.reset()
    again = RobotVecEnv(batched_env(2, plant="kinematic", seed_mode="fast", layers="continuous", max_cycles=4))
    again.seed(7)
    assert np.array_equal(obs, again.reset())  # seeded: the same first observations
    for t in range(4):
        obs, rewards, dones, infos = venv.step(np.zeros((6, 2), np.float32))
        assert dones.all() == (t == 3) and rewards.shape == (6,)
    assert all(info["TimeLimit.truncated"] and "terminal_observation" in info for info in infos)
    assert not np.array_equal(infos[0]["terminal_observation"], obs[0])  # obs is the next episode's first


def test_ppo_learns_on_it():
    venv = RobotVecEnv(
        batched_env(2, plant="kinematic", seed_mode="fast", layers="continuous", probe="policy", max_cycles=20)
    )
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2 * 16 * 6)
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (6, 3)


def test_a_snapshot_restores_the_batch_exactly_across_episode_ends():
    """Taken mid-episode, after a same-step reset: a new VecEnv restored from it steps as the original, bit for bit."""
    from coopfdi_env.task.batched import TeamOptions
    from coopfdi_env.task.options import OptionParams

    def make():
        return RobotVecEnv(TeamOptions(2, OptionParams(decision_steps=10), max_cycles=100))

    a = make()
    a.seed(7)
    a.reset()
    rng = np.random.default_rng(0)
    choices = [rng.integers(0, 7, size=6) for _ in range(40)]
    for c in choices[:14]:  # one episode end (10 decisions), then 4 decisions into the next
        a.step(c)
    snap = a.snapshot()
    assert len(snap["actions"]) == 4
    b = make()
    b.restore(snap)
    for t, c in enumerate(choices[14:]):
        for x, y in zip(a.step(c)[:3], b.step(c)[:3]):
            assert np.array_equal(x, y), t
    with pytest.raises(ValueError, match="snapshot"):
        b.restore({"seeds": []})
