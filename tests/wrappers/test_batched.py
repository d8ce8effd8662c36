"""The batched env: exact seed mode equals the scalar env team by team, bit for bit; bad input; adapters."""

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.control.meeting import MeetingPolicy
from coopfdi_env.sim.faults import FaultDistribution
from coopfdi_env.task.vector import TeamVectorEnv
from coopfdi_env.wrappers.batched import batched_env, team_info

AGENTS = ("robot_0", "robot_1", "robot_2")
# more faulty robots than the default (60 %), so a short run covers several faults of both layers
FAULTY = FaultDistribution(p_healthy=0.1, p_actuator=0.45, p_sensor=0.45, onset_range_s=(1.0, 15.0))


def _scalar(k_seed: int, max_cycles: int, probe: str):
    env = coopfdi_env.parallel_env(plant="kinematic", faults=FAULTY, max_cycles=max_cycles)
    env = coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(env, probe=probe))
    obs, infos = env.reset(seed=k_seed)
    return env, obs, infos


def _assert_team(obs_b, infos_b, k, obs_s, infos_s, step):
    rows = np.stack([obs_s[a] for a in AGENTS])
    assert np.array_equal(obs_b[k], rows), f"team {k}, step {step}: observations differ"
    assert team_info(infos_b, k) == {a: infos_s[a] for a in AGENTS}, f"team {k}, step {step}: infos differ"


@pytest.mark.parametrize("probe", ["auto"])
def test_exact_mode_is_the_scalar_env_team_by_team(probe):
    """1,000 steps of 4 teams (two episodes of 600 and 400 steps each, so the auto-reset too) under the
    scripted meeting policy: observations, layer-1 probabilities and diagnoses, layer-2 statuses equal."""
    E, seed, max_cycles, steps = 4, 70, 600, 1000
    batch = batched_env(
        E, plant="kinematic", layers="both", seed_mode="exact", faults=FAULTY, max_cycles=max_cycles, probe=probe
    )
    obs_b, infos_b = batch.reset(seed=seed)
    teams = [_scalar(seed + k, max_cycles, probe) for k in range(E)]
    policies = [MeetingPolicy(3, seed=k) for k in range(E)]
    faults_seen, statuses_seen, isolated_seen = set(), set(), set()
    for k, (_, obs_s, infos_s) in enumerate(teams):
        _assert_team(obs_b, infos_b, k, obs_s, infos_s, 0)
    obs_scalar = [t[1] for t in teams]
    for step in range(1, steps + 1):
        acts = [policies[k](obs_scalar[k]) for k in range(E)]
        actions = np.stack([np.stack([a[agent] for agent in AGENTS]) for a in acts]).astype(np.float32)
        obs_b, _, _, trunc_b, infos_b = batch.step(actions)
        for k, (env, _, _) in enumerate(teams):
            obs_s, _, _, trunc_s, infos_s = env.step(acts[k])
            assert bool(trunc_b[k]) == trunc_s["robot_0"]
            if trunc_s["robot_0"]:
                final = team_info(infos_b["final_info"], k)
                assert np.array_equal(infos_b["final_obs"][k], np.stack([obs_s[a] for a in AGENTS]))
                assert final == {a: infos_s[a] for a in AGENTS}, f"team {k}: last infos differ"
                obs_s, infos_s = env.reset(seed=seed + k + E)  # the batch's seed for the team's second episode
                policies[k].reset(seed=k)
            obs_scalar[k] = obs_s
            _assert_team(obs_b, infos_b, k, obs_s, infos_s, step)
            for a in AGENTS:
                faults_seen.add(infos_s[a]["truth"]["fault"])
                isolated_seen.add(infos_s[a]["fdi"]["continuous"]["isolated"])
                statuses_seen.update(infos_s[a]["fdi"]["cooperative"][s]["status"] for s in ("sonar", "compass"))
    # the run exercised what it claims to: several faults, isolations by layer 1, layer-2 verdicts
    assert len(faults_seen - {None}) >= 4, faults_seen
    assert len(isolated_seen - {None}) >= 1, isolated_seen
    assert {"ok"} <= statuses_seen, statuses_seen


def test_fast_mode_starts_the_scalar_episodes_and_keeps_stepping():
    batch = batched_env(8, plant="kinematic", layers="both", seed_mode="fast")
    obs, infos = batch.reset(seed=5)
    scalar = coopfdi_env.parallel_env(plant="kinematic")
    for k in (0, 7):
        _, s_infos = scalar.reset(seed=5 + k)
        assert [team_info(infos, k)[a]["truth"] for a in AGENTS] == [s_infos[a]["truth"] for a in AGENTS]
    assert obs.shape == (8, 3, batch.obs_dim) and obs.dtype == np.float32
    rng = np.random.default_rng(0)
    for _ in range(50):
        obs, rew, term, trunc, infos = batch.step(rng.uniform(-1, 1, (8, 3, 2)).astype(np.float32))
    p = infos["probabilities"]
    assert np.all(np.isfinite(obs)) and np.allclose(p.sum(axis=2), 1.0, atol=1e-12)
    assert rew.shape == (8, 3) and term.shape == trunc.shape == (8,)


@pytest.mark.parametrize(
    "bad, error",
    [
        (np.zeros((2, 3, 3), np.float32), ValueError),  # wrong shape
        (np.full((2, 3, 2), np.nan, np.float32), ValueError),
        (np.full((2, 3, 2), np.inf, np.float32), ValueError),
        (np.zeros((2, 3, 2), dtype=object), TypeError),
        ("left", TypeError),
    ],
)
def test_bad_actions_raise_and_the_batch_steps_on(bad, error):
    batch = batched_env(2, plant="kinematic", layers="both", seed_mode="exact")
    twin = batched_env(2, plant="kinematic", layers="both", seed_mode="exact")
    batch.reset(seed=1)
    twin.reset(seed=1)
    ok = np.full((2, 3, 2), 0.5, np.float32)
    batch.step(ok)
    twin.step(ok)
    with pytest.raises(error, match="actions"):
        batch.step(bad)
    a, *_ = batch.step(ok)
    b, *_ = twin.step(ok)
    assert np.array_equal(a, b)  # the failed call changed nothing


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"num_envs": 0}, ValueError, "num_envs"),
        ({"num_envs": 2.0}, TypeError, "num_envs"),
        ({"num_envs": 2, "layers": "all"}, ValueError, "layers"),
        ({"num_envs": 2, "seed_mode": "exactly"}, ValueError, "seed_mode"),
        ({"num_envs": 2, "plant": "box2d"}, ValueError, "plant"),
    ],
)
def test_bad_configuration_is_named(kwargs, error, match):
    with pytest.raises(error, match=match):
        batched_env(**kwargs)


def test_pymunk_plant_feeds_the_same_batched_layers():
    batch = batched_env(2, plant="pymunk", layers="both", seed_mode="exact")
    obs_b, _ = batch.reset(seed=3)
    env = coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(coopfdi_env.parallel_env(plant="pymunk")))
    obs_s, _ = env.reset(seed=4)
    assert np.array_equal(obs_b[1], np.stack([obs_s[a] for a in AGENTS]))
    act = np.full((2, 3, 2), 0.7, np.float32)
    for _ in range(30):
        obs_b, _, _, _, infos_b = batch.step(act)
        obs_s, _, _, _, infos_s = env.step({a: act[1, i] for i, a in enumerate(AGENTS)})
    assert np.array_equal(obs_b[1], np.stack([obs_s[a] for a in AGENTS]))
    assert team_info(infos_b, 1) == {a: infos_s[a] for a in AGENTS}


def test_gymnasium_vector_adapter_on_a_batch_with_layer_1():
    """``TeamVectorEnv`` over a batch of any layers (autoreset left to it): spaces, shapes, the end."""
    batch = batched_env(3, plant="kinematic", layers="continuous", seed_mode="fast", max_cycles=5, autoreset=False)
    venv = TeamVectorEnv(batch, autoreset_mode="SameStep")
    obs, infos = venv.reset(seed=0)
    assert obs.shape == venv.observation_space.shape == (3, 3 * batch.obs_dim)
    assert infos["continuous_probabilities"].shape == (3, 3, 8)
    for _ in range(5):
        obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
    assert trunc.all() and infos["_final_obs"].all() and infos["final_obs"][0].shape == obs.shape[1:]
    assert rew.shape == (3,) and obs in venv.observation_space
    with pytest.raises(ValueError, match="autoreset=False"):
        TeamVectorEnv(batched_env(2, layers="none"))


def test_hostile_actions_keep_every_number_finite():
    """Saturated, alternating and stuck commands on every team: observations and probabilities stay
    finite, and each robot's probabilities sum to 1 within 1e-12 (the benchmark runs 10^6 team-steps)."""
    E = 48
    batch = batched_env(E, plant="kinematic", layers="both", seed_mode="fast", faults=FAULTY, probe="policy")
    obs, _ = batch.reset(seed=11)
    kinds = np.arange(E) % 3
    for t in range(400):
        act = np.empty((E, 3, 3), np.float32)
        act[kinds == 0] = 1.0  # saturated
        act[kinds == 1] = 1.0 if t % 2 else -1.0  # alternating every step
        act[kinds == 2] = np.array([1.0, -1.0, 1.0], np.float32)  # spinning on the spot, probing
        obs, _, _, _, infos = batch.step(act)
        assert np.isfinite(obs).all()
        assert np.isfinite(infos["probabilities"]).all()
        assert np.abs(infos["probabilities"].sum(axis=2) - 1.0).max() <= 1e-12


def test_fast_mode_detection_times_agree_with_exact_mode():
    """Fast mode draws the batch's noise from one generator: equal in distribution, not in value.
    Every robot gets a right-wheel slip at 1 s and drives the same commands in both modes; the mean
    layer-1 detection time must agree within the normal bound of the two means' difference at an
    error probability of 0.001 (|z| <= 3.29)."""
    E = 64
    slip = FaultDistribution(p_healthy=0.0, p_actuator=1.0, p_sensor=0.0, onset_range_s=(1.0, 1.0),
                             actuator_faults=("right_wheel_slip",))  # fmt: skip
    times = {}
    for mode in ("fast", "exact"):
        batch = batched_env(E, plant="kinematic", layers="continuous", seed_mode=mode, faults=slip)
        batch.reset(seed=500)
        first = np.full((E, 3), np.nan)
        act = np.tile(np.array([[0.6, 0.2]], np.float32), (E, 3, 1))  # a left turn: the slip shows
        for t in range(1, 81):
            _, _, _, _, infos = batch.step(act)
            new = infos["detected"] & np.isnan(first)
            first[new] = t
        assert not np.isnan(first).any(), mode  # every slip is detected within 8 s
        times[mode] = first.ravel()
    f, e = times["fast"], times["exact"]
    se = np.sqrt(f.var(ddof=1) / f.size + e.var(ddof=1) / e.size)
    assert not np.array_equal(f, e)  # the noise differs
    assert abs(f.mean() - e.mean()) <= 3.29 * se, (f.mean(), e.mean(), se)


def test_restarting_one_team_leaves_the_others_as_the_scalar_env():
    """Team 1 restarts at step 40 (its next seed is seed + 1 + E); team 0 goes on: both stay equal to
    their scalar envs, with both layers, so a partial restart draws no noise for the teams that go on."""
    E, seed = 2, 30
    batch = batched_env(E, plant="kinematic", layers="both", seed_mode="exact", faults=FAULTY, probe="auto")
    batch.reset(seed=seed)
    scalar = [_scalar(seed + k, 600, "auto")[0] for k in range(E)]
    act = np.tile(np.array([0.5, 0.3], np.float32), (E, 3, 1))
    for t in range(1, 121):
        obs_b, _, _, _, infos_b = batch.step(act)
        outs = [env.step({a: act[k, i] for i, a in enumerate(AGENTS)}) for k, env in enumerate(scalar)]
        if t == 40:
            obs_b, infos_b = batch.restart([1])
            outs[1] = scalar[1].reset(seed=seed + 1 + E)
            assert infos_b["episode_seed"].tolist() == [seed, seed + 1 + E]
        for k in range(E):
            _assert_team(obs_b, infos_b, k, outs[k][0], outs[k][-1], t)
    with pytest.raises(ValueError, match="teams"):
        batch.restart([5])


def test_reset_options_per_team_are_the_scalar_envs():
    faults = [{"agent": "robot_1", "fault": "compass_offset", "onset_s": 0.5, "magnitude": 3.0}]
    poses = {"robot_0": (1.0, 1.0, 0.0)}
    options = [{"faults": faults}, {"faults": [], "poses": poses}, None]
    batch = batched_env(3, plant="kinematic", layers="both", seed_mode="exact")
    obs_b, infos_b = batch.reset(seed=8, options=options)
    for k, opts in enumerate(options):
        env = coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(coopfdi_env.parallel_env(plant="kinematic")))
        obs_s, infos_s = env.reset(seed=8 + k, options=opts)
        _assert_team(obs_b, infos_b, k, obs_s, infos_s, 0)
    assert team_info(infos_b, 0)["robot_1"]["truth"]["fault"] == "compass_offset"
    before = batch.sim.pose.copy()
    for bad, error in (([{"faults": "x"}, None, None], TypeError), ([None], TypeError)):
        with pytest.raises(error, match="options"):
            batch.reset(seed=9, options=bad)
    assert np.array_equal(batch.sim.pose, before)  # a bad reset changed nothing
    # an unknown key is ignored with a warning, as by the scalar env (checkers pass options of their own)
    with pytest.warns(UserWarning, match=r"ignores unknown option\(s\) \['bogus'\]"):
        batch.reset(seed=8, options={"bogus": 1})
    with pytest.warns(UserWarning, match=r"ignores unknown option\(s\) \['bogus'\]"):
        env.reset(seed=8, options={"bogus": 1})


def test_observe_appends_the_layers_features_as_the_scalar_wrappers():
    batch = batched_env(
        2, plant="kinematic", layers="both", seed_mode="exact", faults=FAULTY, observe=True, probe="auto"
    )
    obs_b, _ = batch.reset(seed=21)
    scalar = []
    for k in range(2):
        env = coopfdi_env.parallel_env(plant="kinematic", faults=FAULTY)
        env = coopfdi_env.CooperativeFDI(coopfdi_env.ContinuousFDI(env, probe="auto", observe=True), observe=True)
        obs_s, _ = env.reset(seed=21 + k)
        assert np.array_equal(obs_b[k], np.stack([obs_s[a] for a in AGENTS]))
        scalar.append(env)
    space = scalar[0].observation_space("robot_0")
    assert batch.obs_dim == space.shape[0]
    assert np.array_equal(batch.obs_low, space.low) and np.array_equal(batch.obs_high, space.high)
    policies = [MeetingPolicy(3, seed=k) for k in range(2)]
    core = [{a: o[a][:11] for a in AGENTS} for o in [dict(zip(AGENTS, obs_b[k])) for k in range(2)]]
    for t in range(300):
        acts = [policies[k](core[k]) for k in range(2)]
        obs_b, *_ = batch.step(np.stack([np.stack([a[x] for x in AGENTS]) for a in acts]).astype(np.float32))
        for k, env in enumerate(scalar):
            obs_s, *_ = env.step(acts[k])
            assert np.array_equal(obs_b[k], np.stack([obs_s[a] for a in AGENTS])), (k, t)
            core[k] = {a: obs_s[a][:11] for a in AGENTS}
            assert np.all(obs_b[k] >= batch.obs_low) and np.all(obs_b[k] <= batch.obs_high)


@pytest.mark.parametrize("plant", ["kinematic", "pymunk"])
def test_exact_mode_is_the_scalar_env_on_the_faults_beyond_the_paper(plant):
    """The held-out distribution (incipient, intermittent, two faults, out-of-range magnitudes): the
    batch equals the scalar env team by team, observations and infos (the truth's fault list) alike."""
    E, seed, steps = 3, 40, 220
    unseen = FaultDistribution.unseen()
    batch = batched_env(E, plant=plant, layers="both", seed_mode="exact", faults=unseen, max_cycles=200)
    obs_b, infos_b = batch.reset(seed=seed)
    envs = []
    for k in range(E):
        env = coopfdi_env.CooperativeFDI(
            coopfdi_env.ContinuousFDI(coopfdi_env.parallel_env(plant=plant, faults=unseen, max_cycles=200))
        )
        envs.append([env, *env.reset(seed=seed + k)])
    for k, (_, obs_s, infos_s) in enumerate(envs):
        _assert_team(obs_b, infos_b, k, obs_s, infos_s, 0)
    rng = np.random.default_rng(1)
    extended = 0
    for step in range(1, steps + 1):
        actions = rng.uniform(-1, 1, (E, 3, 2))
        obs_b, _, _, trunc_b, infos_b = batch.step(actions)
        for k, team in enumerate(envs):
            obs_s, _, _, trunc_s, infos_s = team[0].step({a: actions[k, i] for i, a in enumerate(AGENTS)})
            if trunc_s["robot_0"]:
                obs_s, infos_s = team[0].reset(seed=seed + k + E)
            _assert_team(obs_b, infos_b, k, obs_s, infos_s, step)
            extended += sum("faults" in infos_s[a]["truth"] for a in AGENTS)
    assert extended > 0  # the run had faults beyond one abrupt one
