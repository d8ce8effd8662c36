"""The task and its option layer on the batched simulator: team k is the scalar env of seed s + k."""

import numpy as np
import pytest

from agents.ppo.vec import RobotVecEnv, training_batch
from agents.scripted import make_scripted
from coopfdi_env.task.batched import TaskEnv, TeamOptions
from coopfdi_env.task.options import OptionParams, option_obs_layout
from coopfdi_env.task.workers import WorkerBatch

from helpers.envs import identical as same
from helpers.hand_options import HandOptions
from helpers.hand_task import HandTask

AGENTS = ("robot_0", "robot_1", "robot_2")


def _rows(d: dict) -> np.ndarray:
    return np.stack([d[a] for a in AGENTS])


@pytest.mark.parametrize("plant", ["pymunk", "kinematic"])
def test_the_batched_task_is_the_scalar_task_of_each_seed(plant):
    """3 teams, 3 episodes of 100 steps each: the scripted-huddle policy drives (so robots meet and
    probe), with random probe requests on top. Observations, rewards, the last observations and
    the episodes' records equal the task by hand on the scalar FDI stack (tests.helpers.hand_task)
    at every step."""
    E, cycles = 3, 100
    batch = TaskEnv(E, plant=plant, max_cycles=cycles)
    scalar = [HandTask(plant=plant, max_cycles=cycles) for _ in range(E)]
    policies = [make_scripted("scripted-huddle", 3) for _ in range(E)]
    obs, _ = batch.reset(seed=40)
    sobs = []
    for k, (env, pol) in enumerate(zip(scalar, policies)):
        o, _ = env.reset(seed=40 + k)
        assert np.array_equal(obs[k], _rows(o))
        assert batch.episode_seed[k] == env.episode_seed
        pol.reset(env.episode_seed)
        sobs.append(o)
    rng = np.random.default_rng(0)
    faults, probes, meetings, ends = set(), 0, 0, 0
    for t in range(3 * cycles):
        acts = [pol(o) for pol, o in zip(policies, sobs)]
        for a in acts:
            for v in a.values():
                if rng.random() < 0.02:
                    v[2] = 1.0
        obs, rewards, terms, truncs, infos = batch.step(np.stack([_rows(a) for a in acts]))
        for k, env in enumerate(scalar):
            o, r, te, tr, _ = env.step(acts[k])
            assert np.array_equal(rewards[k], [r[a] for a in AGENTS]), (t, k)
            if tr["robot_0"]:
                assert truncs[k]
                assert np.array_equal(infos["final_obs"][k], _rows(o)), (t, k)
                assert infos["final_records"][k] == env.records
                faults |= {r.fault for r in env.records if r.fault is not None}
                probes += sum(r.probes for r in env.records)
                meetings += sum(r.meetings for r in env.records)
                ends += 1
                o, _ = env.reset()
                policies[k].reset(env.episode_seed)
            else:
                assert not truncs[k]
            assert np.array_equal(obs[k], _rows(o)), (t, k)
            sobs[k] = o
    assert ends == 3 * E
    assert len(faults) >= 4 and probes >= 3 and meetings >= 3, (faults, probes, meetings)


def test_the_batched_option_layer_is_the_scalar_task_driven_by_hand():
    """3 teams, 25 decisions (two resets): team k is the scalar task env of seed 7 + k driven by the
    option driver by hand (tests.helpers.hand_options): observations, rewards, infos (team_infos),
    the last observations, infos and records of each episode."""
    E = 3
    params = OptionParams(decision_steps=10)
    batch = TeamOptions(E, params, max_cycles=100)
    scalar = [HandOptions(params, max_cycles=100) for _ in range(E)]
    obs, infos = batch.reset(seed=7)
    for k, env in enumerate(scalar):
        o, i = env.reset(seed=7 + k)
        assert np.array_equal(obs[k], _rows(o)) and same(batch.team_infos(infos, k), i)
    rng = np.random.default_rng(1)
    ends = 0
    for t in range(25):  # 10 decisions an episode: two resets
        c = rng.integers(len(batch.names), size=(E, 3))
        obs, rewards, terms, truncs, infos = batch.step(c)
        for k, env in enumerate(scalar):
            o, r, te, tr, i = env.step({a: int(c[k, i]) for i, a in enumerate(AGENTS)})
            assert np.array_equal(rewards[k], [r[a] for a in AGENTS]), (t, k)
            assert bool(truncs[k]) is tr["robot_0"]
            if tr["robot_0"]:
                assert np.array_equal(infos["final_obs"][k], _rows(o))
                assert same(batch.team_infos(infos["final_info"], k), i)
                assert infos["final_records"][k] == env.task.records
                ends += 1
                o, i = env.reset()
            assert np.array_equal(obs[k], _rows(o)), (t, k)
            assert same(batch.team_infos(infos, k), i), (t, k)
    assert ends == 2 * E


def _option_batch(m):
    return training_batch(m, {"decision_steps": 10}, {"max_cycles": 50})


def test_worker_processes_give_the_one_batch_and_survive_bad_input():
    one = _option_batch(3)
    split = WorkerBatch(_option_batch, 3, workers=2)
    try:
        a, _ = one.reset(seed=11)
        b, _ = split.reset(seed=11)
        assert np.array_equal(a, b)
        rng = np.random.default_rng(3)
        for t in range(12):
            c = rng.integers(7, size=(3, 3))
            if t == 4:  # bad input in the second worker's share: named error, nothing changes
                bad = c.copy()
                bad[2, 1] = 7
                with pytest.raises(ValueError, match="expected ints in"):
                    split.step(bad)
                with pytest.raises(ValueError, match="actions"):
                    split.step(c[:2])
            ra, rb = one.step(c), split.step(c)
            for x, y in zip(ra[:4], rb[:4]):
                assert np.array_equal(x, y), t
            assert np.array_equal(one.action_masks(), split.action_masks())
            assert one.seed_states() == split.seed_states()
            assert ("final_obs" in ra[4]) == ("final_obs" in rb[4])
            if "final_obs" in ra[4]:
                assert np.array_equal(ra[4]["final_obs"], rb[4]["final_obs"])
                assert ra[4]["final_records"] == rb[4]["final_records"]
        assert split.records(2) == one.records(2)
        states = split.seed_states()
        split.set_seed_states(states[::-1])  # each worker takes its share's states
        assert split.seed_states() == states[::-1]
        with pytest.raises(ValueError, match="one per team"):
            split.set_seed_states(states[:2])
    finally:
        split.close()


def test_bad_choices_raise_and_change_nothing():
    a, b = TeamOptions(2, max_cycles=40), TeamOptions(2, max_cycles=40)
    a.reset(seed=5)
    b.reset(seed=5)
    good = np.array([[1, 2, 5], [6, 0, 3]])
    for bad, kind in (
        (np.array([[1, 2, 5], [6, 0, 7]]), ValueError),
        (np.array([[1, 2, 5]]), ValueError),
        (good + 0.5, ValueError),
    ):
        with pytest.raises(kind, match="choices"):
            a.step(bad)
    for x, y in zip(a.step(good)[:4], b.step(good)[:4]):
        assert np.array_equal(x, y)


def test_the_sb3_adapter_over_the_option_batch():
    venv = RobotVecEnv(TeamOptions(2, OptionParams(decision_steps=5), max_cycles=20))
    venv.seed(4)
    obs = venv.reset()
    assert obs.shape == (6, option_obs_layout(3)["all"].stop) and venv.reset_infos[3] == {"episode_seed": 5}
    assert venv.observation_space.contains(obs[0])
    ends = 0
    for _ in range(8):  # 4 decisions an episode
        venv.step_async(np.ones(6, dtype=np.int64))
        obs, rewards, dones, infos = venv.step_wait()
        assert rewards.shape == (6,) and np.all(np.isfinite(rewards))
        if dones.any():
            assert dones.all() and all(i["TimeLimit.truncated"] and "terminal_observation" in i for i in infos)
            ends += 1
    assert ends == 2
    assert all(venv.observation_space.contains(o) for o in obs)


def test_bad_task_actions_raise_and_change_nothing():
    a = TaskEnv(2, plant="kinematic", max_cycles=30)
    b = TaskEnv(2, plant="kinematic", max_cycles=30)
    a.reset(seed=8)
    b.reset(seed=8)
    good = np.zeros((2, 3, 3), np.float32)
    nan = good.copy()
    nan[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        a.step(nan)
    with pytest.raises(ValueError, match="actions"):
        a.step(good[:1])
    with pytest.raises(ValueError, match="actions"):
        a.step(np.zeros((2, 3, 2), np.float32))  # the task takes (wheels, probe request)
    for x, y in zip(a.step(good)[:4], b.step(good)[:4]):
        assert np.array_equal(x, y)
    with pytest.raises(ValueError, match="seed"):
        a.reset(seed="7")


def test_any_team_renders_as_its_scalar_task_env():
    """Team k's frames (BatchedTeamEnv.team_frames) are those of the task by hand on the scalar FDI
    stack of seed 3 + k, FDI panels included; the batch's render_mode renders team 0."""
    pytest.importorskip("pygame")
    batch = TaskEnv(2, render_mode="rgb_array", max_cycles=30)
    scalar = [HandTask(render_mode="rgb_array", max_cycles=30) for _ in range(2)]
    batch.reset(seed=3)
    for k, env in enumerate(scalar):
        env.reset(seed=3 + k)
    frames = [batch.env.team_frames(k) for k in range(2)]
    rng = np.random.default_rng(2)
    for t in range(12):
        acts = rng.uniform(-1, 1, (2, 3, 3)).astype(np.float32)
        batch.step(acts)
        for k, env in enumerate(scalar):
            env.step(dict(zip(AGENTS, acts[k])))
        if t % 4 == 3:
            want = [env.render() for env in scalar]
            assert all(f.render().tobytes() == w.tobytes() for f, w in zip(frames, want)), t
            assert batch.render().tobytes() == want[0].tobytes() and want[0].tobytes() != want[1].tobytes()
    for f in frames:
        f.close()
    batch.close()
