"""Run a trace in a child process with ``NUMBA_DISABLE_JIT=1`` (the kernels as Python)."""

import os
import pickle
import subprocess
import sys
from pathlib import Path

import coopfdi_env


def trace_without_jit(code: str):
    """``trace()`` of the module source ``code``, run in a child process with ``NUMBA_DISABLE_JIT=1``,
    unpickled. The child gets the parent's environment (``OPENBLAS_CORETYPE`` and the like) with this
    checkout first on its ``PYTHONPATH``."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    root = str(Path(coopfdi_env.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    child = code + "\nimport pickle, sys\nsys.stdout.buffer.write(pickle.dumps(trace()))\n"
    return pickle.loads(subprocess.run([sys.executable, "-c", child], env=env, capture_output=True, check=True).stdout)
