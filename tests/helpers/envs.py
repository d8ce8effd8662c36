"""Helpers shared by the env and wrapper tests: seeded random rollouts, and exact comparison of their traces."""

import struct

import numpy as np


def rollout(env, seed, steps, options=None):
    """``steps`` steps of uniform random actions from ``reset(seed)``, resetting when the episode ends; the trace."""
    obs, infos = env.reset(seed=seed, options=options)
    rng = np.random.default_rng(seed + 1)
    trace = [(obs, infos)]
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
            trace.append(("reset", obs, infos))
        actions = {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
        trace.append(env.step(actions))
    return trace


def same(a, b):
    """Equal to the bit, dtypes and types included, through dicts, lists and tuples."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


def identical(a, b) -> bool:
    """Equal to the bit (NaN payloads and the sign of zero included), types and dtypes too."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(identical(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(identical(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, (float, np.floating)):
        return struct.pack("<d", a) == struct.pack("<d", b)
    return a == b
