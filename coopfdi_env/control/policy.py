"""The policy interface: what ``coopfdi evaluate`` runs and :func:`coopfdi_env.task.run_episode` drives."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Policy"]


@runtime_checkable
class Policy(Protocol):
    """A team policy over a PettingZoo parallel env: ``policy(observations) -> actions``.

    ``reset(seed)`` starts an episode: with an int, every random generator the policy uses
    restarts from it (so an episode's actions depend on its seed alone, in any process); with
    None the generators continue where they are and only the episode state is forgotten.
    Every policy in ``coopfdi_env.control`` and ``agents/`` has this signature.
    """

    def reset(self, seed: int | None = None) -> None:
        """A new episode (see the class docstring)."""

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The live agents' actions for their observations."""
