"""The team picture's kernel (coopfdi_env.control.kernels.picture_update): what the methods return
from its arrays, and the same bits without the JIT."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.control.team import TeamPicture

# A trace of pictures of 2 to 4 robots: noisy and frozen compasses, repeated sonars, contacts,
# sightings sparse and dense (relays, estimates that expire), commands or none, forgotten pairs.
TRACE = """
import numpy as np
from coopfdi_env.control.team import TeamPicture


def trace():
    out = []
    for seed, n in ((0, 2), (1, 3), (2, 3), (3, 4)):
        rng = np.random.default_rng(seed)
        pic = TeamPicture(n, memory_steps=12)
        frozen = rng.integers(20, 60, (n, 2))  # when each compass and sonar sticks
        compass, sonar = rng.uniform(0.0, 360.0, n), rng.uniform(0.0, 3.0, n)
        sight = 0.5 if seed % 2 else 0.05
        for t in range(80):
            rows = np.zeros((n, 5 + 3 * (n - 1)), dtype=np.float32)
            rows[:, :3] = rng.normal(0.0, 6.0, (n, 3))
            for i in range(n):
                if t < frozen[i, 0]:
                    compass[i] = (compass[i] + rng.normal(0.0, 40.0 if rng.random() < 0.1 else 3.0)) % 360.0
                if t < frozen[i, 1]:
                    sonar[i] = rng.choice([0.0, 3.0, rng.uniform(0.0, 0.03), rng.uniform(0.0, 3.0)])
                for k in range(n - 1):
                    if rng.random() < sight:
                        rows[i, 5 + 3 * k : 8 + 3 * k] = [1.0, rng.uniform(-40.0, 40.0), rng.uniform(0.1, 2.0)]
            rows[:, 3], rows[:, 4] = compass, sonar
            trusted = (rng.random(n) < 0.8).tolist() if t % 2 else None
            commands = rng.uniform(-10.0, 10.0, (n, 2)) if t % 5 else None
            pic.update(rows.tolist() if t % 3 else rows, trusted, commands)
            if rng.random() < 0.1:
                pic.forget(int(rng.integers(n)), int(rng.integers(n)))
            out.append(
                [
                    [pic.heading(i), pic.compass_ok[i], pic.sonar_frozen(i)]
                    + [(pic.vector(i, j), pic.locate(i, j), pic.locate(i, j, 3)) for j in range(n)]
                    for i in range(n)
                ]
            )
        out.append([a.tobytes() for a in (pic.vec, pic.known, pic.age, pic.heading_deg, pic.compass_ok)])
    return out
"""


def test_the_same_bits_without_the_jit():
    """``NUMBA_DISABLE_JIT=1`` runs the kernel as Python: the same trace bit for bit."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    root = str(Path(coopfdi_env.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    child = TRACE + "\nimport pickle, sys\nsys.stdout.buffer.write(pickle.dumps(trace()))\n"
    got = pickle.loads(subprocess.run([sys.executable, "-c", child], env=env, capture_output=True, check=True).stdout)
    space: dict = {}
    exec(TRACE, space)
    assert pickle.dumps(got) == pickle.dumps(space["trace"]())


def test_the_methods_return_python_numbers_and_none():
    pic = TeamPicture(3)
    assert pic.heading(0) is None and pic.vector(0, 1) is None and pic.locate(0, 1) is None
    row = [0.0, 0.0, 0.0, 90.0, 2.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0]  # robot 0 sees robot 1 1 m ahead
    pic.update([row, [0.0, 0.0, 0.0, 10.0, 2.0] + [0.0] * 6, [0.0, 0.0, 0.0, 20.0, 2.0] + [0.0] * 6])
    assert type(pic.heading(0)) is float and pic.heading(0) == 90.0
    v = pic.vector(0, 1)
    assert type(v) is tuple and all(type(x) is float for x in v)
    b, d, age = pic.locate(0, 1)
    assert type(b) is float and type(d) is float and type(age) is int and age == 0
    assert pic.known[0, 1] and pic.known[1, 0] and not pic.known[0, 2]
    pic.forget(0, 1)
    assert pic.vector(0, 1) is None and pic.locate(0, 1) is None and pic.vector(1, 0) is not None
    assert pic.vec.shape == (3, 3, 2) and pic.age.dtype == np.int64 and pic.compass_ok.dtype == np.bool_
    pic.reset()
    assert pic.heading(0) is None and not pic.known.any() and pic.compass_ok.all()


def test_one_compiled_signature():
    from coopfdi_env.control.kernels import picture_update

    pic = TeamPicture(3)
    rows = np.zeros((3, 11), dtype=np.float32)
    pic.update(rows)
    pic.update(rows.tolist(), [True, False, True], [(1.0, 2.0)] * 3)
    pic.update(rows.astype(np.float64), np.ones(3, dtype=bool), np.zeros((3, 4), dtype=np.float32))
    if hasattr(picture_update, "signatures"):  # not under NUMBA_DISABLE_JIT=1
        assert len(picture_update.signatures) == 1


def test_inputs_of_the_wrong_shape_raise():
    """The kernel checks no bounds: the picture checks the shapes first."""
    pic = TeamPicture(3)
    rows = np.zeros((3, 11))
    for bad in (np.zeros((2, 11)), np.zeros((3, 10)), np.zeros(11)):
        with pytest.raises(ValueError, match="rows"):
            pic.update(bad)
    with pytest.raises(ValueError, match="sonar_trusted"):
        pic.update(rows, [True, True])
    with pytest.raises(ValueError, match="commands_rad_s"):
        pic.update(rows, None, np.zeros((2, 2)))
    assert pic.heading(0) is None  # nothing was updated
