"""The training run's callbacks (stable-baselines3 ``BaseCallback`` subclasses)."""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

__all__ = ["TqdmProgress", "FirstSeeds"]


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
