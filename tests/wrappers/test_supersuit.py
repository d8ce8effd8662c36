"""The SuperSuit route to stable-baselines3, with both FDI layers on.

``pettingzoo_env_to_vec_env_v1`` makes one sub-env per robot; ``concat_vec_envs_v1`` clones that
with cloudpickle (``num_vec_envs`` copies, so the env must pickle, at any ``num_cpus``) and runs
the clones in this process (``num_cpus`` 0 or 1: SuperSuit uses ``ConcatVecEnv`` for both) or in
worker processes (``num_cpus`` >= 2: ``ProcConcatVec``).

Three SuperSuit 3.11 limitations (``agents.ppo.vec.RobotVecEnv`` over ``ParallelBatch``, the project's own
adapter, has none of them); the first two are worked around here:

* ``SB3VecEnvWrapper.seed`` (and ``reset(seed=...)``, which calls it) forwards to the Gymnasium
  vector env, which has no ``seed`` in Gymnasium 1.x: ``AttributeError``; so ``PPO(seed=...)``
  fails. Seed the vector env under it instead, ``vec.venv.reset(seed=s)`` (clone k gets ``s + k``),
  and seed torch/numpy with SB3's ``set_random_seed``.
* The clones are exact copies, generators included; unseeded, they all play the same episode.
* Its SB3 wrapper reports ``dones`` without ``TimeLimit.truncated``, so SB3 treats the truncation
  at ``max_cycles`` as a termination (no bootstrap from the last value).
"""

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.wrappers import ContinuousFDI, CooperativeFDI

ss = pytest.importorskip("supersuit")
pytest.importorskip("stable_baselines3")

MAX_CYCLES = 40
STACKS = {
    "layers": lambda: ContinuousFDI(CooperativeFDI(coopfdi_env.parallel_env(max_cycles=MAX_CYCLES))),
    "task": lambda: coopfdi_env.make_task_parallel_env(max_cycles=MAX_CYCLES),
}
OBS_DIM = {"layers": 11, "task": 43}
ACT_DIM = {"layers": 2, "task": 3}


def _vec(name, num_vec_envs, num_cpus):
    env = ss.pettingzoo_env_to_vec_env_v1(STACKS[name]())
    return ss.concat_vec_envs_v1(env, num_vec_envs, num_cpus=num_cpus, base_class="stable_baselines3")


@pytest.mark.parametrize("num_cpus, num_vec_envs", [(0, 1), (1, 2), (2, 2)])
@pytest.mark.parametrize("name", list(STACKS))
def test_vec_env_reset_step_shapes(name, num_cpus, num_vec_envs):
    vec = _vec(name, num_vec_envs, num_cpus)
    try:
        n = 3 * num_vec_envs
        assert vec.num_envs == n
        assert vec.observation_space.shape == (OBS_DIM[name],) and vec.action_space.shape == (ACT_DIM[name],)
        assert type(vec.venv).__name__ == ("ProcConcatVec" if num_cpus >= 2 else "ConcatVecEnv")
        if num_vec_envs > 1:  # the clones are exact: unseeded, they play the same episode
            obs = vec.reset()
            assert np.array_equal(obs[:3], obs[3:])
        vec.venv.reset(seed=0)  # the seeding SuperSuit's SB3 wrapper cannot do (module docstring)
        obs = vec.reset()
        assert obs.shape == (n, OBS_DIM[name]) and obs.dtype == np.float32
        if num_vec_envs > 1:
            assert not np.array_equal(obs[:3], obs[3:])  # seeded: two different episodes
        rng = np.random.default_rng(0)
        for t in range(MAX_CYCLES + 5):
            actions = rng.uniform(-1, 1, (n, ACT_DIM[name])).astype(np.float32)
            obs, rewards, dones, infos = vec.step(actions)
            assert obs.shape == (n, OBS_DIM[name]) and rewards.shape == (n,) and dones.shape == (n,)
            assert len(infos) == n and all(vec.observation_space.contains(o) for o in obs)
            assert all(set(info["fdi"]) == {"continuous", "cooperative"} for info in infos)
            assert dones.all() == (t == MAX_CYCLES - 1) and dones.any() == dones.all()  # the team ends together
            if dones.all():  # truncated: the last observations in the infos, the new episode's first in obs
                assert all(info["terminal_observation"].shape == (OBS_DIM[name],) for info in infos)
    finally:
        vec.close()


@pytest.mark.parametrize("name, num_cpus", [("layers", 0), ("task", 2)])
def test_sb3_ppo_learns(name, num_cpus):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import set_random_seed

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a tiny network: more threads only contend (16 ms a layer on a busy 2-core box)
    vec = _vec(name, 2, num_cpus)
    try:
        set_random_seed(0)
        vec.venv.reset(seed=0)
        model = PPO("MlpPolicy", vec, n_steps=32, batch_size=64, n_epochs=2, device="cpu", verbose=0)
        before = [p.detach().clone() for p in model.policy.parameters()]
        model.learn(total_timesteps=300)
        assert model.num_timesteps >= 300
        after = list(model.policy.parameters())
        assert any(not np.array_equal(a.detach().numpy(), b.numpy()) for a, b in zip(after, before))
        assert all(np.isfinite(p.detach().numpy()).all() for p in after)
        actions, _ = model.predict(vec.reset(), deterministic=True)
        assert actions.shape == (6, ACT_DIM[name])
    finally:
        vec.close()
        torch.set_num_threads(threads)
