"""The ``coopfdi`` command line: ``demo``, ``bench``, ``reproduce``, ``sweep``, ``dataset``, ``score``,
``learned`` (:mod:`.commands`) and ``train``, ``evaluate``, ``compare`` (:mod:`.rl`). The only part of
the package that imports ``agents/``."""

from .commands import build_parser, main

__all__ = ["main", "build_parser"]
