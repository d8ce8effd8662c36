"""``coopfdi train`` and ``coopfdi evaluate`` (coopfdi_env.cli.rl), end to end."""

import json

import pytest

from coopfdi_env.cli import main as coopfdi_main
from coopfdi_env.cli import rl as rl_cli


def _small_hyperparams(tmp_path):
    """The YAML's cloning section with a warm start of one short episode (the full one takes minutes)."""
    import yaml

    from agents.ppo import HYPERPARAMS

    data = yaml.safe_load(HYPERPARAMS.read_text())
    data["coopfdi_task_clone"]["warm_start"].update(episodes=1, epochs=1)
    data["coopfdi_task_clone"]["env_kwargs"]["max_cycles"] = 100
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_smoke_training_through_the_cli(tmp_path, capsys):
    out = tmp_path / "run"
    code = coopfdi_main(
        [
            "train",
            "--algo",
            "ppo",
            "--timesteps",
            "2048",
            "--seed",
            "3",
            "--out",
            str(out),
            "--n-envs",
            "1",
            "--checkpoint-every",
            "1024",
            "--no-progress-bar",
            "--hyperparams",
            str(_small_hyperparams(tmp_path)),
            "--section",
            "coopfdi_task_clone",
        ]
    )
    assert code == 0
    assert (out / "model.zip").is_file() and (out / "config.yml").is_file() and (out / "progress.csv").is_file()
    assert sorted(p.name for p in (out / "checkpoints").iterdir())  # at least one checkpoint
    import yaml

    config = yaml.safe_load((out / "config.yml").read_text())
    assert config["args"]["seed"] == 3 and config["hyperparams"]["n_steps"] == 256 and config["n_envs"] == 1
    train = json.loads((out / "train.json").read_text())
    assert train["timesteps"] >= 2048 and train["warm_start"]["samples"] == 300
    from coopfdi_env.task import DRAWN_SEED_LOW

    assert train["first_episode_seeds"] and min(train["first_episode_seeds"]) >= DRAWN_SEED_LOW
    assert "model" in capsys.readouterr().out
    from stable_baselines3 import PPO

    model = PPO.load(out / "model.zip", device="cpu")  # plain PPO, whatever optimiser trained it
    assert model.observation_space.shape == (config["hyperparams"]["frame_stack"] * 43,)
    # the trained model evaluates through the PATH route
    assert coopfdi_main(["evaluate", "--policy", str(out), "--episodes", "1", "--json", str(tmp_path / "e.json")]) == 0
    assert json.loads((tmp_path / "e.json").read_text())["episodes"] == 1


def test_evaluate_quick_on_the_shipped_model(tmp_path, capsys):
    path = tmp_path / "ppo.json"
    assert (
        coopfdi_main(["evaluate", "--policy", "ppo-baseline", "--quick", "--seed", "100000", "--json", str(path)]) == 0
    )
    summary = json.loads(path.read_text())
    assert summary["episodes"] == rl_cli.QUICK_EPISODES and summary["robots"] == 3 * rl_cli.QUICK_EPISODES
    assert set(summary["accuracy"]) == {"healthy", "wheel_slip", "wheel_stuck", "encoder_zero", "sonar", "compass"}
    for key in (
        "time_to_correct_s",
        "time_to_diagnosis_s",
        "sensor_isolated",
        "collisions_misdiagnosed_per_episode",
        "false_alarms_per_episode",
        "episode_return",
        "false_sensor_isolations_per_episode",
    ):
        assert key in summary
    assert set(summary["layer1_right"]) == {"wheel_slip", "wheel_stuck", "encoder_zero"}
    out = capsys.readouterr().out
    assert "fault class" in out and "episode return" in out
    assert "layer 1 alone right" in out and "healthy sensors isolated as faulty" in out


def test_the_shipped_baseline_is_small_and_complete():
    import yaml

    from agents.ppo import PPOPolicy, load_hyperparams
    from agents.ppo.policy import OptionPPOPolicy

    folder = rl_cli.BASELINE_DIR
    assert (folder / "model.zip").stat().st_size < 5 * 2**20
    assert (folder / "config.yml").is_file() and (folder / "learning_curve.png").is_file()
    config = yaml.safe_load((folder / "config.yml").read_text())
    assert config["section"] == "coopfdi_options"
    assert config["hyperparams"] == load_hyperparams(section=config["section"])  # the YAML still holds its settings
    policy = PPOPolicy.load(folder)
    assert isinstance(policy, OptionPPOPolicy) and policy.masked == bool(config["hyperparams"].get("maskable"))


@pytest.mark.parametrize(
    "policy", ["scripted", "scripted-investigate", "scripted-huddle", "random", "options-random", "oracle"]
)
def test_evaluation_is_deterministic_per_seed(policy, tmp_path):
    runs = []
    for name in ("a", "b"):
        path = tmp_path / f"{name}.json"
        assert (
            coopfdi_main(["evaluate", "--policy", policy, "--episodes", "1", "--seed", "7", "--json", str(path)]) == 0
        )
        summary = json.loads(path.read_text())
        summary.pop("wall_time_s")
        runs.append(summary)
    assert runs[0] == runs[1]
    assert len(runs[0]["records"][0]) == 3 and runs[0]["seeds"] == [7, 7]


@pytest.mark.parametrize("policy", ["random", "scripted-huddle", "ppo-baseline", "oracle"])
def test_workers_give_the_same_records_as_one_process(policy):
    serial = rl_cli.evaluate(policy, 3, 100000)
    pooled = rl_cli.evaluate(policy, 3, 100000, workers=2)
    assert pooled["records"] == serial["records"] and pooled["seeds"] == serial["seeds"] == [100000, 100002]


@pytest.mark.parametrize(
    "argv,match",
    [
        (["evaluate", "--policy", "random", "--workers", "0"], "--workers: expected an int >= 1"),
        (
            ["evaluate", "--policy", "nope"],
            "--policy: expected one of random, scripted, scripted-investigate, scripted-huddle, options-random, oracle, ppo-baseline",
        ),
        (["evaluate", "--policy", "random", "--episodes", "0"], "--episodes: expected an int >= 1"),
        (["evaluate", "--policy", "random", "--seed", "-1"], "--seed: expected an int in"),
        (["evaluate", "--policy", "random", "--seed", str(2**32)], "the training range"),
        (["evaluate", "--policy", "random", "--episodes", "two"], "invalid int value"),
        (["evaluate"], "--policy"),
        (["train", "--timesteps", "-1", "--out", "x"], "--timesteps: expected an int >= 0"),
        (["train", "--algo", "sac", "--timesteps", "10", "--out", "x"], "invalid choice"),
        (["train", "--timesteps", "10"], "--out"),
        (["train", "--timesteps", "10", "--out", "x", "--seed", "-5"], "--seed: expected an int in"),
        (["evaluate", "--policy", "random", "--video", "pyproject.toml"], "--video: expected a folder"),
    ],
)
def test_bad_arguments(argv, match, capsys):
    with pytest.raises(SystemExit) as exc:
        coopfdi_main(argv)
    assert exc.value.code == 2
    assert match in capsys.readouterr().err


def test_bad_hyperparams_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "h.yml"
    bad.write_text("coopfdi_options:\n  n_stepz: 10\n")
    code = coopfdi_main(["train", "--timesteps", "10", "--out", str(tmp_path / "r"), "--hyperparams", str(bad)])
    assert code == 2
    assert "unknown key(s) ['n_stepz']" in capsys.readouterr().err


def test_an_unknown_hyperparams_section_is_a_clear_error(tmp_path, capsys):
    code = coopfdi_main(["train", "--timesteps", "10", "--out", str(tmp_path / "r"), "--section", "nope"])
    assert code == 2
    assert "has no section 'nope'" in capsys.readouterr().err


def test_policy_frame_stack_matches_the_training_vecenv():
    """PPOPolicy's FrameStack gives the input VecFrameStack gave in training, step for step."""
    import numpy as np

    from agents.ppo import FrameStack, make_vec_env, scale_obs
    from coopfdi_env.task import make_task_parallel_env

    venv = make_vec_env(1, None, {"max_cycles": 10}, frame_stack=3)
    venv.seed(11)
    env = make_task_parallel_env(max_cycles=10)
    space = env.observation_space("robot_0")
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    frames = FrameStack(3, 3, space.shape[0])
    stacked = venv.reset()
    obs, _ = env.reset(seed=11)
    rng = np.random.default_rng(2)
    for step in range(10):
        mine = frames.push(scale_obs(np.stack([obs[a] for a in env.possible_agents]), low, high))
        assert stacked.shape == (3, 3 * space.shape[0])
        assert np.allclose(stacked, mine, atol=1e-6), step
        if step == 0:  # the frames before the episode's first are zeros
            assert not mine[:, : 2 * space.shape[0]].any()
        actions = rng.uniform(-1, 1, (3, 3)).astype(np.float32)
        stacked, *_ = venv.step(actions)
        obs, *_ = env.step(dict(zip(env.possible_agents, actions)))
    frames.reset()
    assert not frames.frames.any()


def test_the_cloning_term_pulls_ppo_steps_toward_the_demonstrations():
    import numpy as np
    import torch
    from stable_baselines3 import PPO

    from agents.ppo.cloning import BCAnchoredAdam, cloning_loss, demo_tensors
    from agents.ppo.vec import make_vec_env

    model = PPO(
        "MlpPolicy", make_vec_env(1, 0, {"max_cycles": 10}), seed=0, device="cpu", policy_kwargs={"net_arch": [16]}
    )
    rng = np.random.default_rng(0)
    xs = [rng.uniform(-1, 1, (64, 43)).astype(np.float32)]
    ys = [np.clip(xs[0][:, :3] * 0.8, -1, 1).astype(np.float32)]  # a target the net can fit
    ys[0][:8, :2] = np.nan  # unlabelled wheels (a DAgger sample) weigh nothing
    x, y, w = demo_tensors(xs, ys, probe_weight=10.0)
    assert (w[:8, :2] == 0).all() and not torch.isnan(y).any()

    def loss():
        with torch.no_grad():
            return float(cloning_loss(model.policy, x, y, w))

    before = loss()
    for opt in (
        model.policy.optimizer,
        BCAnchoredAdam.for_policy(model.policy, (x, y, w), coef=1.0, batch_size=32, seed=0),
    ):
        for _ in range(400):  # no PPO gradient at all: only the cloning term can move the policy
            opt.zero_grad()
            opt.step()
        if opt is model.policy.optimizer:
            assert loss() == before  # SB3's plain Adam, zero gradients: nothing moves
    assert loss() < 0.5 * before


def test_a_model_of_another_observation_size_is_refused(tmp_path):
    import gymnasium
    from stable_baselines3 import PPO

    import coopfdi_env.task as task
    from agents.ppo import PPOPolicy

    task.register_task_envs()
    PPO("MlpPolicy", gymnasium.make(task.SINGLE_ID), device="cpu", n_steps=64).save(tmp_path / "single.zip")
    with pytest.raises(ValueError, match=r"trained on observations of shape \(18,\), the task has \(43,\)"):
        PPOPolicy(tmp_path / "single.zip")


def test_warm_start_with_a_dagger_round_on_stacked_observations():
    import math

    from stable_baselines3 import PPO

    from agents.ppo import make_vec_env, warm_start

    kw = {"max_cycles": 20}
    model = PPO(
        "MlpPolicy", make_vec_env(1, 0, kw, frame_stack=2), seed=0, device="cpu", policy_kwargs={"net_arch": [16]}
    )
    figures, (x, y, w) = warm_start(
        model, kw, seed=0, episodes=1, epochs=2, batch_size=16, dagger_rounds=1, dagger_episodes=1, frame_stack=2
    )
    assert figures["samples"] == 2 * 20 * 3 == len(x) and x.shape[1] == 2 * 43
    assert math.isfinite(figures["actor_mse"]) and math.isfinite(figures["value_mse"])
    # the DAgger half carries probe labels only: its wheel components weigh nothing
    assert (w[60:, :2] == 0).all() and (w[:60, :2] == 1).all() and (w[60:, 2] > 0).all()


def test_evaluate_writes_each_episode_as_a_video_and_the_same_records(tmp_path):
    """``--video DIR``: one video per episode, a frame per control step and the reset's, with the
    diagnosis panel; the records are those of the run without video."""
    imageio = pytest.importorskip("imageio.v2")
    pytest.importorskip("imageio_ffmpeg")
    plain, filmed = tmp_path / "plain.json", tmp_path / "filmed.json"
    base = ["evaluate", "--policy", "oracle", "--episodes", "1", "--seed", "300002"]
    assert coopfdi_main([*base, "--json", str(plain)]) == 0
    assert coopfdi_main([*base, "--json", str(filmed), "--video", str(tmp_path / "vid")]) == 0
    assert json.loads(plain.read_text())["records"] == json.loads(filmed.read_text())["records"]
    videos = sorted((tmp_path / "vid").iterdir())
    assert [v.name for v in videos] == ["oracle-300002.mp4"]
    reader = imageio.get_reader(videos[0])
    frame = reader.get_data(0)
    assert reader.count_frames() == 301 and frame.shape[1] > frame.shape[0]  # the arena and the panel beside it
    reader.close()
