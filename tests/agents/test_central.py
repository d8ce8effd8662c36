"""The centralised critic (agents.ppo.central): the actor reads its robot only, the critic its team."""

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO

from agents.ppo.central import CentralCriticPolicy, VecTeamObs, team_view
from agents.ppo.parallel import ParallelBatch
from agents.ppo.vec import RobotVecEnv
from coopfdi_env.task.options import ParallelTeamOptions


def test_team_view_puts_each_robot_first_then_its_peers():
    obs = np.arange(6.0).reshape(3, 2)
    view = team_view(obs)
    assert view.shape == (3, 6)
    assert view[0].tolist() == [0, 1, 2, 3, 4, 5] and view[1].tolist() == [2, 3, 4, 5, 0, 1]


def test_vec_team_obs_over_the_option_env():
    venv = VecTeamObs(RobotVecEnv(ParallelBatch([ParallelTeamOptions, ParallelTeamOptions])), 3)
    venv.seed(0)
    obs = venv.reset()
    d = ParallelTeamOptions.decision_space(3).shape[0]
    assert obs.shape == (6, 3 * d)
    assert np.array_equal(obs[0, d : 2 * d], obs[1, :d]) and np.array_equal(obs[3, :d], obs[5, d : 2 * d])
    obs, *_ = venv.step(np.zeros(6, dtype=np.int64))
    assert obs.shape == (6, 3 * d)
    venv.close()


def test_actor_ignores_the_peers_part_and_the_critic_reads_it():
    space = spaces.Box(-1.0, 1.0, (12,), np.float32)
    policy = CentralCriticPolicy(space, spaces.Discrete(4), lambda _: 3e-4, local_dim=4, net_arch=[16, 16])
    rng = np.random.default_rng(0)
    x = torch.as_tensor(rng.uniform(-1, 1, (5, 12)), dtype=torch.float32)
    y = x.clone()
    y[:, 4:] = torch.as_tensor(rng.uniform(-1, 1, (5, 8)), dtype=torch.float32)
    with torch.no_grad():
        pa, pb = policy.get_distribution(x).distribution.probs, policy.get_distribution(y).distribution.probs
        va, vb = policy.predict_values(x), policy.predict_values(y)
    assert torch.equal(pa, pb)
    assert not torch.equal(va, vb)


def test_a_central_critic_model_saves_and_loads(tmp_path):
    venv = VecTeamObs(RobotVecEnv(ParallelBatch([ParallelTeamOptions])), 3)
    d = ParallelTeamOptions.decision_space(3).shape[0]
    model = PPO(CentralCriticPolicy, venv, n_steps=8, batch_size=8, policy_kwargs={"local_dim": d}, seed=0)
    model.save(tmp_path / "m.zip")
    loaded = PPO.load(tmp_path / "m.zip")
    assert isinstance(loaded.policy, CentralCriticPolicy) and loaded.policy.local_dim == d
    obs = venv.reset()
    assert np.array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    venv.close()
