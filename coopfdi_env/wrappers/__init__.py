"""The FDI layers as env wrappers: thin adapters over the plain classes of ``coopfdi_env.fdi``."""

from .base import GymFDIWrapper, Layer, ParallelFDIWrapper, find_layer
from .continuous import ContinuousFDI, GymContinuousFDI, ParallelContinuousFDI
from .cooperative import CooperativeFDI, GymCooperativeFDI, ParallelCooperativeFDI, find_diagnoser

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
    "find_layer",
    "find_diagnoser",
]
