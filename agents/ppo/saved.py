"""A model file: SB3's ``model.zip`` and what a coopfdi model adds to it, saved and loaded explicitly.

SB3's ``model.save(path)`` writes the networks, the optimiser and the algorithm's settings. To run a
model again as it was trained, two more facts are needed, a :class:`ModelInfo`:

* ``option_params``: the option layer it chose on (``OptionParams`` keywords, as the YAML's
  ``options:`` gave them), or None for a model of the task's wheel speeds;
* ``masked``: trained with sb3-contrib's ``MaskablePPO`` (then it is loaded as one, and given the
  option layer's action masks when it chooses).

:func:`save_model` writes SB3's zip, then adds the info to it as one more member, ``coopfdi.json``;
SB3's loaders read the members they know and ignore this one, so ``PPO.load(path)`` still works.
:func:`read_info` reads it back (without loading any network) and :func:`load_model` loads the
model with the algorithm it was trained with::

    save_model(model, "runs/x/model.zip", ModelInfo(option_params={"decision_steps": 10}))
    model, info = load_model("runs/x/model.zip")  # PPO here; MaskablePPO for info.masked

``coopfdi train`` saves the final model, the warm start and every checkpoint this way. Models saved
before this file existed (the shipped ``agents/baselines/ppo-baseline`` among them) carried the two
as attributes set on the PPO object, which SB3 wrote into its ``data`` member; :func:`read_info`
reads them from there when a zip has no ``coopfdi.json``, so those models load as they did.
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from pathlib import Path

__all__ = ["INFO_MEMBER", "ModelInfo", "save_model", "add_info", "read_info", "load_model"]

INFO_MEMBER = "coopfdi.json"


@dataclasses.dataclass(frozen=True)
class ModelInfo:
    """What a coopfdi model adds to SB3's zip (module docstring)."""

    option_params: dict | None = None
    """``OptionParams`` keywords of the option layer the model chooses on; None: the task's wheel speeds."""
    masked: bool = False
    """Trained with sb3-contrib's ``MaskablePPO`` (loaded as one; it chooses among the allowed options)."""

    def __post_init__(self) -> None:
        if self.option_params is not None and not isinstance(self.option_params, dict):
            raise TypeError(
                f"option_params: expected a dict of OptionParams keywords or None, got {self.option_params!r}"
            )
        if not isinstance(self.masked, bool):
            raise TypeError(f"masked: expected a bool, got {self.masked!r}")
        if self.masked and self.option_params is None:
            raise ValueError("masked: only a model of the option layer is trained with its masks")


def add_info(path: str | Path, info: ModelInfo) -> None:
    """Add ``info`` to the SB3 zip at ``path`` as its ``coopfdi.json`` member (once: a zip that has one refuses)."""
    with zipfile.ZipFile(path, "a") as zf:
        if INFO_MEMBER in zf.namelist():
            raise ValueError(f"{path}: already holds {INFO_MEMBER}; save the model again instead")
        zf.writestr(INFO_MEMBER, json.dumps(dataclasses.asdict(info), indent=1, sort_keys=True))


def save_model(model, path: str | Path, info: ModelInfo) -> Path:
    """``model.save(path)`` (SB3's zip, ``path`` ending in ``.zip``), then :func:`add_info`; returns ``path``."""
    path = Path(path)
    if path.suffix != ".zip":
        raise ValueError(f"path: expected a file name ending in .zip, got {str(path)!r}")
    model.save(path)
    add_info(path, info)
    return path


def read_info(path: str | Path) -> ModelInfo:
    """The :class:`ModelInfo` of the model zip at ``path``: its ``coopfdi.json``, or for a model saved
    before (no such member), the attributes ``option_params`` and ``masked`` SB3 wrote into ``data``."""
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        if INFO_MEMBER in names:
            return ModelInfo(**json.loads(zf.read(INFO_MEMBER)))
        if "data" not in names:
            raise ValueError(f"{path}: expected a model zip written by SB3 (no 'data' member)")
        data = json.loads(zf.read("data"))
    return ModelInfo(option_params=data.get("option_params"), masked="masked" in data)  # saved before coopfdi.json


def load_model(path: str | Path, device: str = "cpu"):
    """``(model, info)``: the model zip at ``path`` loaded with the algorithm it was trained with
    (``MaskablePPO`` when ``info.masked``, else ``PPO``) on ``device``, and its :class:`ModelInfo`."""
    info = read_info(path)
    if info.masked:
        from sb3_contrib import MaskablePPO

        return MaskablePPO.load(path, device=device), info
    from stable_baselines3 import PPO

    return PPO.load(path, device=device), info
