"""coopfdi's task and option layer as BenchMARL tasks (``pip install "coopfdi-env[benchmarl]"``, docs/benchmarl.md).

``import coopfdi_env`` does not import this module (nor BenchMARL, TorchRL or torch); import it
explicitly, in an env that has the ``benchmarl`` extra (BenchMARL 1.5 pins torchrl < 0.12: give
it an env of its own). Importing it adds the two tasks to BenchMARL's task registry
(``benchmarl.environments.task_config_registry``) under the names below.

| BenchMARL name | enum member | env | actions | action mask | config |
|---|---|---|---|---|---|
| ``coopfdi/task`` | ``CoopfdiTask.TASK`` | ``coopfdi_env.make_task_parallel_env`` | continuous, ``Box(-1, 1, (3,))`` per robot | none | :class:`TaskConfig` |
| ``coopfdi/options`` | ``CoopfdiTask.OPTIONS`` | ``coopfdi_env.make_options_parallel_env`` (the option layer) | discrete, ``Discrete(7)`` per robot | ``("robot", "action_mask")`` | :class:`OptionsConfig` |

Usage, no glue of the user's::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig
    from coopfdi_env.benchmarl import CoopfdiTask

    task = CoopfdiTask.OPTIONS.get_task({"max_cycles": 100})  # or .get_from_yaml(), the defaults
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=MlpConfig.get_from_yaml(),
               seed=0, config=ExperimentConfig.get_from_yaml()).run()

Each env is TorchRL's ``PettingZooWrapper`` over ``FlatInfo(env)`` (``coopfdi_env.wrappers.flat_info``:
fixed-shape numeric infos, no NaN, no ground truth): one group ``"robot"`` with the three robots
(they share their spaces and live and end together: no agent mask, ``done_on_any``), no global
state (MAPPO's critic reads the robots' observations). BenchMARL's specs:

* ``observation_spec``: ``("robot", "observation")``, the task's 43 entries per robot
  (``coopfdi_env.task.env``) or the option layer's decision-level observation
  (``coopfdi_env.task.options``);
* ``info_spec``: ``("robot", "info")``, the flat infos (BenchMARL logs their means under
  ``collection/robot/info/<key>``);
* ``action_mask_spec``: ``("robot", "action_mask")`` (bool) on the option layer, which
  BenchMARL's discrete policies (MAPPO's ``MaskedCategorical``) keep to; ``None`` on the task;
* ``state_spec``: ``None``; ``max_steps``: the episode's steps (``max_cycles`` control steps
  on the task, ``ceil(max_cycles / decision_steps)`` decisions on the option layer);
  ``has_render``: False (BenchMARL's evaluation videos are not wired).

Seeds: the ``k``-th env made by one ``get_env_fun(...)`` callable is seeded ``seed + k`` (k = 0,
1, ...), so the ``n_envs_per_worker`` envs of BenchMARL's serial collection draw different
episodes. Its process-parallel collection (``parallel_collection=True``) copies the callable
into each worker before any env is made: there every worker starts from ``seed``.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

try:
    from benchmarl.environments import Task, TaskClass, task_config_registry
    from torchrl.data import Composite
    from torchrl.envs import EnvBase
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
except ImportError as exc:  # pragma: no cover - the message is the point
    raise ImportError(
        'coopfdi_env.benchmarl needs BenchMARL: pip install "coopfdi-env[benchmarl]" in an env of its own, '
        f"torch pinned (docs/benchmarl.md); could not import {exc.name or exc}"
    ) from exc

from coopfdi_env.task import MAX_CYCLES, RewardParams, TaskFaults, make_task_parallel_env
from coopfdi_env.task.driver import OptionParams
from coopfdi_env.task.options import make_options_parallel_env
from coopfdi_env.wrappers import FlatInfo

__all__ = ["CoopfdiTask", "CoopfdiTaskClass", "TaskConfig", "OptionsConfig", "ENV_NAME", "GROUP"]

ENV_NAME = "coopfdi"
"""The environment's name in BenchMARL (tasks ``coopfdi/task``, ``coopfdi/options``; log folders)."""
GROUP = "robot"
"""The one agent group (TorchRL's default grouping by name: ``robot_0`` .. ``robot_2``)."""


@dataclass
class TaskConfig:
    """``coopfdi/task``'s config: the keywords of ``make_task_parallel_env``, as plain values (yaml-friendly).

    ``rewards`` and ``faults`` hold the fields of ``RewardParams`` and ``TaskFaults`` to change
    from their defaults (``{}``: the defaults).
    """

    max_cycles: int = MAX_CYCLES
    """Control steps (0.1 s) per episode."""
    memory_steps: int = 300
    """The task's memory scale (``make_task_parallel_env``)."""
    sample_count: Any = "eq14"
    """Layer 2's sample count (``"eq14"`` or an int; ``CooperativeFDI``)."""
    rewards: dict = field(default_factory=dict)
    """``RewardParams`` fields to change."""
    faults: dict = field(default_factory=dict)
    """``TaskFaults`` fields to change (sequences as lists or tuples)."""


@dataclass
class OptionsConfig(TaskConfig):
    """``coopfdi/options``'s config: :class:`TaskConfig`'s fields and ``options``, the fields of
    ``OptionParams`` to change (``decision_steps``, ``excite_speed``, ...)."""

    options: dict = field(default_factory=dict)
    """``OptionParams`` fields to change."""


def _params(cls, overrides, what: str):
    """``cls(**overrides)`` with the message naming ``what`` and ``cls``'s fields on a bad key."""
    if not isinstance(overrides, Mapping):
        raise TypeError(f"{what}: expected a mapping of {cls.__name__} fields, got {type(overrides).__name__}")
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise ValueError(f"{what}: unknown {cls.__name__} field(s) {unknown}; expected some of {names}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    return cls(**values)


class CoopfdiTaskClass(TaskClass):
    """BenchMARL's ``TaskClass`` for ``coopfdi/task`` and ``coopfdi/options`` (module docstring)."""

    def __init__(self, name: str, config: Mapping[str, Any] | None):
        if name not in CoopfdiTask.__members__:
            raise ValueError(f"coopfdi BenchMARL task: expected one of {list(CoopfdiTask.__members__)}, got {name!r}")
        super().__init__(name=name, config=self.check_config(name, config))

    # -- config ---------------------------------------------------------------------------------

    @staticmethod
    def config_class(name: str) -> type[TaskConfig]:
        """The task's config dataclass: :class:`TaskConfig` or :class:`OptionsConfig`."""
        return OptionsConfig if name == "OPTIONS" else TaskConfig

    @classmethod
    def check_config(cls, name: str, config: Mapping[str, Any] | None) -> dict[str, Any]:
        """The full config (defaults filled in) as a plain dict; ValueError/TypeError on a bad one."""
        config_class = cls.config_class(name)
        if config is None:
            config = {}
        if dataclasses.is_dataclass(config) and not isinstance(config, type):
            config = dataclasses.asdict(config)
        if not isinstance(config, Mapping):
            raise TypeError(
                f"coopfdi/{name.lower()} config: expected a mapping or a {config_class.__name__}, got {type(config).__name__}"
            )
        names = [f.name for f in dataclasses.fields(config_class)]
        unknown = sorted(set(config) - set(names))
        if unknown:
            raise ValueError(f"coopfdi/{name.lower()} config: unknown key(s) {unknown}; expected some of {names}")
        full = dataclasses.asdict(config_class(**copy.deepcopy(dict(config))))
        for key in ("max_cycles", "memory_steps"):
            value = full[key]
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise TypeError(f"coopfdi/{name.lower()} config {key!r}: expected an int, got {value!r}")
            if value < 1:
                raise ValueError(f"coopfdi/{name.lower()} config {key!r}: expected an int >= 1, got {value!r}")
        _params(RewardParams, full["rewards"], f"coopfdi/{name.lower()} config 'rewards'")
        _params(TaskFaults, full["faults"], f"coopfdi/{name.lower()} config 'faults'")
        if "options" in full:
            _params(OptionParams, full["options"], f"coopfdi/{name.lower()} config 'options'")
        return full

    def _env_kwargs(self) -> dict[str, Any]:
        config = self.check_config(self.name, self.config)  # the config may have been changed in place since
        kwargs = {
            "max_cycles": config["max_cycles"],
            "memory_steps": config["memory_steps"],
            "sample_count": config["sample_count"],
            "rewards": _params(RewardParams, config["rewards"], "rewards"),
            "faults": _params(TaskFaults, config["faults"], "faults"),
        }
        if self.name == "OPTIONS":
            kwargs["params"] = _params(OptionParams, config["options"], "options")
        return kwargs

    def make_parallel_env(self):
        """The PettingZoo parallel env of this task and config (before ``FlatInfo`` and TorchRL)."""
        kwargs = self._env_kwargs()
        return make_options_parallel_env(**kwargs) if self.name == "OPTIONS" else make_task_parallel_env(**kwargs)

    # -- BenchMARL's TaskClass ------------------------------------------------------------------

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device) -> _EnvFactory:
        # Not vectorised: BenchMARL wraps the envs in a SerialEnv (or ParallelEnv) of num_envs itself.
        if continuous_actions != (self.name == "TASK"):
            kind = "continuous" if continuous_actions else "discrete"
            raise ValueError(
                f"coopfdi/{self.name.lower()}: has {'continuous' if self.name == 'TASK' else 'discrete'} actions, "
                f"asked for {kind}"
            )
        self._env_kwargs()  # a bad config fails here, not in a worker
        return _EnvFactory(self, seed, device)

    def supports_continuous_actions(self) -> bool:
        return self.name == "TASK"

    def supports_discrete_actions(self) -> bool:
        return self.name == "OPTIONS"

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        config = self.check_config(self.name, self.config)
        if self.name == "OPTIONS":
            decision_steps = _params(OptionParams, config["options"], "options").decision_steps
            return math.ceil(config["max_cycles"] / decision_steps)
        return config["max_cycles"]

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def _group_entries(self, env: EnvBase, key: str) -> Composite | None:
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            group_spec = spec[group]
            for k in list(group_spec.keys()):
                if k != key:
                    del group_spec[k]
            if group_spec.is_empty():
                del spec[group]
        return None if spec.is_empty() else spec

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._group_entries(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return self._group_entries(env, "info")

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return self._group_entries(env, "action_mask")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        return ENV_NAME


class _EnvFactory:
    """``get_env_fun``'s callable: each call makes a new TorchRL env, the ``k``-th seeded ``seed + k``.

    A class, not a lambda, so that BenchMARL's process-parallel collection can pickle it.
    """

    def __init__(self, task: CoopfdiTaskClass, seed: int | None, device):
        self.task = copy.deepcopy(task)
        self.seed = seed
        self.device = device
        self.made = 0

    def __call__(self) -> EnvBase:
        seed = None if self.seed is None else self.seed + self.made
        self.made += 1
        with warnings.catch_warnings():
            # TorchRL warns at every env that it is tested with PettingZoo 1.24.3 (the tests pass on ours)
            warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested", category=UserWarning)
            return PettingZooWrapper(
                env=FlatInfo(self.task.make_parallel_env()),
                use_mask=False,
                done_on_any=True,
                return_state=False,
                categorical_actions=True,
                seed=seed,
                device=self.device,
            )


class CoopfdiTask(Task):
    """coopfdi's BenchMARL tasks: ``TASK`` (``coopfdi/task``) and ``OPTIONS`` (``coopfdi/options``).

    ``get_task(config)`` takes a mapping of :class:`TaskConfig` / :class:`OptionsConfig` fields
    (the others keep their defaults); ``get_task()`` and ``get_from_yaml()`` give the defaults
    (the package ships no yaml: the dataclasses are the defaults); ``get_from_yaml(path)`` reads
    a yaml file of those fields.
    """

    TASK = None
    OPTIONS = None

    @staticmethod
    def associated_class():
        return CoopfdiTaskClass

    def get_task(self, config: Mapping[str, Any] | None = None) -> CoopfdiTaskClass:
        return CoopfdiTaskClass(name=self.name, config=config)

    def get_from_yaml(self, path: str | None = None) -> CoopfdiTaskClass:
        if path is None:
            return self.get_task()
        import yaml

        with open(path) as f:
            config = yaml.safe_load(f) or {}
        return self.get_task(config)


for _task in CoopfdiTask:
    task_config_registry[f"{ENV_NAME}/{_task.name.lower()}"] = _task
