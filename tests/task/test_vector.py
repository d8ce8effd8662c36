"""The vector entry points: ``gymnasium.make_vec`` on every coopfdi id gives the batch, equal to
``SyncVectorEnv`` of the scalar envs (with ``FlatInfo``), in both autoreset modes; Gymnasium's
vector wrappers and TorchRL's ``GymWrapper`` take it. The task's scalar gym ids are views of the
batch of one: what holds them to the task's definition is tests/task/test_task.py's comparison with
the task by hand on the FDI wrappers (``test_the_task_envs_are_the_task_by_hand``); here the batch
of E is compared with E batches of one (their orchestration: seeds, autoresets, the vector API)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import coopfdi_env
from coopfdi_env import FlatInfo
from coopfdi_env.task.vector import TeamVectorEnv

IDS = {
    "coopfdi_env/SingleRobot-v0": dict(max_steps=25, max_episode_steps=15),
    "coopfdi_env/CoopRobots-v0": dict(max_steps=25, max_episode_steps=15),
    "coopfdi_env/TeamDiagnosis-v0": dict(max_cycles=25, max_episode_steps=15),
    "coopfdi_env/SingleDiagnosis-v0": dict(max_cycles=25, max_episode_steps=15),
    "coopfdi_env/TeamOptions-v1": dict(max_cycles=30),  # 3 decisions of 10 control steps
}
MODES = ["NextStep", "SameStep"]


def _sync(env_id: str, num_envs: int, mode: str, **kwargs):
    return gym.make_vec(
        env_id,
        num_envs,
        vectorization_mode="sync",
        wrappers=[lambda e: FlatInfo(e, truth=True)],
        vector_kwargs={"autoreset_mode": AutoresetMode(mode)},
        **kwargs,
    )


def _legal(env, rng):
    """Random actions; on the option layer, random legal options (the masks of either vector env)."""
    if not isinstance(env.single_action_space, gym.spaces.MultiDiscrete):
        return rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
    n_opt = int(env.single_action_space.nvec[0])
    masks = env.action_masks().reshape(env.num_envs, -1, n_opt)
    return (rng.random(masks.shape) * masks).argmax(axis=2)


def _assert_same_infos(a: dict, b: dict, where: str) -> None:
    assert set(a) == set(b), f"{where}: keys differ: {set(a) ^ set(b)}"
    for key in b:
        if key == "final_obs":
            assert all(np.array_equal(x, y) for x, y in zip(a[key], b[key], strict=True)), f"{where}: final_obs"
        elif isinstance(b[key], dict):
            _assert_same_infos(a[key], b[key], f"{where}/{key}")
        else:
            assert a[key].dtype == b[key].dtype and np.array_equal(a[key], b[key]), f"{where}: {key} differs"


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("env_id", list(IDS))
def test_make_vec_is_the_sync_vector_env_of_the_scalar_envs(env_id, mode):
    """Exact seed mode: observations, rewards, ends and every flat info (the truth included) equal
    ``SyncVectorEnv`` of the scalar envs step by step, through two episode ends and autoresets."""
    kwargs = IDS[env_id]
    fast = gym.make_vec(env_id, 3, vectorization_mode="vector_entry_point", autoreset_mode=mode, truth=True, **kwargs)
    slow = _sync(env_id, 3, mode, **kwargs)
    assert (
        isinstance(fast, TeamVectorEnv)
        and fast.autoreset_mode == fast.metadata["autoreset_mode"] == slow.autoreset_mode
    )
    assert fast.single_observation_space == slow.single_observation_space
    assert fast.single_action_space == slow.single_action_space
    obs_f, info_f = fast.reset(seed=21)
    obs_s, info_s = slow.reset(seed=21)
    assert np.array_equal(obs_f, obs_s)
    _assert_same_infos(info_f, info_s, "reset")
    rng, ends, t = np.random.default_rng(3), 0, 0
    masks = isinstance(fast.single_action_space, gym.spaces.MultiDiscrete)
    while ends < 2 or t < 4:
        if masks:
            assert np.array_equal(fast.action_masks(), np.stack(slow.call("action_masks")))
        a = _legal(fast, rng)
        out_f, out_s = fast.step(a), slow.step(a)
        for name, x, y in zip(("obs", "rewards", "terminations", "truncations"), out_f[:4], out_s[:4]):
            assert np.array_equal(x, y), f"step {t}: {name} differ"
        _assert_same_infos(out_f[4], out_s[4], f"step {t}")
        ends += int(out_f[3].any())
        t += 1
        assert t < 200
    assert ends == 2


@pytest.mark.parametrize("env_id", list(IDS))
def test_make_vec_defaults_to_the_batch_with_no_truth_and_no_nan(env_id):
    env = gym.make_vec(env_id, 2, **IDS[env_id])
    assert isinstance(env, TeamVectorEnv) and env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    rng = np.random.default_rng(0)
    _, infos = env.reset(seed=0)
    for _ in range(40):
        assert not [k for k in infos if "truth" in k], "ground truth in the infos by default"
        for key, value in infos.items():
            assert np.issubdtype(value.dtype, np.number) or value.dtype == bool, key
            assert np.isfinite(value.astype(float)).all(), f"{key} is not finite"
        obs, _, _, _, infos = env.step(_legal(env, rng))
        assert obs in env.observation_space


def test_gymnasium_vector_wrappers_in_next_step_mode():
    """NormalizeObservation, ClipAction and RecordEpisodeStatistics (which refuse same-step autoreset)
    take the batch: the episode statistics are the rewards summed and the steps counted."""
    env = gym.make_vec("coopfdi_env/TeamDiagnosis-v0", 4, max_cycles=25, max_episode_steps=12)
    norm = gym.wrappers.vector.NormalizeObservation(gym.wrappers.vector.ClipAction(env))
    env = gym.wrappers.vector.RecordEpisodeStatistics(norm)
    env.reset(seed=5)
    rng, total = np.random.default_rng(1), np.zeros(4)
    for _ in range(12):
        obs, rew, term, trunc, infos = env.step(rng.uniform(-2.0, 2.0, env.action_space.shape))  # clipped
        total += rew
        assert np.isfinite(obs).all()
    assert trunc.all() and "episode" in infos and infos["_episode"].all()
    assert np.allclose(infos["episode"]["r"], total) and (infos["episode"]["l"] == 12).all()
    obs, rew, term, trunc, _ = env.step(env.action_space.sample())  # the next episodes' first step
    assert not (term | trunc).any() and (rew == 0.0).all()
    assert not np.allclose(norm.obs_rms.var, 1.0)  # the running statistics moved


def test_the_ended_episodes_ledgers_are_kept():
    """``final_records[k]``: sub-env k's ledger of the episode that just ended, as the scalar env's records
    at its end (the task's records hold each robot's diagnosis and reward terms)."""
    kwargs = dict(max_cycles=25, max_episode_steps=12)
    env = gym.make_vec("coopfdi_env/TeamDiagnosis-v0", 2, **kwargs)
    scalar = gym.make("coopfdi_env/TeamDiagnosis-v0", **kwargs)
    env.reset(seed=8)
    scalar.reset(seed=9)  # sub-env 1
    rng = np.random.default_rng(2)
    for _ in range(12):
        a = rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)
        env.step(a)
        scalar.step(a[1])
    assert set(env.unwrapped.final_records) == {0, 1}
    ledger = env.unwrapped.final_records[1]
    assert len(ledger) == 3 and ledger == scalar.get_wrapper_attr("records")
    assert env.unwrapped.records(1) != ledger  # the next episode's, begun


def test_same_step_layout_is_gymnasiums():
    env = gym.make_vec("coopfdi_env/CoopRobots-v0", 2, max_episode_steps=3, autoreset_mode=AutoresetMode.SAME_STEP)
    env.reset(seed=0)
    for _ in range(3):
        obs, _, _, trunc, infos = env.step(env.action_space.sample())
    assert trunc.all() and infos["_final_obs"].all() and infos["_final_info"].all()
    assert infos["final_obs"].dtype == object and infos["final_obs"][1].shape == env.single_observation_space.shape
    assert not np.array_equal(infos["final_obs"][0], obs[0])  # the last observation, not the reset's


@pytest.mark.parametrize("env_id", list(IDS))
def test_torchrl_gym_wrapper_on_the_batch(env_id):
    """TorchRL's ``GymWrapper`` on the batch in same-step mode: specs pass, no truth in them."""
    pytest.importorskip("torchrl")
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = GymWrapper(
            gym.make_vec(env_id, 2, autoreset_mode="SameStep", **IDS[env_id]), categorical_action_encoding=True
        )
        check_env_specs(env, seed=0)
        td = env.rollout(35, break_when_any_done=False)
    assert td.batch_size == (2, 35)
    keys = [k if isinstance(k, str) else "/".join(k) for k in env.full_observation_spec.keys(True, True)]
    assert "observation" in keys and not [k for k in keys if "truth" in k]


def test_bad_input_raises_and_the_env_steps_on():
    env = gym.make_vec("coopfdi_env/TeamDiagnosis-v0", 2, max_cycles=25, max_episode_steps=10)
    env.reset(seed=0)
    for bad in (np.zeros((2, 8), np.float32), np.full((2, 9), np.nan, np.float32), "left"):
        with pytest.raises((ValueError, TypeError), match="actions"):
            env.step(bad)
    env.step(np.zeros((2, 9), np.float32))
    opts = gym.make_vec("coopfdi_env/TeamOptions-v1", 2, max_cycles=30)
    opts.reset(seed=0)
    for bad in (np.full((2, 3), 7), np.zeros((2, 2), int), np.full((2, 3), 0.5)):
        with pytest.raises(ValueError, match="actions"):
            opts.step(bad)
    opts.step(np.zeros((2, 3), int))
    with pytest.raises(ValueError, match="autoreset_mode"):
        gym.make_vec("coopfdi_env/CoopRobots-v0", 2, autoreset_mode="Disabled")
    with pytest.raises(ValueError, match="max_episode_steps"):
        gym.make_vec("coopfdi_env/TeamOptions-v1", 2, max_episode_steps=10)
    with pytest.raises(TypeError, match="batch"):
        TeamVectorEnv(coopfdi_env.parallel_env())
    with pytest.raises(AttributeError, match="option layer"):
        env.unwrapped.action_masks()
