"""A model file (agents.ppo.saved): SB3's zip plus coopfdi.json, written and read explicitly; the
models saved before, with attributes on the PPO object, still read and load."""

import json
import zipfile

import gymnasium as gym
import pytest
from stable_baselines3 import PPO

import coopfdi_env.task as task
from agents.ppo.policy import OptionPPOPolicy, PPOPolicy
from agents.ppo.saved import INFO_MEMBER, ModelInfo, add_info, load_model, read_info, save_model
from coopfdi_env.cli import rl as rl_cli
from coopfdi_env.cli.commands import main as coopfdi_main


def _small_model():
    task.register_task_envs()
    return PPO("MlpPolicy", gym.make(task.SINGLE_ID), device="cpu", n_steps=64, policy_kwargs={"net_arch": [8]})


def _data(path) -> dict:
    with zipfile.ZipFile(path) as zf:
        return json.loads(zf.read("data"))


def test_the_info_travels_in_the_zip_and_sb3_still_loads_it(tmp_path):
    model, path = _small_model(), tmp_path / "m.zip"
    info = ModelInfo(option_params={"decision_steps": 10, "probe_speed": 0.5})
    assert save_model(model, path, info) == path
    assert read_info(path) == info
    assert "option_params" not in _data(path) and "masked" not in _data(path)  # nothing set on the PPO object
    assert not hasattr(PPO.load(path, device="cpu"), "option_params")  # SB3 ignores the member it does not know
    loaded, again = load_model(path)
    assert isinstance(loaded, PPO) and again == info
    with pytest.raises(ValueError, match="already holds"):
        add_info(path, info)
    with pytest.raises(ValueError, match=".zip"):
        save_model(model, tmp_path / "m", info)
    with pytest.raises(ValueError, match="masked"):
        ModelInfo(masked=True)


def test_the_shipped_model_carries_its_info_and_evaluates_as_an_option_policy():
    """The shipped model holds coopfdi.json (its option layer, unmasked) and evaluates as the option
    policy it is; models saved before coopfdi.json read their option layer from SB3's data (below)."""
    shipped = rl_cli.BASELINE_DIR / "model.zip"
    with zipfile.ZipFile(shipped) as zf:
        assert INFO_MEMBER in zf.namelist()
    assert read_info(shipped) == ModelInfo(option_params={"decision_steps": 10}, masked=False)
    policy = PPOPolicy.load(rl_cli.BASELINE_DIR)
    assert isinstance(policy, OptionPPOPolicy) and policy.driver.p.decision_steps == 10


def test_the_old_way_of_marking_a_masked_model_reads_as_masked(tmp_path):
    model, path = _small_model(), tmp_path / "old.zip"
    model.option_params, model.masked = {"decision_steps": 10}, True  # as coopfdi train did before
    model.save(path)
    assert read_info(path) == ModelInfo(option_params={"decision_steps": 10}, masked=True)


def test_checkpoints_carry_the_info_and_evaluate_as_the_model(tmp_path):
    out = tmp_path / "run"
    argv = ["train", "--algo", "ppo", "--section", "coopfdi_options_masked", "--timesteps", "120", "--seed", "1"]
    argv += ["--out", str(out), "--n-envs", "1", "--checkpoint-every", "60", "--no-progress-bar"]
    assert coopfdi_main(argv) == 0
    info = ModelInfo(option_params={"decision_steps": 10}, masked=True)
    checkpoints = sorted((out / "checkpoints").glob("ppo_*_steps.zip"))
    assert checkpoints and all(read_info(p) == info for p in checkpoints)
    assert read_info(out / "model.zip") == info
    policy = PPOPolicy.load(checkpoints[-1])
    assert isinstance(policy, OptionPPOPolicy) and policy.masked
