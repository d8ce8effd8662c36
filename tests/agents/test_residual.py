"""Residual control over the scripted policy (agents.residual) and its PPO training and evaluation."""

import json

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test
from pettingzoo.utils.conversions import parallel_to_aec

from agents.residual import PROBE_ON, RESIDUAL_ACTION_SPACE, ScriptedResidual
from agents.scripted import VARIANTS, make_scripted
from coopfdi_env.cli import main as coopfdi_main
from coopfdi_env.cli import rl as rl_cli
from coopfdi_env.task import make_task_parallel_env, run_episode


def _zeros(agents):
    return {a: np.zeros(3, np.float32) for a in agents}


def test_the_wrapper_passes_the_pettingzoo_api_test():
    env = ScriptedResidual(make_task_parallel_env(max_cycles=30))
    parallel_api_test(env, num_cycles=40)
    api_test(parallel_to_aec(ScriptedResidual(make_task_parallel_env(max_cycles=30))), num_cycles=40)
    assert env.action_space("robot_0") == RESIDUAL_ACTION_SPACE
    assert env.observation_space("robot_0").shape == (46,)


@pytest.mark.parametrize("base", list(VARIANTS))
def test_a_zero_residual_is_the_scripted_policy_step_for_step(base):
    """The same episode, bit for bit: scripted on the task env, and zero residuals on the wrapper."""
    plain = make_task_parallel_env(max_cycles=120)
    records = run_episode(plain, make_scripted(base), seed=21)
    wrapped = ScriptedResidual(make_task_parallel_env(max_cycles=120), base)
    obs, _ = wrapped.reset(seed=21)
    while wrapped.agents:
        for o in obs.values():  # the base is in the observation: wheels in [-1, 1], probe -1 or PROBE_ON
            assert -1.0 <= o[-3] <= 1.0 and -1.0 <= o[-2] <= 1.0 and o[-1] in (-1.0, np.float32(PROBE_ON))
        obs, *_ = wrapped.step(_zeros(wrapped.agents))
    assert [r.as_dict() for r in wrapped.records] == [r.as_dict() for r in records]


def test_a_residual_changes_the_applied_action_and_is_clipped():
    env = ScriptedResidual(make_task_parallel_env(max_cycles=20))
    obs, _ = env.reset(seed=4)
    base = {a: o[-3:].copy() for a, o in obs.items()}
    inner_step = env.env.step
    seen = {}

    def spy(actions):
        seen.update(actions)
        return inner_step(actions)

    env.env.step = spy
    residual = {a: np.array([2.0, -2.0, 2.0], np.float32) for a in env.agents}
    env.step(residual)
    for a, act in seen.items():
        assert np.allclose(act, np.clip(base[a] + residual[a], -1.0, 1.0))
        assert act[0] == 1.0 and act[1] == -1.0 and act[2] == 1.0


def test_episodes_are_deterministic_per_seed_over_many_steps():
    def rollout(seed):
        env = ScriptedResidual(make_task_parallel_env(max_cycles=60))
        rng = np.random.default_rng(0)
        obs, _ = env.reset(seed=seed)
        trace = []
        while env.agents:
            acts = {a: rng.uniform(-0.3, 0.3, 3).astype(np.float32) for a in env.agents}
            obs, rew, *_ = env.step(acts)
            trace.append((np.stack([obs[a] for a in sorted(obs)]).copy(), sorted(rew.items())))
        return trace

    a, b = rollout(9), rollout(9)
    assert len(a) == len(b) == 60
    assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(a, b))
    assert not np.array_equal(a[-1][0], rollout(10)[-1][0])


def test_bad_residual_actions_are_clear_errors_and_leave_the_env_usable():
    env = ScriptedResidual(make_task_parallel_env(max_cycles=20))
    env.reset(seed=1)
    with pytest.raises(TypeError, match="expected a dict"):
        env.step([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="expected 3 finite numbers"):
        env.step({a: np.array([0.0, np.nan, 0.0]) for a in env.agents})
    with pytest.raises(ValueError, match="expected 3 finite numbers"):
        env.step({a: np.zeros(2) for a in env.agents})
    with pytest.raises(ValueError, match="expected one of the live agents"):
        env.step({"robot_9": np.zeros(3)})
    obs, rewards, *_ = env.step(_zeros(env.agents))
    assert set(obs) == set(rewards) == {"robot_0", "robot_1", "robot_2"}


def _shipped(section="coopfdi_task"):
    """A section of the shipped YAML (by default the shipped one: residual, gSDE)."""
    from agents.ppo import load_hyperparams

    return load_hyperparams(section=section)


def _residual_hyperparams(tmp_path, section="coopfdi_task", policy_kwargs=None, **residual):
    """A residual section of the shipped YAML as the default section, with short episodes, a critic
    warm-up of 1024 steps, and the given overrides."""
    import yaml

    config = _shipped(section)
    assert config["residual"]["base"] in VARIANTS and "warm_start" not in config
    config["residual"].update({"critic_warmup": 1024, **residual})
    config["policy_kwargs"].update(policy_kwargs or {})
    config["env_kwargs"] = {"max_cycles": 100}
    path = tmp_path / "residual.yml"
    path.write_text(yaml.safe_dump({"coopfdi_task": config}))
    return path


def _yaml_log_std(section="coopfdi_task"):
    return np.array(_shipped(section)["residual"]["log_std"])


def test_residual_training_through_the_cli_then_evaluation(tmp_path):
    out = tmp_path / "run"
    assert (
        coopfdi_main(
            [
                "train",
                "--algo",
                "ppo",
                "--timesteps",
                "2048",
                "--seed",
                "1",
                "--out",
                str(out),
                "--n-envs",
                "1",
                "--checkpoint-every",
                "0",
                "--no-progress-bar",
                "--hyperparams",
                str(_residual_hyperparams(tmp_path)),
            ]
        )
        == 0
    )
    from stable_baselines3 import PPO

    from agents.ppo import PPOPolicy

    model = PPO.load(out / "model.zip", device="cpu")
    assert model.action_space == RESIDUAL_ACTION_SPACE
    assert not (out / "warm_start.zip").exists()
    # the critic warm-up froze the actor for the first 1024 robot-steps only: the actor moved after it
    assert np.abs(model.policy.action_net.weight.detach().numpy()).max() > 0
    log_std = model.policy.log_std.detach().numpy()
    assert model.use_sde and log_std.shape == (256, 3)  # the shipped section explores with gSDE
    assert np.abs(log_std - _yaml_log_std()).max() < 0.2  # one update moved it a little
    policy = PPOPolicy(out)
    base = _shipped()["residual"]["base"]
    assert model.residual_base == base and policy.base.name == base and policy.frame_stack == 4  # saved, and run
    path = tmp_path / "e.json"
    assert coopfdi_main(["evaluate", "--policy", str(out), "--episodes", "1", "--seed", "5", "--json", str(path)]) == 0
    first = json.loads(path.read_text())
    assert coopfdi_main(["evaluate", "--policy", str(out), "--episodes", "1", "--seed", "5", "--json", str(path)]) == 0
    again = json.loads(path.read_text())
    assert first["records"] == again["records"]


def test_a_residual_with_gsde_sets_the_noise_columns_and_evaluates(tmp_path):
    """gSDE (SB3's use_sde): the noise is latent(s) @ W with one log-std per entry of W; the
    residual's log_std sets W's columns (wheels, wheels, probe), and evaluation uses the mean."""
    from stable_baselines3 import PPO

    out = tmp_path / "run"
    assert _shipped()["use_sde"] and _shipped()["sde_sample_freq"] == -1
    path = _residual_hyperparams(tmp_path, critic_warmup=10**6, log_std=[-6.0, -6.0, -3.5])
    assert (
        coopfdi_main(
            [
                "train",
                "--algo",
                "ppo",
                "--timesteps",
                "1024",
                "--seed",
                "3",
                "--out",
                str(out),
                "--n-envs",
                "1",
                "--checkpoint-every",
                "0",
                "--no-progress-bar",
                "--hyperparams",
                str(path),
            ]
        )
        == 0
    )
    model = PPO.load(out / "model.zip", device="cpu")
    assert model.use_sde and model.action_space == RESIDUAL_ACTION_SPACE
    log_std = model.policy.log_std.detach().numpy()
    assert log_std.shape == (256, 3) and (log_std == np.array([-6.0, -6.0, -3.5], np.float32)).all()
    assert not model.policy.action_net.weight.detach().numpy().any()  # the warm-up kept the actor frozen
    ours = rl_cli.evaluate(str(out), 1, 300)
    base = _shipped()["residual"]["base"]
    assert ours["records"] == rl_cli.evaluate(base, 1, 300)["records"]  # a zero mean is the scripted base


def test_gsde_without_one_log_std_column_per_action_is_a_clear_error(tmp_path, capsys):
    path = _residual_hyperparams(tmp_path, policy_kwargs={"full_std": False})
    code = coopfdi_main(
        [
            "train",
            "--timesteps",
            "10",
            "--out",
            str(tmp_path / "r"),
            "--n-envs",
            "1",
            "--no-progress-bar",
            "--hyperparams",
            str(path),
        ]
    )
    assert code == 2
    assert "residual.log_std: expected one log-std column per action component" in capsys.readouterr().err


@pytest.mark.parametrize("base", [None, *VARIANTS])
def test_a_zero_residual_model_evaluates_as_its_scripted_base(tmp_path, base):
    """PPOPolicy composes the scripted base as the training wrapper does: a model whose action mean
    is 0 everywhere gives its base's episodes exactly. The base is the model's ``residual_base``
    (training saves it); a model without one (saved before the base was named) ran over the
    plain scripted policy."""
    import torch
    from stable_baselines3 import PPO

    from agents.ppo import make_vec_env

    venv = make_vec_env(1, 0, {"max_cycles": 100}, frame_stack=4, residual=base or "scripted")
    model = PPO("MlpPolicy", venv, n_steps=8, batch_size=8, device="cpu", seed=0)
    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()
    if base is not None:
        model.residual_base = base
    model.save(tmp_path / "zero.zip")
    venv.close()
    ours = rl_cli.evaluate(str(tmp_path / "zero.zip"), 2, 300)
    scripted = rl_cli.evaluate(base or "scripted", 2, 300)
    assert ours["records"] == scripted["records"]


@pytest.mark.parametrize(
    "residual,match",
    [
        ({"base": "random"}, "expected a mapping with base: one of scripted, scripted-investigate"),
        ({"base": "scripted", "log_std": [-1.0, -1.0]}, "residual.log_std: expected 3 numbers"),
        ({"base": "scripted", "critic_warmup": -1}, "residual.critic_warmup: expected an int >= 0"),
        ({"base": "scripted", "speed": 1}, "expected a mapping with base: one of scripted, scripted-investigate"),
    ],
)
def test_bad_residual_settings_are_clear_errors(tmp_path, capsys, residual, match):
    import yaml

    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump({"coopfdi_task": {"n_envs": 1, "residual": residual}}))
    code = coopfdi_main(["train", "--timesteps", "10", "--out", str(tmp_path / "r"), "--hyperparams", str(path)])
    assert code == 2
    assert match in capsys.readouterr().err


def test_residual_and_a_warm_start_exclude_each_other(tmp_path, capsys):
    import yaml

    path = tmp_path / "both.yml"
    path.write_text(
        yaml.safe_dump({"coopfdi_task": {"n_envs": 1, "residual": {"base": "scripted"}, "warm_start": {"episodes": 2}}})
    )
    assert coopfdi_main(["train", "--timesteps", "10", "--out", str(tmp_path / "r"), "--hyperparams", str(path)]) == 2
    assert "residual and warm_start.episodes exclude each other" in capsys.readouterr().err


def test_the_critic_warmup_freezes_the_actor_only(tmp_path):
    """On the former baseline's section (per-step noise: one log-std per action component)."""
    from stable_baselines3 import PPO

    out = tmp_path / "run"
    path = _residual_hyperparams(tmp_path, section="coopfdi_task_step_noise", critic_warmup=10**6)
    assert (
        coopfdi_main(
            [
                "train",
                "--algo",
                "ppo",
                "--timesteps",
                "1536",
                "--seed",
                "2",
                "--out",
                str(out),
                "--n-envs",
                "1",
                "--checkpoint-every",
                "0",
                "--no-progress-bar",
                "--hyperparams",
                str(path),
            ]
        )
        == 0
    )
    policy = PPO.load(out / "model.zip", device="cpu").policy
    assert not policy.action_net.weight.detach().numpy().any() and not policy.action_net.bias.detach().numpy().any()
    log_std = policy.log_std.detach().numpy()
    assert log_std.shape == (3,) and np.allclose(log_std, _yaml_log_std("coopfdi_task_step_noise"))
    train = json.loads((out / "train.json").read_text())
    assert train["timesteps"] >= 1536
    import csv

    rows = [r for r in csv.DictReader(open(out / "progress.csv")) if r.get("train/value_loss")]
    assert rows and all(float(r["train/approx_kl"]) == 0.0 for r in rows)  # the policy did not change
