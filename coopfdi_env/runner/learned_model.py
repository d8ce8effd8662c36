"""A trained ``coopfdi learned`` model as a layer-1 detector (docs/learned_detector.md).

The few functions that both ``coopfdi learned`` (:mod:`coopfdi_env.runner.learned`) and the layer-1
campaign of ``coopfdi reproduce --learned MODEL`` (:mod:`coopfdi_env.runner.tasks`,
:mod:`coopfdi_env.runner.batched`) need: reading a model file (:func:`load_model`), the sha256 of its
bytes (:func:`model_sha256`, recorded in the reproduce config so that a run's records name the model
they came from), and the :class:`~coopfdi_env.fdi.learned.LearnedDetector` it makes
(:func:`learned_detector`). No dataset, no pyarrow: joblib and scikit-learn only, when a model is read.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from coopfdi_env.fdi.learned import LearnedDetector, RuleParams

__all__ = ["MODEL_FORMAT", "LEARNED_SPEC", "load_model", "model_sha256", "learned_detector"]

MODEL_FORMAT = 1
LEARNED_SPEC = "learned"  # the learned detector's name in reproduce's records and tables


def _joblib():
    try:
        import joblib
        import sklearn  # noqa: F401 - the classifier's own module must be importable to unpickle it
    except ImportError:
        raise ValueError("coopfdi learned needs scikit-learn: pip install 'coopfdi-env[dataset]'") from None
    return joblib


def load_model(path: Path | str) -> dict:
    """A bundle (``{"classifier", "settings"}``) written by ``coopfdi learned train``
    (:func:`coopfdi_env.runner.learned.save_model`); a ``ValueError`` naming the file if it is not one
    (missing, unreadable, or of another format), a ``TypeError`` for a path that is no path."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"MODEL: expected the path of a model file, got {type(path).__name__} {path!r}")
    joblib = _joblib()
    path = Path(path)
    if not path.is_file():
        raise ValueError(
            f"MODEL: expected a model file written by coopfdi learned train, got {str(path)!r} (no such file)"
        )
    try:
        bundle = joblib.load(path)
    except Exception as err:  # noqa: BLE001 - anything joblib cannot read is not a model
        raise ValueError(
            f"MODEL: expected a model file written by coopfdi learned train, got {str(path)!r} ({err})"
        ) from None
    if not isinstance(bundle, dict) or bundle.get("settings", {}).get("format") != MODEL_FORMAT:
        raise ValueError(f"MODEL: expected a coopfdi learned model of format {MODEL_FORMAT}, got {str(path)!r}")
    return bundle


def model_sha256(path: Path | str) -> str:
    """The sha256 (hex) of the file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def learned_detector(bundle: dict, *, robot: Any, dt_s: float, noise: Any, n_robots: int = 1) -> LearnedDetector:
    """The bundle's classifier, classes, window and rule as a :class:`LearnedDetector` over
    ``n_robots`` rows; a ``ValueError`` if the model is not of the layer-1 setting."""
    s = bundle["settings"]
    if s.get("setting") != "layer1":
        raise ValueError(f"MODEL: expected a model of the 'layer1' setting, got {s.get('setting')!r}")
    return LearnedDetector(
        robot=robot, dt_s=dt_s, noise=noise, n_robots=n_robots, model=bundle["classifier"],
        classes=s["classes"], window=s["window"], rule=RuleParams(**s["rule"]),
    )  # fmt: skip
