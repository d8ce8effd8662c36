"""``coopfdi_env`` imports and runs without stable-baselines3: only ``agents/`` (and the command line,
through it) needs SB3 (README, Layout; the import-linter contract says the same of the imports)."""

import os
import subprocess
import sys
from pathlib import Path

import coopfdi_env

ROOT = str(Path(coopfdi_env.__file__).resolve().parents[1])

CHILD = r"""
import importlib, pkgutil, sys

BLOCKED = ("stable_baselines3", "sb3_contrib")


class Blocked:  # refuses SB3 and sb3-contrib as if they were not installed
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (blocked by the test)", name=name)
        return None


sys.meta_path.insert(0, Blocked())
try:
    import stable_baselines3  # noqa: F401
except ModuleNotFoundError:
    pass
else:
    raise SystemExit("the block did not hold")

import gymnasium as gym
import numpy as np

import coopfdi_env

# nor does `import coopfdi_env` import BenchMARL's module (it needs the benchmarl extra's env)
assert not [m for m in sys.modules if "benchmarl" in m], sorted(m for m in sys.modules if "benchmarl" in m)
import coopfdi_env.task
from coopfdi_env.task.batched import TeamOptions
from coopfdi_env.task.options import OPTIONS_ID, ParallelTeamOptions

modules = [m.name for m in pkgutil.walk_packages(coopfdi_env.__path__, "coopfdi_env.")]
# every module but the command line's, which imports agents/, and BenchMARL's, which needs the benchmarl
# extra's env (it has no SB3 at all: tests/examples/test_benchmarl_example.py runs the module there)
for name in modules:
    if not name.startswith(("coopfdi_env.cli", "coopfdi_env.benchmarl")):
        importlib.import_module(name)

env = gym.make(OPTIONS_ID, max_cycles=30)
obs, _ = env.reset(seed=0)
for _ in range(3):
    obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
assert env.observation_space.contains(obs) and np.isfinite(reward)

par = ParallelTeamOptions(max_cycles=30)
obs, infos = par.reset(seed=1)
obs, rewards, *_ = par.step({a: 2 for a in par.agents})
assert set(obs) == set(par.possible_agents) and all(np.isfinite(r) for r in rewards.values())

task = gym.make(coopfdi_env.task.TEAM_ID)
obs, _ = task.reset(seed=2)
for _ in range(3):
    obs, reward, *_ = task.step(task.action_space.sample())
assert task.observation_space.contains(obs)

batch = TeamOptions(2, max_cycles=30)
batch.reset(seed=3)
batch.step(np.full((2, 3), 2))

loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
assert not loaded, loaded
print("ok", len(modules))
"""


def test_coopfdi_env_imports_and_steps_with_sb3_blocked():
    done = subprocess.run(
        [sys.executable, "-c", CHILD],
        cwd=ROOT,
        env=dict(os.environ),  # the caller's environment (some machines set OPENBLAS_CORETYPE)
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.startswith("ok")
