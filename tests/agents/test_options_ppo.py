"""PPO on the option layer: the shipped section trains bit for bit from its seed, saves untrained, evaluates."""

import json

import numpy as np
import pytest
from stable_baselines3 import PPO

from agents.ppo.central import CentralCriticPolicy
from agents.ppo.policy import OptionPPOPolicy, PPOPolicy
from agents.ppo.saved import read_info
from coopfdi_env.cli.commands import main as coopfdi_main


def _train(out, section="coopfdi_options", timesteps=120, seed=3):
    argv = ["train", "--algo", "ppo", "--section", section, "--timesteps", str(timesteps), "--seed", str(seed)]
    argv += ["--out", str(out), "--n-envs", "1", "--checkpoint-every", "0", "--no-progress-bar"]
    assert coopfdi_main(argv) == 0
    return PPO.load(out / "model.zip", device="cpu")


def _params(model):
    return {k: v.detach().numpy().copy() for k, v in model.policy.state_dict().items()}


def test_the_option_section_trains_bit_for_bit_from_its_seed(tmp_path):
    a, b = _train(tmp_path / "a"), _train(tmp_path / "b")
    c = _train(tmp_path / "c", seed=4)
    pa, pb, pc = _params(a), _params(b), _params(c)
    assert all(np.array_equal(pa[k], pb[k]) for k in pa)
    assert not all(np.array_equal(pa[k], pc[k]) for k in pa)
    assert read_info(tmp_path / "a" / "model.zip").option_params == {"decision_steps": 10}
    assert json.loads((tmp_path / "a" / "train.json").read_text())["timesteps"] >= 120


def test_timesteps_zero_saves_the_initial_network(tmp_path):
    untrained = _train(tmp_path / "u", timesteps=0)
    fresh = _train(tmp_path / "f", timesteps=0)
    assert all(np.array_equal(x, y) for x, y in zip(_params(untrained).values(), _params(fresh).values()))
    assert json.loads((tmp_path / "u" / "train.json").read_text())["timesteps"] == 0


@pytest.mark.parametrize("section,central", [("coopfdi_options", False), ("coopfdi_options_central", True)])
def test_an_option_model_evaluates_through_the_cli(tmp_path, section, central):
    _train(tmp_path / "m", section=section, timesteps=60)
    policy = PPOPolicy.load(tmp_path / "m")
    assert isinstance(policy, OptionPPOPolicy) and policy.team == central
    assert isinstance(policy.model.policy, CentralCriticPolicy) == central
    out = tmp_path / "ev.json"
    assert (
        coopfdi_main(["evaluate", "--policy", str(tmp_path / "m"), "--quick", "--seed", "300000", "--json", str(out)])
        == 0
    )
    assert json.loads(out.read_text())["episodes"] == 3


def test_the_option_layer_s_defaults_are_the_shipped_configuration():
    """OptionParams() is the option layer of the shipped model and of the YAML's option sections, and
    the driver's own defaults are those the option env gives it; options-random and the oracle state
    theirs (0.5 s decisions, as evaluated)."""
    import yaml

    from agents.options import EVALUATED_PARAMS, make_option_policy
    from agents.ppo import load_hyperparams
    from coopfdi_env.cli import rl as rl_cli
    from coopfdi_env.task import make_task_parallel_env
    from coopfdi_env.task.options import OptionDriver, OptionParams, ParallelTeamOptions

    shipped = read_info(rl_cli.BASELINE_DIR / "model.zip").option_params
    saved = yaml.safe_load((rl_cli.BASELINE_DIR / "config.yml").read_text())["hyperparams"]["options"]
    sections = [load_hyperparams(section=s)["options"] for s in ("coopfdi_options", "coopfdi_options_central")]
    assert all(OptionParams(**o) == OptionParams() for o in [shipped, saved, *sections])
    env_driver, bare = ParallelTeamOptions().driver, OptionDriver()
    for name in ("p", "memory_steps", "max_cycles", "camera_range_m"):
        assert getattr(env_driver, name) == getattr(bare, name), name
    task = make_task_parallel_env()
    assert EVALUATED_PARAMS.decision_steps == 5
    assert all(make_option_policy(s, task).driver.p == EVALUATED_PARAMS for s in ("oracle", "options-random"))
