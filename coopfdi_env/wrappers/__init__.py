"""The FDI layers as env wrappers (thin adapters over the plain classes of ``coopfdi_env.fdi``), and ``FlatInfo``."""

from .base import GymFDIWrapper, Layer, ParallelFDIWrapper, find_layer
from .continuous import ContinuousFDI, GymContinuousFDI, ParallelContinuousFDI
from .cooperative import CooperativeFDI, GymCooperativeFDI, ParallelCooperativeFDI, find_diagnoser
from .flat_info import (
    FAULT_CODES,
    KIND_CODES,
    PROBE_CODES,
    STATUS_CODES,
    WITHDRAW_CODES,
    FlatInfo,
    GymFlatInfo,
    InfoFlattener,
    ParallelFlatInfo,
)

__all__ = [
    "ContinuousFDI",
    "CooperativeFDI",
    "FlatInfo",
    "GymContinuousFDI",
    "ParallelContinuousFDI",
    "GymCooperativeFDI",
    "ParallelCooperativeFDI",
    "GymFlatInfo",
    "ParallelFlatInfo",
    "InfoFlattener",
    "FAULT_CODES",
    "PROBE_CODES",
    "STATUS_CODES",
    "KIND_CODES",
    "WITHDRAW_CODES",
    "ParallelFDIWrapper",
    "GymFDIWrapper",
    "Layer",
    "find_layer",
    "find_diagnoser",
]
