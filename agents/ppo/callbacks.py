"""The training run's callbacks (stable-baselines3 ``BaseCallback`` subclasses)."""

from __future__ import annotations

from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from tqdm import tqdm

from .saved import ModelInfo, save_model

__all__ = ["TqdmProgress", "FirstSeeds", "Checkpoint"]


class TqdmProgress(BaseCallback):
    """A plain tqdm bar over ``total`` robot-steps (SB3's own needs rich as well)."""

    def __init__(self, total: int):
        super().__init__()
        self.total = int(total)

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.total, unit="step", smoothing=0.05, mininterval=2.0)

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.bar.close()


class FirstSeeds(BaseCallback):
    """Records the seeds of the first training episodes (to show they lie in the training range);
    given ``seeds`` (a resumed run's), keeps them."""

    def __init__(self, seeds: list[int] | None = None):
        super().__init__()
        self.given = seeds is not None
        self.seeds: list[int] = list(seeds or [])

    def _on_training_start(self) -> None:
        if self.given:
            return
        infos = self.training_env.unwrapped.reset_infos
        # the scalar task's infos carry the seed under "task", the batched envs' at the top
        found = [i["task"].get("episode_seed") if "task" in i else i.get("episode_seed") for i in infos]
        self.seeds = sorted({int(s) for s in found if s is not None})

    def _on_step(self) -> bool:
        return True


class Checkpoint(CheckpointCallback):
    """SB3's ``CheckpointCallback`` (the same files, ``<name_prefix>_<timesteps>_steps.zip`` every
    ``save_freq`` calls), each saved with ``info`` (:func:`~agents.ppo.saved.save_model`), so that a
    checkpoint runs as the final model does."""

    def __init__(self, save_freq: int, save_path: str | Path, info: ModelInfo, name_prefix: str = "ppo"):
        super().__init__(save_freq, str(save_path), name_prefix=name_prefix)
        self.info = info

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            save_model(self.model, self._checkpoint_path(extension="zip"), self.info)
        return True
