"""Every env and wrapper stack pickles and deep-copies, and the copy goes on exactly as the original.

One scenario per stack (both plants): robot_0's right wheel is stuck from the start and it drives,
so layer 1 detects it and probes (``probe="auto"``, or ``"policy"`` with the probe component
asked for at step 2); robot_1 has a sonar offset; at step 2 robots 1 and 2 are teleported into a
meeting, and at step 24 robots 1 and 0 (a robot alone is teleported back to its start pose).
Copies are made before reset (pickle), right after reset (deepcopy), at step 5 with a probe
running and a meeting in progress (pickle), and at step 10 with the meeting done and the probe
still running (deepcopy). The original stops at step 10; each copy then runs to the end of the
episode (truncated at 60), through the end of the probe and the second meeting, and into a new
episode of ``reset()`` without a seed; then the original runs the same steps. Every output must be
identical to the bit: a copy that shared state with the original in either direction would have
moved it, or been moved by it.
"""

import copy
import gc
import os
import pickle
import subprocess
import sys
import types
from enum import Enum
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.fdi.bank import KalmanBank
from coopfdi_env.fdi.models import BankParams, build_models
from coopfdi_env.sim.config import RobotParams, noise_preset
from coopfdi_env.sim.core import TeamSim, TeamView
from coopfdi_env.sim.envs import CoopRobotsEnv, SingleRobotEnv
from coopfdi_env.sim.world import meeting_poses
from coopfdi_env.task import SINGLE_ID, TEAM_ID
from coopfdi_env.wrappers import ContinuousFDI, CooperativeFDI, FlatInfo, find_layer
from coopfdi_env.wrappers.continuous import ContinuousLayer
from coopfdi_env.wrappers.cooperative import CooperativeLayer

from helpers.envs import identical

T = 60  # episode length; the last copy is made at step 10, so every copy goes on for >= 50 steps
AFTER = 3  # steps into the next episode (reset without a seed: the copied generators)
K_MEETING, K_DONE = 5, 10
SEED = 3
FAULTS = [
    {"agent": "robot_0", "fault": "right_wheel_stuck", "onset_s": 0.0},
    {"agent": "robot_1", "fault": "sonar_offset", "onset_s": 0.0, "magnitude": 0.3},
]
PLANTS = ["pymunk", "kinematic"]


def _pz(**kw):
    return coopfdi_env.parallel_env(max_cycles=T, **kw)


def _gym(env_id, **kw):
    return gym.make(env_id, max_episode_steps=T, **kw)


SINGLE, COOP = "coopfdi_env/SingleRobot-v0", "coopfdi_env/CoopRobots-v0"
STACKS = {
    # PettingZoo
    "pz_core": lambda p: _pz(plant=p),
    "pz_cont_off": lambda p: ContinuousFDI(_pz(plant=p)),
    "pz_cont_auto_observe": lambda p: ContinuousFDI(_pz(plant=p), probe="auto", observe=True),
    # the filterpy reference runs 8 scipy-backed filters per robot (~4 ms a robot-step): one robot
    "pz_cont_policy_filterpy": lambda p: ContinuousFDI(
        _pz(plant=p, n_robots=1), probe="policy", observe=True, backend="filterpy"
    ),
    "pz_coop": lambda p: CooperativeFDI(_pz(plant=p), observe=True),
    "pz_cont_of_coop": lambda p: ContinuousFDI(CooperativeFDI(_pz(plant=p), observe=True), probe="auto", observe=True),
    "pz_coop_of_cont": lambda p: CooperativeFDI(ContinuousFDI(_pz(plant=p), probe="policy")),
    "pz_task": lambda p: coopfdi_env.make_task_parallel_env(max_cycles=T, plant=p),
    "pz_flat_task": lambda p: FlatInfo(coopfdi_env.make_task_parallel_env(max_cycles=T, plant=p)),
    # Gymnasium
    "gym_single_class": lambda p: SingleRobotEnv(plant=p),
    "gym_coop_class": lambda p: CoopRobotsEnv(plant=p),
    "gym_single": lambda p: _gym(SINGLE, plant=p),
    "gym_coop": lambda p: _gym(COOP, plant=p),
    "gym_single_cont_auto": lambda p: ContinuousFDI(_gym(SINGLE, plant=p), probe="auto", observe=True),
    "gym_single_cont_policy_filterpy": lambda p: ContinuousFDI(
        _gym(SINGLE, plant=p), probe="policy", backend="filterpy"
    ),
    "gym_coop_cont_off": lambda p: ContinuousFDI(_gym(COOP, plant=p)),
    "gym_coop_coop": lambda p: CooperativeFDI(_gym(COOP, plant=p), observe=True),
    "gym_cont_of_coop": lambda p: ContinuousFDI(CooperativeFDI(_gym(COOP, plant=p)), probe="auto", observe=True),
    "gym_coop_of_cont": lambda p: CooperativeFDI(ContinuousFDI(_gym(COOP, plant=p), probe="policy", observe=True)),
    "gym_team_task": lambda p: _gym(TEAM_ID, max_cycles=T, plant=p),
    "gym_single_task": lambda p: _gym(SINGLE_ID, max_cycles=T, plant=p),
    "gym_flat_team_task": lambda p: FlatInfo(_gym(TEAM_ID, max_cycles=T, plant=p)),
}


# ------------------------------------------------------------------------------------------
# Exact comparison, and what a copy can reach
# ------------------------------------------------------------------------------------------


_SKIP = (type, types.ModuleType, types.FunctionType, types.BuiltinFunctionType, types.MethodType, Enum)
_SKIP += (type(np.linalg.inv),)  # numpy's functions (filterpy keeps np.linalg.inv on each filter)
_SKIP += (str, bytes, int, float, complex, bool, type(None), np.dtype, np.generic)
_IMMUTABLE_CONTAINERS = (tuple, frozenset)  # may be shared; what they hold is followed


def _reachable(root) -> dict[int, object]:
    """The mutable objects reachable from ``root`` through references (classes, code and immutables left out)."""
    seen: dict[int, object] = {}
    followed: set[int] = set()
    stack = [root]
    while stack:
        obj = stack.pop()
        if id(obj) in followed or (obj is not root and isinstance(obj, _SKIP)):
            continue
        followed.add(id(obj))
        if not isinstance(obj, _IMMUTABLE_CONTAINERS):
            seen[id(obj)] = obj
        stack.extend(gc.get_referents(obj))
    return seen


def _check_independent(original, duplicate) -> None:
    a, b = _reachable(original), _reachable(duplicate)
    shared = [type(b[i]).__name__ for i in set(a) & set(b)]
    assert not shared, f"the copy shares mutable objects with the original: {shared}"
    sim = duplicate.unwrapped.sim
    if isinstance(sim, TeamSim):
        sims = [obj for obj in b.values() if isinstance(obj, TeamSim)]
        assert sims == [sim]  # every layer refers to the copy's own sim
    else:  # a view of a batch of one (the task envs): every view of a team is one of the copy's own batch
        views = [obj for obj in b.values() if isinstance(obj, TeamView)]
        assert views and all(v.batch is sim.batch for v in views)
    for cls in (ContinuousLayer, CooperativeLayer):
        layer = find_layer(duplicate, cls)
        if layer is not None and isinstance(getattr(layer, "sim", None), TeamView):
            assert layer.sim.batch is sim.batch


# ------------------------------------------------------------------------------------------
# The Kalman bank itself
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize("backend", ["numpy", "filterpy"])
def test_bank_copies_go_on_exactly(backend, how):
    robot = RobotParams()
    bank = KalmanBank(build_models(robot, 0.1, noise_preset("paper_layer1", robot), BankParams()), 3, backend)
    rng = np.random.default_rng(0)
    inputs = [(rng.normal(size=(3, 3)), rng.uniform(-10, 10, (3, 2))) for _ in range(30)]
    for y, u in inputs[:10]:
        bank.update(y, u)
    dup = copy.deepcopy(bank) if how == "deepcopy" else _pickled(bank)
    assert type(dup) is type(bank)
    if backend == "numpy":  # the state views are views of the copy's own column array, the tables read-only
        assert all(np.shares_memory(getattr(dup, v), dup._v) for v in ("_vx", "_vu", "_vy", "_uy_rows"))
        assert not np.shares_memory(dup._v, bank._v)
        assert not any(getattr(dup, t).flags.writeable for t in dup._TABLES)
    a = [dup.update(y, u).copy() for y, u in inputs[10:]]  # the copy first: it must not move the original
    b = [bank.update(y, u).copy() for y, u in inputs[10:]]
    assert identical(a, b) and identical(dup.x, bank.x) and identical(dup.steps, bank.steps)


# ------------------------------------------------------------------------------------------
# The scenario
# ------------------------------------------------------------------------------------------


class Scenario:
    """The steps of the module docstring for one env (PettingZoo or Gymnasium), fixed after its reset."""

    def __init__(self, env):
        self.parallel = hasattr(env, "possible_agents")
        sim = env.unwrapped.sim
        self.n = sim.n
        if self.parallel:
            self.width = env.action_space(env.possible_agents[0]).shape[0]
        else:
            self.width = env.action_space.shape[0] // self.n
        self.probe_policy = (layer := find_layer(env, ContinuousLayer)) is not None and layer.probe == "policy"

    def plan(self, env) -> list:
        """(teleport poses or None, action) per step, from the episode's layout (the same in every copy)."""
        sim = env.unwrapped.sim
        rng = np.random.default_rng(7)
        if self.n > 1:
            teleports = {
                2: meeting_poses(rng, (1, 2), 0.18, sim.arena, sim.robot, layout=sim.layout),
                24: meeting_poses(rng, (1, 0), 0.18, sim.arena, sim.robot, layout=sim.layout),
            }
        else:
            x, y, phi = sim.plant.pose[0]
            teleports = {12: {"robot_0": (float(x), float(y), float(np.degrees(phi)))}}
        steps = []
        for t in range(T):
            a = np.zeros((self.n, self.width), np.float32)
            if t < 22:
                a[0, :2] = 0.6  # robot_0 drives on its stuck wheel, then stops for the second meeting
            if self.n > 2 and 8 <= t < 22:
                a[2, :2] = rng.uniform(-1, 1, 2)  # robot_2 wanders between the meetings
            if self.width == 3:
                a[:, 2] = -1.0
                if self.probe_policy and t == 2:
                    a[0, 2] = 1.0  # robot_0 asks for the probe
            steps.append((teleports.get(t), a))
        return steps

    def act(self, env, step):
        poses, a = step
        if poses is not None:
            env.unwrapped.sim.teleport(poses)
        if self.parallel:
            return env.step({f"robot_{i}": a[i] for i in range(self.n)})
        return env.step(a.reshape(-1))

    def reset(self, env, seed=SEED):
        return env.reset(seed=seed, options={"faults": FAULTS[: self.n]} if seed is not None else None)

    def after(self, env) -> list:
        """A new episode drawn by the env's own generators, a few steps into it."""
        out = [env.reset()]
        rng = np.random.default_rng(1)
        for _ in range(AFTER):
            a = rng.uniform(-1, 1, (self.n, self.width)).astype(np.float32)
            out.append(self.act(env, (None, a)))
        return out


def _state(env) -> dict:
    cont, coop = find_layer(env, ContinuousLayer), find_layer(env, CooperativeLayer)
    return {
        "fault": env.unwrapped.sim.active_fault(0),
        "probe": None if cont is None else cont.detector.probe[0],
        "active": None if coop is None else len(coop.diagnoser.active_meetings),
        "done": None if coop is None else len(coop.diagnoser.meetings),
    }


def _pickled(env):
    return pickle.loads(pickle.dumps(env))


# ------------------------------------------------------------------------------------------
# Tests
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("name", list(STACKS))
def test_copies_continue_exactly(name, plant):
    original = STACKS[name](plant)
    scenario = Scenario(original)
    copies = {"before_reset": _pickled(original)}  # it gets the same reset as the original
    head = [scenario.reset(original)]
    copies["reset"] = copy.deepcopy(original)
    plan = scenario.plan(original)
    states = {}
    for t in range(K_DONE):
        head.append(scenario.act(original, plan[t]))
        states[t + 1] = _state(original)
        if t + 1 == K_MEETING:
            copies[K_MEETING] = _pickled(original)
    copies[K_DONE] = copy.deepcopy(original)

    # each copy runs to the end of the episode and into the next one before the original goes on
    traces = {}
    for k, dup in copies.items():
        _check_independent(original, dup)
        start = [scenario.reset(dup)] if k == "before_reset" else []
        traces[k] = start + [scenario.act(dup, s) for s in plan[{"before_reset": 0, "reset": 0}.get(k, k) :]]
        traces[k] += scenario.after(dup)
    tail = [scenario.act(original, s) for s in plan[K_DONE:]]
    end_state = _state(original)
    tail += scenario.after(original)

    full = head + tail
    assert identical(traces["before_reset"], full)
    assert identical(traces["reset"], full[1:])
    assert identical(traces[K_MEETING], full[1 + K_MEETING :])
    assert identical(traces[K_DONE], full[1 + K_DONE :])
    # the episode ended by truncation at step T (the gym classes without a TimeLimit never end)
    last = full[T]
    truncated = all(last[3].values()) if scenario.parallel else last[3]
    assert truncated == (not isinstance(original, (SingleRobotEnv, CoopRobotsEnv)))

    # the scenario did what the module docstring says, where the layers exist
    assert states[K_MEETING]["fault"] == "right_wheel_stuck"
    layer = find_layer(original, ContinuousLayer)
    if layer is not None and layer.probe != "off":
        assert states[K_MEETING]["probe"] == states[K_DONE]["probe"] == "running"
        assert end_state["probe"] != "running"  # the probe ended after every copy was made
    if find_layer(original, CooperativeLayer) is not None:
        assert states[K_MEETING]["active"] == 1 and states[K_MEETING]["done"] == 0
        assert states[K_DONE]["done"] == 1
        assert end_state["done"] >= 2  # the second meeting came after every copy was made


SUBPROCESS = r"""
import pickle, sys
with open(sys.argv[1], "rb") as f:
    cases = pickle.load(f)
out = []
for blob, plan in cases:
    env = pickle.loads(blob)
    trace = []
    for poses, action in plan:
        if poses is not None:
            env.unwrapped.sim.teleport(poses)
        if hasattr(env, "possible_agents"):
            trace.append(env.step({f"robot_{i}": a for i, a in enumerate(action)}))
        else:
            trace.append(env.step(action.reshape(-1)))
    trace.append(env.reset())
    out.append(trace)
with open(sys.argv[2], "wb") as f:
    pickle.dump(out, f)
"""


def _other(value: str | None, choices: tuple[str, ...]) -> str:
    """The first of ``choices`` that is not ``value``."""
    return next(c for c in choices if c != value)


def _child_env(other_blas: bool) -> dict[str, str]:
    """The caller's environment, with this tree first on PYTHONPATH; ``other_blas``: with another
    OpenBLAS core type and other thread counts than the caller's."""
    env = dict(os.environ)
    root = str(Path(coopfdi_env.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env.setdefault("SDL_VIDEODRIVER", "dummy")
    if other_blas:  # x86-64 kernels that any such CPU runs; elsewhere OpenBLAS ignores the name
        env["OPENBLAS_CORETYPE"] = _other(os.environ.get("OPENBLAS_CORETYPE"), ("Prescott", "Sandybridge"))
        for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            env[name] = _other(os.environ.get(name), ("1", "2"))
    return env


@pytest.mark.parametrize("other_blas", [False, True], ids=["same_env", "other_blas_kernel_and_threads"])
def test_unpickled_in_a_fresh_process(tmp_path, other_blas):
    """The full task stacks, pickled mid-episode here, go on exactly in another Python process:
    with the caller's environment, and with another BLAS kernel and thread counts (no number
    depends on them)."""
    cases, expected = [], []
    for name in ("pz_task", "gym_team_task", "pz_flat_task"):
        env = STACKS[name]("pymunk")
        scenario = Scenario(env)
        scenario.reset(env)
        plan = scenario.plan(env)
        for step in plan[:K_DONE]:
            scenario.act(env, step)
        cases.append((pickle.dumps(env), plan[K_DONE:]))
        expected.append([scenario.act(env, s) for s in plan[K_DONE:]] + [env.reset()])
    src, dst = tmp_path / "cases.pkl", tmp_path / "traces.pkl"
    src.write_bytes(pickle.dumps(cases))
    subprocess.run(
        [sys.executable, "-c", SUBPROCESS, str(src), str(dst)], check=True, env=_child_env(other_blas), timeout=300
    )
    got = pickle.loads(dst.read_bytes())
    assert len(got) == len(expected)
    for a, b in zip(got, expected):
        assert identical(a, b)


@pytest.mark.parametrize("name", ["pz_task", "gym_team_task"])
def test_a_fresh_env_copies_its_generator(name):
    """Copied before any reset, the copy's reset(seed=None) draws the original's episode."""
    env = STACKS[name]("pymunk")
    dup, dup2 = _pickled(env), copy.deepcopy(env)
    out = [e.reset() for e in (env, dup, dup2)]
    assert identical(out[0], out[1]) and identical(out[0], out[2])
