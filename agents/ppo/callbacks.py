"""The training run's callbacks (stable-baselines3 ``BaseCallback`` subclasses)."""

from __future__ import annotations

from stable_baselines3.common.callbacks import BaseCallback
from tqdm import tqdm

__all__ = ["actor_parameters", "CriticWarmup", "TqdmProgress", "FirstSeeds"]


def actor_parameters(policy) -> list:
    """The actor's parameters of an SB3 ``ActorCriticPolicy`` (its MLP branch, action net and log-std)."""
    return [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]


class CriticWarmup(BaseCallback):
    """Freezes the actor for the first ``steps`` robot-steps: PPO's updates then fit only the critic,
    to the returns of the starting policy, so that the first actor updates follow advantages from a
    fitted critic rather than from a random one."""

    def __init__(self, steps: int):
        super().__init__()
        self.steps = int(steps)

    def _set(self, trainable: bool) -> None:
        for p in actor_parameters(self.model.policy):
            p.requires_grad_(trainable)

    def _on_training_start(self) -> None:
        self._set(self.model.num_timesteps >= self.steps)

    def _on_rollout_end(self) -> None:
        self._set(self.model.num_timesteps >= self.steps)

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._set(True)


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
    """Records the seeds of the first training episodes (to show they lie in the training range)."""

    def __init__(self):
        super().__init__()
        self.seeds: list[int] = []

    def _on_training_start(self) -> None:
        infos = self.training_env.unwrapped.reset_infos
        # the scalar task's infos carry the seed under "task", the batched envs' at the top
        found = [i["task"].get("episode_seed") if "task" in i else i.get("episode_seed") for i in infos]
        self.seeds = sorted({int(s) for s in found if s is not None})

    def _on_step(self) -> bool:
        return True
