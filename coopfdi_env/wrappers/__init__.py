"""The FDI layers as env wrappers: thin adapters over the plain classes of ``coopfdi_env.fdi``."""

from .base import GymFDIWrapper, Layer, ParallelFDIWrapper
from .cooperative import CooperativeFDI, GymCooperativeFDI, ParallelCooperativeFDI
from .continuous import ContinuousFDI, GymContinuousFDI, ParallelContinuousFDI

__all__ = [
    "ContinuousFDI",
    "CooperativeFDI",
    "GymContinuousFDI",
    "ParallelContinuousFDI",
    "GymCooperativeFDI",
    "ParallelCooperativeFDI",
    "ParallelFDIWrapper",
    "GymFDIWrapper",
    "Layer",
]
