"""RobotVecEnv (agents.ppo.vec) over parallel envs (ParallelBatch) against what stable-baselines3 expects of a VecEnv."""

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from agents.ppo.parallel import ParallelBatch
from agents.ppo.vec import RobotVecEnv
from coopfdi_env.task import make_task_parallel_env

from helpers.target_env import TargetParallelEnv

CYCLES = 12


def _robots(env_fns):
    """The one VecEnv over PettingZoo parallel envs, one per team."""
    return RobotVecEnv(ParallelBatch(env_fns))


def _venv(n_envs=2, cycles=CYCLES):
    return _robots([lambda: make_task_parallel_env(max_cycles=cycles) for _ in range(n_envs)])


def _actions(venv, rng):
    return rng.uniform(-1, 1, (venv.num_envs, *venv.action_space.shape)).astype(np.float32)


def test_shapes_and_spaces():
    venv = _venv()
    assert venv.num_envs == 6 and venv.n_agents == 3
    env = venv.env.envs[0]
    assert venv.observation_space == env.observation_space("robot_0")
    assert venv.action_space == env.action_space("robot_0")
    obs = venv.reset()
    assert obs.shape == (6, 43) and obs.dtype == np.float32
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
        assert term.shape == (43,) and venv.observation_space.contains(term)
        assert term[37] == pytest.approx(1.0)  # progress: the episode's last step
        assert obs[k][37] == 0.0  # the returned observation is the next episode's first
        assert not np.array_equal(term, last[k])
    # the new episodes run on
    obs, rewards, dones, infos = venv.step(_actions(venv, rng))
    assert not dones.any()


def _mean_error(model, targets: np.ndarray) -> float:
    """Mean |a - t| of the model's deterministic actions (clipped to the action space by predict)."""
    actions, _ = model.predict(targets, deterministic=True)
    return float(np.mean(np.abs(actions - targets)))


def test_ppo_learns_the_optimal_policy_through_the_adapter():
    """PPO, one shared policy over 2 envs x 3 agents of TargetParallelEnv (optimal policy a = t).

    The bound, mean |a - t| <= 0.1 over 201 targets evenly spaced in [-1, 1]: a policy that
    ignores its observation cannot meet it. A deterministic one is a constant c, whose mean
    |c - t| over the grid is at least its value at c = 0, 0.5025, for certain. A random one
    (actions drawn independently of t) has an expected mean |a - t| of at least that too (the
    constant's, averaged over its actions; 2/3 for uniform actions), and the 201 terms are
    independent and in [0, 2], so by Hoeffding P(mean <= 0.1) <= exp(-2 * 201 * 0.4**2 / 2**2) = 1e-7.
    Nor can an adapter that sends one robot's action, observation or reward to another's row:
    each agent's reward depends on its own target only. The untrained model fails the bound
    (checked first); training takes 8,192 steps, seeded, a few seconds on one CPU thread
    (tests/conftest.py).
    """
    from stable_baselines3 import PPO

    parallel_api_test(TargetParallelEnv(), num_cycles=20)
    venv = _robots([TargetParallelEnv, TargetParallelEnv])
    venv.seed(0)
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=64,
        batch_size=128,
        learning_rate=3e-3,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    targets = np.linspace(-1.0, 1.0, 201, dtype=np.float32)[:, None]
    assert _mean_error(model, targets) > 0.4  # untrained: nearly the constant 0
    model.learn(total_timesteps=8192)
    assert model.num_timesteps >= 8192
    assert _mean_error(model, targets) <= 0.1


def test_env_is_wrapped_walks_the_pettingzoo_wrapper_chain():
    """SB3's semantics (DummyVecEnv: env_util.is_wrapped per sub-env) on the task's real wrappers."""
    from pettingzoo.utils.conversions import aec_to_parallel_wrapper, parallel_to_aec_wrapper
    from stable_baselines3.common.monitor import Monitor

    import coopfdi_env
    from coopfdi_env.sim.envs import CoopFDIParallelEnv
    from coopfdi_env.task import ParallelTaskEnv
    from coopfdi_env.wrappers import FlatInfo, ParallelContinuousFDI, ParallelCooperativeFDI, ParallelFlatInfo
    from coopfdi_env.wrappers.base import ParallelFDIWrapper

    # the task env is a base env (a view of its batch of one, no wrapper inside); FlatInfo wraps it
    task = _robots([lambda: FlatInfo(make_task_parallel_env()), make_task_parallel_env])
    assert task.env_is_wrapped(ParallelFlatInfo) == [True] * 3 + [False] * 3
    for cls in (ParallelTaskEnv, ParallelContinuousFDI, ParallelCooperativeFDI, ParallelFDIWrapper):
        assert task.env_is_wrapped(cls) == [False] * 6, cls
    for cls in (Monitor, aec_to_parallel_wrapper, CoopFDIParallelEnv):
        assert task.env_is_wrapped(cls) == [False] * 6, cls
    # one layer only, the other absent; the robots of an env share its answer; indices as SB3's
    mixed = _robots(
        [
            lambda: ParallelContinuousFDI(coopfdi_env.parallel_env()),
            lambda: ParallelCooperativeFDI(coopfdi_env.parallel_env()),
            coopfdi_env.parallel_env,
        ]
    )
    assert mixed.env_is_wrapped(ParallelContinuousFDI) == [True] * 3 + [False] * 6
    assert mixed.env_is_wrapped(ParallelCooperativeFDI) == [False] * 3 + [True] * 3 + [False] * 3
    assert mixed.env_is_wrapped(ParallelFlatInfo) == [False] * 9
    assert mixed.env_is_wrapped(ParallelCooperativeFDI, indices=4) == [True]
    assert mixed.env_is_wrapped(ParallelCooperativeFDI, indices=[8, 3, 0]) == [False, True, False]
    assert mixed.env_is_wrapped(ParallelContinuousFDI, indices=range(1, 4)) == [True, True, False]
    # through PettingZoo's conversions (a SuperSuit-style parallel -> AEC -> parallel round trip)
    round_trip = _robots(
        [lambda: aec_to_parallel_wrapper(parallel_to_aec_wrapper(ParallelCooperativeFDI(coopfdi_env.parallel_env())))]
    )
    assert round_trip.env_is_wrapped(ParallelCooperativeFDI) == [True] * 3
    assert round_trip.env_is_wrapped(aec_to_parallel_wrapper) == [True] * 3
    assert round_trip.env_is_wrapped(ParallelContinuousFDI) == [False] * 3
    # the factories are not classes: a clear error naming the class to pass
    from coopfdi_env.wrappers import ContinuousFDI

    with pytest.raises(TypeError, match=r"wrapper_class: expected a class, got .*ParallelContinuousFDI"):
        task.env_is_wrapped(ContinuousFDI)


def test_attributes():
    venv = _venv()
    assert venv.get_attr("max_cycles") == [CYCLES] * 6  # reaches the core env through the wrappers
    assert venv.get_attr("possible_agents", indices=[4])[0] == ["robot_0", "robot_1", "robot_2"]
    assert venv.env_method("observation_space", "robot_0", indices=0)[0] == venv.observation_space
    assert venv.render_mode is None


def test_bad_input():
    with pytest.raises(ValueError, match="at least one"):
        _robots([])
    env = make_task_parallel_env()
    with pytest.raises(ValueError, match="same instance"):
        _robots([lambda: env, lambda: env])
    with pytest.raises(TypeError, match="PettingZoo parallel envs"):
        _robots([lambda: object()])
    venv = _venv(n_envs=1)
    venv.reset()
    with pytest.raises(ValueError, match="expected 3 rows"):
        venv.step_async(np.zeros((2, 3), np.float32))
    with pytest.raises(RuntimeError, match="step_async"):
        venv.step_wait()


def test_the_parallel_batch_is_the_batched_backend_bit_for_bit():
    """ParallelBatch over the task's parallel envs has the batch interface of TaskEnv (exact seed
    mode), and the one VecEnv over either steps alike: over the same seeds and actions, the same
    observations, rewards, ends and last observations, bit for bit, for 200 steps across two
    episode ends; the robots' own infos pass through, a team's last step's at its end."""
    from coopfdi_env.task.batched import TaskEnv

    E, cycles, steps = 2, 80, 200
    parallel = ParallelBatch([lambda: make_task_parallel_env(max_cycles=cycles) for _ in range(E)])
    batch = TaskEnv(E, max_cycles=cycles)
    venvs = (
        _robots([lambda: make_task_parallel_env(max_cycles=cycles) for _ in range(E)]),
        RobotVecEnv(TaskEnv(E, max_cycles=cycles)),
    )
    (po, pi), (bo, bi) = parallel.reset(seed=3), batch.reset(seed=3)
    assert po.shape == (E, 3, 43) and po.dtype == np.float32 and np.array_equal(po, bo)
    seeds = [[i["task"]["episode_seed"] for i in team] for team in pi["robot_infos"]]
    assert seeds == [[s] * 3 for s in bi["episode_seed"].tolist()] == [[3] * 3, [4] * 3]
    for venv in venvs:
        venv.seed(5)
    assert np.array_equal(venvs[0].reset(), venvs[1].reset())
    seeds = [i["task"]["episode_seed"] for i in venvs[0].reset_infos]
    assert seeds == [i["episode_seed"] for i in venvs[1].reset_infos] == [5] * 3 + [6] * 3
    rng, ends = np.random.default_rng(0), 0
    for t in range(steps):
        actions = rng.uniform(-1, 1, (E, 3, 3)).astype(np.float32)
        p, b = parallel.step(actions), batch.step(actions)
        assert np.array_equal(p[0], b[0]) and np.array_equal(p[1], b[1].astype(np.float32)), t
        for x, y in zip(p[2:4], b[2:4]):
            assert x.shape == (E, 3) and np.array_equal(x, np.repeat(y[:, None], 3, axis=1)), t
        if b[2].any() or b[3].any():
            ends += 1
            assert np.array_equal(p[4]["final_obs"], b[4]["final_obs"]) and p[4]["_final_obs"].tolist() == [True] * E
            new = [[i["task"]["episode_seed"] for i in team] for team in p[4]["robot_infos"]]
            last = [[i["task"]["episode_seed"] for i in team] for team in p[4]["final_info"]["robot_infos"]]
            assert new == [[s] * 3 for s in b[4]["episode_seed"].tolist()] and new != last
        else:
            assert "final_obs" not in p[4]
        (vo, vr, vd, vi), (wo, wr, wd, wi) = (venv.step(actions.reshape(E * 3, 3)) for venv in venvs)
        assert np.array_equal(vo, wo) and np.array_equal(vr, wr) and np.array_equal(vd, wd), t
        for x, y in zip(vi, wi):  # the robot's own infos, then the contract's keys, the same
            assert list(x) == ["truth", "fdi", "task", *y] and x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            last = y.get("terminal_observation")
            assert last is None or np.array_equal(x["terminal_observation"], last)
        if vd.any():  # the step's infos are the ended episode's, the reset infos the next one's
            assert [i["task"]["episode_seed"] for i in vi] == seeds
            seeds = [i["task"]["episode_seed"] for i in venvs[0].reset_infos]
            assert seeds == [i["episode_seed"] for i in venvs[1].reset_infos] != [i["task"]["episode_seed"] for i in vi]
    assert ends == steps // cycles


def test_set_options_reach_each_team_once_on_both_backends():
    from coopfdi_env.task.batched import TaskEnv

    stuck = {"faults": [{"agent": "robot_0", "fault": "right_wheel_stuck", "onset_s": 0.0}]}
    parallel, batched = _venv(), RobotVecEnv(TaskEnv(2, max_cycles=CYCLES))
    for venv in (parallel, batched):
        venv.set_options([stuck] * 3 + [{}] * 3)  # team k takes its first sub-env's
        venv.seed(1)
    assert np.array_equal(parallel.reset(), batched.reset())
    truth = [batched.env.team_infos(batched.last_infos, k)["robot_0"]["truth"] for k in range(2)]
    assert parallel.reset_infos[0]["truth"] == truth[0] and parallel.reset_infos[3]["truth"] == truth[1]
    assert (truth[0]["fault"], truth[0]["onset_s"]) == ("right_wheel_stuck", 0.0)
    rng = np.random.default_rng(2)
    for _ in range(CYCLES):
        actions = _actions(parallel, rng)
        assert np.array_equal(parallel.step(actions)[0], batched.step(actions)[0])
    assert np.array_equal(parallel.reset(), batched.reset())  # used once: the next reset draws its own faults
    assert parallel.reset_infos[0]["truth"] != truth[0]
    with pytest.raises(ValueError, match="options"):
        parallel.set_options([stuck] * 2)


def test_attribute_calls_reach_each_team_env_once():
    """get_attr, env_method: one answer per index, each team's env read or called once; set_attr per team."""

    class Counting(TargetParallelEnv):
        calls = 0

        def ping(self):
            self.calls += 1
            return self.calls

    venv = _robots([Counting, Counting])
    assert venv.env_method("ping") == [1] * 6  # each team's env once, its answer to its 3 robots
    assert venv.env_method("ping", indices=[4, 0, 5]) == [2, 2, 2]
    assert venv.env_method("ping", indices=-6) == [3]  # SB3's indices: a negative one counts from the end
    assert venv.get_attr("calls") == [3] * 3 + [2] * 3
    venv.set_attr("calls", 10, indices=[1, 2])
    assert venv.get_attr("calls") == [10] * 3 + [2] * 3 and venv.has_attr("ping") and not venv.has_attr("pong")
    with pytest.raises(IndexError):
        venv.get_attr("calls", indices=6)


def test_get_images_renders_each_team():
    venv = _robots([lambda: make_task_parallel_env(max_cycles=CYCLES, render_mode="rgb_array") for _ in range(2)])
    venv.reset()
    images = venv.get_images()
    assert len(images) == 6 and images[0] is images[2] and images[0] is not images[3]
    assert images[0].ndim == 3 and images[0].shape[2] == 3 and images[0].dtype == np.uint8


def test_robots_end_per_robot_and_together():
    """Terminations and truncations per robot: SB3's TimeLimit.truncated is each robot's own; a
    team whose robots do not end together is a clear error."""

    class OneTerminates(TargetParallelEnv):
        def step(self, actions):
            obs, rewards, terms, truncs, infos = super().step(actions)
            if truncs.get("agent_0"):
                terms["agent_0"] = True
            return obs, rewards, terms, truncs, infos

    class OneEnds(TargetParallelEnv):
        def step(self, actions):
            obs, rewards, terms, truncs, infos = super().step(actions)
            return obs, rewards, terms, {**truncs, "agent_1": False}, infos

    venv = _robots([lambda: OneTerminates(episode_steps=2)])
    venv.reset()
    venv.step(np.zeros((3, 1), np.float32))
    _, _, dones, infos = venv.step(np.zeros((3, 1), np.float32))
    assert dones.all() and [i["TimeLimit.truncated"] for i in infos] == [False, True, True]
    venv = _robots([lambda: OneEnds(episode_steps=1)])
    venv.reset()
    with pytest.raises(RuntimeError, match="end together"):
        venv.step(np.zeros((3, 1), np.float32))


def test_the_parallel_batch_refuses_what_it_cannot_batch():
    from gymnasium import spaces

    class Wider(TargetParallelEnv):
        def action_space(self, agent):
            return spaces.Box(-1.0, 1.0, (2,), np.float32) if agent == "agent_2" else self._space

    with pytest.raises(ValueError, match="identical spaces"):
        ParallelBatch([Wider])
    with pytest.raises(ValueError, match="agents"):
        ParallelBatch([TargetParallelEnv, lambda: TargetParallelEnv(n_agents=2)])
    batch = ParallelBatch([TargetParallelEnv, TargetParallelEnv])
    batch.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions: expected shape \(2, 3, 1\)"):
        batch.step(np.zeros((6, 1), np.float32))
    with pytest.raises(TypeError, match="ParallelBatch"):
        RobotVecEnv([TargetParallelEnv])
