"""The training run's arguments and the YAML hyperparameters (no torch, no SB3: the CLI reads this at start)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

from coopfdi_env.task import DRAWN_SEED_LOW, RewardParams, TaskFaults
from coopfdi_env.task.options import OptionParams

__all__ = [
    "HYPERPARAMS",
    "SECTION",
    "PPO_KEYS",
    "CONFIG_KEYS",
    "TrainArgs",
    "load_hyperparams",
    "env_kwargs_from",
    "training_seed",
]

HYPERPARAMS = Path(__file__).resolve().parent.parent / "hyperparams" / "ppo.yml"
SECTION = "coopfdi_options"
BACKENDS = ("batched", "scalar")  # the training envs: the teams as one batch, or one scalar env per team
PPO_KEYS = {
    "policy",
    "n_steps",
    "batch_size",
    "n_epochs",
    "learning_rate",
    "gamma",
    "gae_lambda",
    "clip_range",
    "ent_coef",
    "vf_coef",
    "max_grad_norm",
    "policy_kwargs",
    "target_kl",
    "normalize_advantage",
    "use_sde",
    "sde_sample_freq",
}
CONFIG_KEYS = PPO_KEYS | {"n_envs", "env_kwargs", "warm_start", "frame_stack", "options", "central_critic", "maskable"}
OPTION_KEYS = {f.name for f in fields(OptionParams)}  # a section's options: OptionParams keywords
WARM_START_KEYS = {
    "episodes",
    "epochs",
    "batch_size",
    "learning_rate",
    "probe_weight",
    "dagger_rounds",
    "dagger_episodes",
    "bc_coef",
}


@dataclass
class TrainArgs:
    """Arguments of one training run."""

    timesteps: int = 1_000_000
    """Robot-steps to train for (each team step is three: one per robot)."""
    seed: int = 0
    """Seeds torch, numpy and the training envs (their episodes: DRAWN_SEED_LOW + 1000 seed + k, then drawn)."""
    out: str = "runs/ppo"
    """The run folder (created; a run there is overwritten)."""
    hyperparams: str = str(HYPERPARAMS)
    """The YAML file of hyperparameters."""
    section: str = SECTION
    """Its section to use."""
    checkpoint_every: int = 200_000
    """Save a checkpoint every this many robot-steps (0: none)."""
    progress_bar: bool = True
    """Show a tqdm progress bar on stderr."""
    n_envs: int | None = None
    """Parallel team envs, overriding the YAML's n_envs."""
    threads: int = 1
    """torch threads (the machine is shared: 1)."""
    backend: str = "batched"
    """The training envs: ``"batched"`` (the teams as one batch, ``coopfdi_env.task.batched``) or
    ``"scalar"`` (one env per team); the same episodes bit for bit, so the same model."""
    workers: int = 1
    """Processes the batch is split over (batched backend; the same model for any count)."""
    run_name: str = field(default="", init=False)
    """Set by train(): env, seed and start time."""


def load_hyperparams(path: str | Path = HYPERPARAMS, section: str = SECTION) -> dict:
    """The section of the YAML file, checked against the keys this script knows."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"hyperparams: expected a YAML file, got {str(path)!r} (not found)")
    data = yaml.safe_load(path.read_text()) or {}
    if section not in data:
        raise ValueError(f"hyperparams: {path} has no section {section!r}; it has {sorted(data)}")
    config = dict(data[section])
    unknown = set(config) - CONFIG_KEYS
    if unknown:
        raise ValueError(
            f"hyperparams [{section}]: unknown key(s) {sorted(unknown)}; expected some of {sorted(CONFIG_KEYS)}"
        )
    return config


def env_kwargs_from(config: dict) -> dict:
    """``make_task_parallel_env`` keywords from a config's ``env_kwargs`` (rewards as a RewardParams)."""
    kw = dict(config.get("env_kwargs") or {})
    if "rewards" in kw:
        kw["rewards"] = RewardParams(**(kw["rewards"] or {}))
    if "faults" in kw:
        kw["faults"] = TaskFaults(**(kw["faults"] or {}))
    return kw


def options_config(value, section: str) -> dict | None:
    """The ``options`` mapping of a section: ``OptionParams`` keywords (train on the option layer), or None."""
    if value is None:
        return None
    if not isinstance(value, dict) or set(value) - OPTION_KEYS:
        raise ValueError(
            f"hyperparams [{section}] options: expected a mapping with keys among {sorted(OPTION_KEYS)}, got {value!r}"
        )
    return dict(value)


def training_seed(seed: int) -> int:
    """The first training episode's seed for run seed ``seed``, in the training range."""
    return DRAWN_SEED_LOW + 1000 * int(seed)
