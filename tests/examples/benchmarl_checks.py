"""Checks of ``coopfdi_env.benchmarl`` that need BenchMARL: run by pytest inside the benchmarl env.

Not collected by the main suite (the name is no ``test_*.py``: the main env has no BenchMARL);
``tests/examples/test_benchmarl_example.py`` runs this file with the benchmarl env's pytest.
"""

import dataclasses
import pickle
import warnings

import pytest
import torch
from benchmarl.algorithms import MappoConfig
from benchmarl.environments import task_config_registry
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.models import MlpConfig
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from coopfdi_env.benchmarl import CoopfdiTask, CoopfdiTaskClass, OptionsConfig, TaskConfig


def _env(task, seed=0):
    continuous = task.supports_continuous_actions()
    return task.get_env_fun(num_envs=1, continuous_actions=continuous, seed=seed, device="cpu")()


def test_registered_under_coopfdi():
    assert task_config_registry["coopfdi/task"] is CoopfdiTask.TASK
    assert task_config_registry["coopfdi/options"] is CoopfdiTask.OPTIONS
    assert CoopfdiTask.env_name() == "coopfdi"


def test_hydra_loader_finds_the_tasks():
    from benchmarl.hydra_config import load_task_config_from_hydra
    from omegaconf import OmegaConf

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # BenchMARL looks for a dataclass in its own package and warns
        task = load_task_config_from_hydra(OmegaConf.create({"max_cycles": 50}), "coopfdi/options")
    assert isinstance(task, CoopfdiTaskClass) and task.name == "OPTIONS"
    assert task.config["max_cycles"] == 50 and task.config["options"] == {}


def test_defaults_and_yaml(tmp_path):
    assert CoopfdiTask.TASK.get_task().config == dataclasses.asdict(TaskConfig())
    assert CoopfdiTask.OPTIONS.get_from_yaml().config == dataclasses.asdict(OptionsConfig())
    path = tmp_path / "options.yaml"
    path.write_text("max_cycles: 80\noptions:\n  decision_steps: 5\nfaults:\n  onset_range_s: [1.0, 3.0]\n")
    task = CoopfdiTask.OPTIONS.get_from_yaml(str(path))
    assert task.config["max_cycles"] == 80 and task.config["options"] == {"decision_steps": 5}
    env = _env(task)
    assert task.max_steps(env) == 16  # 80 control steps, a decision every 5
    assert env.rollout(20).batch_size[0] == 16  # the episode ends after its 16 decisions


def test_bad_config():
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['max_cycle'\]; expected some of \['max_cycles'"):
        CoopfdiTask.TASK.get_task({"max_cycle": 10})
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['options'\]"):  # the task has no option layer
        CoopfdiTask.TASK.get_task({"options": {}})
    with pytest.raises(ValueError, match=r"'rewards': unknown RewardParams field\(s\) \['bonus'\]; expected"):
        CoopfdiTask.TASK.get_task({"rewards": {"bonus": 1.0}})
    with pytest.raises(TypeError, match="'faults': expected a mapping of TaskFaults fields, got list"):
        CoopfdiTask.TASK.get_task({"faults": [0.3]})
    with pytest.raises(TypeError, match="config 'max_cycles': expected an int, got '300'"):
        CoopfdiTask.TASK.get_task({"max_cycles": "300"})
    with pytest.raises(ValueError, match="config 'memory_steps': expected an int >= 1, got 0"):
        CoopfdiTask.OPTIONS.get_task({"memory_steps": 0})
    with pytest.raises(ValueError, match="excite_speed"):  # OptionParams' own check
        CoopfdiTask.OPTIONS.get_task({"options": {"excite_speed": 2.0}})
    with pytest.raises(TypeError, match="expected a mapping or a OptionsConfig, got str"):
        CoopfdiTask.OPTIONS.get_task("max_cycles=3")
    with pytest.raises(ValueError, match=r"expected one of \['TASK', 'OPTIONS'\], got 'SPREAD'"):
        CoopfdiTaskClass("SPREAD", {})
    task = CoopfdiTask.OPTIONS.get_task()
    with pytest.raises(ValueError, match="discrete actions, asked for continuous"):
        task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")
    task.config["max_cycles_s"] = 3  # changed in place after construction: caught before an env is made
    with pytest.raises(ValueError, match="max_cycles_s"):
        task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")


def test_task_specs():
    task = CoopfdiTask.TASK.get_task({"max_cycles": 40})
    assert task.supports_continuous_actions() and not task.supports_discrete_actions()
    env = _env(task)
    check_env_specs(env, seed=0)
    assert task.group_map(env) == {"robot": ["robot_0", "robot_1", "robot_2"]}
    assert task.observation_spec(env)["robot", "observation"].shape == (3, 43)
    assert task.action_spec(env)["robot", "action"].shape == (3, 3)
    assert task.action_mask_spec(env) is None and task.state_spec(env) is None
    info = task.info_spec(env)["robot", "info"]
    assert "continuous_probabilities" in info.keys() and not [k for k in info.keys() if "truth" in k]
    assert task.max_steps(env) == 40 and not task.has_render(env)
    td = env.rollout(100)
    assert td.batch_size == (40,) and td["next", "done"][-1].all()


def test_option_layer_specs():
    task = CoopfdiTask.OPTIONS.get_task({"max_cycles": 45})
    assert task.supports_discrete_actions() and not task.supports_continuous_actions()
    env = _env(task)
    check_env_specs(env, seed=0)
    mask = task.action_mask_spec(env)
    assert list(mask.keys(True, True)) == [("robot", "action_mask")]
    assert mask["robot", "action_mask"].shape == (3, 7) and mask["robot", "action_mask"].dtype == torch.bool
    assert list(task.observation_spec(env).keys(True, True)) == [("robot", "observation")]
    assert "options_steps" in task.info_spec(env)["robot", "info"].keys()
    assert task.action_spec(env)["robot", "action"].space.n == 7
    assert task.max_steps(env) == 5  # ceil(45 / 10) decisions


def test_envs_of_one_callable_draw_different_episodes_and_pickle():
    fun = CoopfdiTask.OPTIONS.get_task({"max_cycles": 30}).get_env_fun(2, False, seed=7, device="cpu")
    first, second = fun(), fun()
    assert (first.seed, second.seed) == (7, 8)
    assert not torch.equal(first.reset()["robot", "observation"], second.reset()["robot", "observation"])
    again = pickle.loads(pickle.dumps(fun))  # BenchMARL's parallel collection pickles it
    assert isinstance(again(), type(first))


def _tiny_experiment(task, tmp_path):
    config = ExperimentConfig.get_from_yaml()
    config.loggers = []
    config.save_folder = str(tmp_path)
    config.max_n_iters, config.max_n_frames = 1, None
    config.on_policy_collected_frames_per_batch = 60
    config.on_policy_n_envs_per_worker = 2
    config.on_policy_minibatch_size = 30
    config.on_policy_n_minibatch_iters = 1
    config.evaluation = config.render = config.create_json = False
    return Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=config,
    )


def test_mappo_keeps_to_the_option_layers_masks(tmp_path):
    """MAPPO's policy samples from a MaskedCategorical over ("robot", "action_mask"): over a rollout of a
    fresh (near-uniform) policy no robot ever chooses a masked option, though masks forbid some."""
    experiment = _tiny_experiment(CoopfdiTask.OPTIONS.get_task({"max_cycles": 300}), tmp_path)
    assert experiment.action_mask_spec is not None
    masked = 0
    for seed in range(3):
        experiment.test_env.set_seed(seed)
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):  # sampled, as in collection
            td = experiment.test_env.rollout(30, policy=experiment.policy)
        masks, actions = td["robot", "action_mask"], td["robot", "action"]
        assert masks.gather(-1, actions.unsqueeze(-1)).all(), seed
        masked += int((~masks).sum())
    assert masked > 0  # the check above could fail: some options were forbidden


def test_mappo_runs_an_iteration_on_the_task(tmp_path):
    experiment = _tiny_experiment(CoopfdiTask.TASK.get_task({"max_cycles": 30}), tmp_path)
    assert experiment.continuous_actions
    experiment.run()
    assert experiment.n_iters_performed == 1 and experiment.total_frames == 60
