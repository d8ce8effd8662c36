"""``coopfdi train`` and ``coopfdi evaluate`` (coopfdi_env.rl_cli), end to end."""

import json

import pytest

from coopfdi_env import rl_cli


def _small_hyperparams(tmp_path):
    """The shipped YAML with a warm start of one short episode (the full one takes minutes)."""
    import yaml

    from agents.ppo import HYPERPARAMS

    data = yaml.safe_load(HYPERPARAMS.read_text())
    data["coopfdi_task"]["warm_start"].update(episodes=1, epochs=1)
    data["coopfdi_task"]["env_kwargs"]["max_cycles"] = 100
    path = tmp_path / "ppo.yml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_smoke_training_through_the_cli(tmp_path, capsys):
    out = tmp_path / "run"
    code = rl_cli.main(["train", "--algo", "ppo", "--timesteps", "2048", "--seed", "3", "--out", str(out),
                        "--n-envs", "1", "--checkpoint-every", "1024", "--no-progress-bar",
                        "--hyperparams", str(_small_hyperparams(tmp_path))])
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
    # the trained model evaluates through the PATH route
    assert rl_cli.main(["evaluate", "--policy", str(out), "--episodes", "1", "--json", str(tmp_path / "e.json")]) == 0
    assert json.loads((tmp_path / "e.json").read_text())["episodes"] == 1


def test_evaluate_quick_on_the_shipped_model(tmp_path, capsys):
    path = tmp_path / "ppo.json"
    assert rl_cli.main(["evaluate", "--policy", "ppo-baseline", "--quick", "--seed", "100000", "--json", str(path)]) == 0
    summary = json.loads(path.read_text())
    assert summary["episodes"] == rl_cli.QUICK_EPISODES and summary["robots"] == 3 * rl_cli.QUICK_EPISODES
    assert set(summary["accuracy"]) == {"healthy", "wheel_slip", "wheel_stuck", "encoder_zero", "sonar", "compass"}
    for key in ("time_to_correct_s", "sensor_isolated", "collisions_misdiagnosed_per_episode", "episode_return"):
        assert key in summary
    out = capsys.readouterr().out
    assert "fault class" in out and "episode return" in out


def test_the_shipped_baseline_is_small_and_complete():
    folder = rl_cli.BASELINE_DIR
    assert (folder / "model.zip").stat().st_size < 5 * 2**20
    assert (folder / "config.yml").is_file() and (folder / "learning_curve.png").is_file()


@pytest.mark.parametrize("policy", ["scripted", "random"])
def test_evaluation_is_deterministic_per_seed(policy, tmp_path):
    runs = []
    for name in ("a", "b"):
        path = tmp_path / f"{name}.json"
        assert rl_cli.main(["evaluate", "--policy", policy, "--episodes", "1", "--seed", "7", "--json", str(path)]) == 0
        summary = json.loads(path.read_text())
        summary.pop("wall_time_s")
        runs.append(summary)
    assert runs[0] == runs[1]
    assert len(runs[0]["records"][0]) == 3 and runs[0]["seeds"] == [7, 7]


@pytest.mark.parametrize(
    "argv,match",
    [
        (["evaluate", "--policy", "nope"], "--policy: expected one of random, scripted, ppo-baseline"),
        (["evaluate", "--policy", "random", "--episodes", "0"], "--episodes: expected an int >= 1"),
        (["evaluate", "--policy", "random", "--seed", "-1"], "--seed: expected an int in"),
        (["evaluate", "--policy", "random", "--seed", str(2**32)], "the training range"),
        (["evaluate", "--policy", "random", "--episodes", "two"], "invalid int value"),
        (["evaluate"], "--policy"),
        (["train", "--timesteps", "0", "--out", "x"], "--timesteps: expected an int >= 1"),
        (["train", "--algo", "sac", "--timesteps", "10", "--out", "x"], "invalid choice"),
        (["train", "--timesteps", "10"], "--out"),
        (["train", "--timesteps", "10", "--out", "x", "--seed", "-5"], "--seed: expected an int in"),
    ],
)
def test_bad_arguments(argv, match, capsys):
    with pytest.raises(SystemExit) as exc:
        rl_cli.main(argv)
    assert exc.value.code == 2
    assert match in capsys.readouterr().err


def test_bad_hyperparams_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "h.yml"
    bad.write_text("coopfdi_task:\n  n_stepz: 10\n")
    code = rl_cli.main(["train", "--timesteps", "10", "--out", str(tmp_path / "r"), "--hyperparams", str(bad)])
    assert code == 2
    assert "unknown key(s) ['n_stepz']" in capsys.readouterr().err
