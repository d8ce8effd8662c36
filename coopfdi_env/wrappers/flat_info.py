"""``FlatInfo``: every agent's info as fixed-shape numeric arrays (for TorchRL, BenchMARL, array loggers).

Description
===========
The coopfdi infos are nested dicts holding strings and ``None`` (``info[agent]["fdi"]["continuous"]
["isolated"]`` is a fault name or ``None``, for instance). Libraries that turn infos into tensors
cannot take them: TorchRL's ``PettingZooWrapper`` builds its info specs with ``torch.as_tensor``
and fails at construction. ``FlatInfo(env)``, the outermost wrapper, replaces each agent's info
by a flat dict of numpy arrays: the same keys, shapes and dtypes at every reset and step, decided
at construction from the FDI layers in the stack. Names become integer codes (tables below),
``None`` values become code 0, or 0.0 beside a bool ``<key>_valid`` that is False (no NaN, no
inf anywhere: loggers that average every info key, as BenchMARL does, get finite means). Every
call returns fresh arrays.

Observations, actions, rewards, terminations and truncations pass through unchanged.

Info
====
``info[agent]`` (PettingZoo) holds these keys; rows 1-4 (the ground truth) only with
``FlatInfo(env, truth=True)``, rows 5-9b only when ``ContinuousFDI`` is in the stack, rows 10-17 only when ``CooperativeFDI`` is, rows 18-19 only on the option layer
(``ParallelTeamOptions``, ``coopfdi_env/TeamOptions-v1``, which runs the task env with both layers).
Each ``<key>_valid`` (rows 2v, 3v, 12v, 13v, 16v, 17v; bool, shape ()) is True where ``<key>`` has
a value and False where the nested info has ``None``; ``<key>`` is then 0.0:

| # | key | shape | dtype | meaning | unit | bounds |
|---|---|---|---|---|---|---|
| 1 | ``truth_fault`` | () | int64 | the robot's scheduled fault, ``FAULT_CODES`` (0: none) | - | 0..11 |
| 2 | ``truth_onset_s`` | () | float64 | its onset time (0.0 and ``truth_onset_s_valid`` False: no fault) | s | >= 0 |
| 2v | ``truth_onset_s_valid`` | () | bool | row 2 has a value (the robot has a fault) | - | |
| 3 | ``truth_magnitude`` | () | float64 | its magnitude (0.0 and ``truth_magnitude_valid`` False: no fault, or a fault without one) | see ``coopfdi_env.sim.faults`` | |
| 3v | ``truth_magnitude_valid`` | () | bool | row 3 has a value | - | |
| 4 | ``truth_in_collision`` | () | bool | the robot touches a wall, a pillar or a robot | - | |
| 5 | ``continuous_probabilities`` | (8,) | float64 | layer 1: P(H0) .. P(H7) | - | [0, 1] |
| 6 | ``continuous_detected`` | () | bool | layer 1: a fault is detected | - | |
| 7 | ``continuous_isolated`` | () | int64 | layer 1: the isolated fault, ``FAULT_CODES`` (0: none) | - | 0..7 |
| 8 | ``continuous_probe`` | () | int64 | layer 1: the probe state, ``PROBE_CODES`` | - | 0..3 |
| 9 | ``continuous_virtual_bumper`` | () | bool | layer 1: the last probe found a collision | - | |
| 9a | ``continuous_rate_dropped`` | () | bool | layer 1: its rate channel dropped (the compass found faulty by layer 2) | - | |
| 9b | ``continuous_withdrawn``, ``continuous_withdrawn_reason`` | () | int64 | layer 1: the isolation withdrawn then, ``FAULT_CODES`` (0: none); why, ``WITHDRAW_CODES`` (0: none, 1: compass_faulty) | - | 0..7, 0..1 |
| 10 | ``cooperative_sonar_status`` | () | int64 | layer 2: the sonar's status, ``STATUS_CODES`` | - | 0..3 |
| 11 | ``cooperative_sonar_kind`` | () | int64 | layer 2: its fault kind, ``KIND_CODES`` (0: none) | - | 0..2 |
| 12 | ``cooperative_sonar_magnitude`` | () | float64 | layer 2: its identified offset (0.0 and row 12v False: none) | m | |
| 12v | ``cooperative_sonar_magnitude_valid`` | () | bool | row 12 has a value | - | |
| 13 | ``cooperative_sonar_magnitude_max`` | () | float64 | layer 2: an upper bound on its offset while the kind is unknown (0.0 and row 13v False: none) | m | |
| 13v | ``cooperative_sonar_magnitude_max_valid`` | () | bool | row 13 has a value | - | |
| 14 | ``cooperative_compass_status`` | () | int64 | as row 10, for the compass | - | 0..3 |
| 15 | ``cooperative_compass_kind`` | () | int64 | as row 11 | - | 0..2 |
| 16 | ``cooperative_compass_magnitude`` | () | float64 | as row 12 | deg | |
| 16v | ``cooperative_compass_magnitude_valid`` | () | bool | as row 12v | - | |
| 17 | ``cooperative_compass_magnitude_max`` | () | float64 | as row 13 | deg | |
| 17v | ``cooperative_compass_magnitude_max_valid`` | () | bool | as row 13v | - | |
| 18 | ``action_mask`` | (n_options,) | int8 | the options the robot may choose now (1: may), ``env.action_masks()`` (``coopfdi_env.task.options``) | - | 0..1 |
| 19 | ``options_steps`` | () | int64 | control steps the last decision ran (``info[agent]["options"]["steps"]``: ``decision_steps``, fewer at the episode's end; 0 after a reset, no decision yet) | - | >= 0 |

The meaning of each entry is that of the nested info it comes from: ``info[agent]["truth"]``
(``coopfdi_env.sim.envs``), ``info[agent]["fdi"]["continuous"]`` (``ContinuousFDI``) and
``info[agent]["fdi"]["cooperative"]`` (``CooperativeFDI``). The gym version (on
``CoopRobots-v0``, ``SingleRobot-v0`` and their stacks) gives the same keys at the top of the
info dict, each with a leading robot axis: ``info["truth_fault"]`` has shape (n_robots,),
``info["continuous_probabilities"]`` (n_robots, 8), robots in the order ``robot_0``, ``robot_1``, ...
On ``coopfdi_env/TeamOptions-v1``, ``info["action_mask"]`` is (n_robots, n_options): row i is
robot i's mask, ``env.action_masks()`` (sb3-contrib's flat layout) reshaped. With no NaN, Gymnasium's
``check_env`` (which compares the infos of two identical steps with ``np.allclose``) passes on
every stack, a healthy robot's or a missing layer-2 magnitude included.

**Ground truth is left out by default.** TorchRL and BenchMARL put every info entry into the
observation spec (under ``("robot", "info")``), one transform away from a policy's input; a
detector or a policy must not read the faults. Evaluation code reads them where they are: the
un-flattened stack's ``info[agent]["truth"]``, the task's ``env.records``, or ``FlatInfo(env,
truth=True)``, which adds rows 1-4 (for a logger that is not a policy's input).

Anything else in the infos is dropped:

* the task's ``info[agent]["task"]``: its terms sum to the reward, which the consumers carry
  already, and its ``episode_seed`` (up to 2**62) would not survive the float32 that TorchRL stores
  infos in. Read the task's per-term ledger from ``env.records`` on the un-flattened stack;
* the option layer's ``info[agent]["options"]["option"]``: the option the robot was given, which
  is the action the consumers carry already (and the ``option`` one-hot of its observation).

Code tables
===========
Module constants, exported by ``coopfdi_env.wrappers``; each maps a name to its code, and, in
code order, ``list(FAULT_CODES)[code]`` gives the name back.

``FAULT_CODES`` (``truth_fault``, ``continuous_isolated``; from ``coopfdi_env.sim.faults.FAULTS``):

| code | fault |
|---|---|
| 0 | None |
| 1 | right_wheel_slip |
| 2 | left_wheel_slip |
| 3 | right_wheel_stuck |
| 4 | left_wheel_stuck |
| 5 | both_wheels_stuck |
| 6 | right_encoder_zero |
| 7 | left_encoder_zero |
| 8 | sonar_offset |
| 9 | sonar_stuck |
| 10 | compass_offset |
| 11 | compass_stuck |

Codes 1-7 are also the layer-1 hypotheses H1-H7, so ``continuous_isolated == truth_fault``
exactly when layer 1 isolated the robot's own (actuator) fault.

``PROBE_CODES`` (``continuous_probe``; from ``coopfdi_env.fdi.PROBE_STATES``):

| code | probe state |
|---|---|
| 0 | idle |
| 1 | running |
| 2 | collision |
| 3 | confirmed |

``STATUS_CODES`` (``cooperative_*_status``; from ``coopfdi_env.fdi.STATUSES``):

| code | status |
|---|---|
| 0 | unknown |
| 1 | ok |
| 2 | suspect |
| 3 | faulty |

``KIND_CODES`` (``cooperative_*_kind``; from ``coopfdi_env.fdi.KINDS``):

| code | kind |
|---|---|
| 0 | None |
| 1 | offset |
| 2 | stuck |

Use with TorchRL
================
::

    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    env = PettingZooWrapper(env=FlatInfo(CooperativeFDI(ContinuousFDI(coopfdi_env.parallel_env()))))
    td = env.rollout(50)
    td["next", "robot", "info", "continuous_isolated"]  # (50, 3); no truth_* key by default

The robots form one group, ``"robot"`` (TorchRL's default grouping by name; they share their
spaces). TorchRL stores every info entry as float32 (its info specs have the default dtype): the
codes and flags stay exact, the probabilities are rounded to float32. On the option layer
(``PettingZooWrapper(env=FlatInfo(make_options_parallel_env()))``, ``Discrete(7)`` per robot,
TorchRL's default categorical actions) TorchRL takes ``action_mask`` out of the infos into
``td["robot", "action_mask"]`` (bool, all True for a robot that is done) and masks its action
spec with it, so that its random actions keep to the masks.

The gym version goes through ``GymWrapper``, which reads no info until asked::

    from torchrl.envs.libs.gym import GymWrapper
    env = GymWrapper(FlatInfo(gymnasium.make("coopfdi_env/TeamDiagnosis-v0"))).auto_register_info_dict()
    env.rollout(50)["next", "continuous_isolated"]  # (50, 3), int64

There the flat keys sit at the tensordict's root with their robot axis and keep their numpy
dtypes (int64, bool, float64; int8 for ``action_mask``). On ``coopfdi_env/TeamOptions-v1`` build
it with ``categorical_action_encoding=True`` (one option index per robot, shape (3,), as the
PettingZoo wrapper gives; the default is one-hot, (3, 7)); ``GymWrapper`` does not mask its action
spec by itself: cast ``action_mask`` to bool and append ``ActionMask()``
(``TransformedEnv(env, Compose(DTypeCastTransform(torch.int8, torch.bool, in_keys=["action_mask"]),
ActionMask()))``). Without ``FlatInfo``, ``auto_register_info_dict()`` fails on the nested infos.

Arguments
=========
| argument | meaning |
|---|---|
| ``truth`` | keep the ground truth (rows 1-4) in the flat infos; default False (see above) |
| ``env`` | a coopfdi env or wrapper stack: ``parallel_env()``, the FDI wrappers, the task env, the option layer (``make_options_parallel_env()``, ``coopfdi_env/TeamOptions-v1``), or a ``coopfdi_env/*`` gym env; ``FlatInfo`` must be the outermost FDI-aware wrapper (the FDI and task wrappers read the nested infos). On the option layer (a view of a batch of one team) the flat infos are those of the batch's arrays (``InfoFlattener.arrays``), the same keys and values |

Version history
===============
* v0: initial release.
* v1: validity masks instead of NaN (``<key>_valid`` beside each number that can be missing,
  which is 0.0 then); the option layer (rows 18-19, ``ParallelTeamOptions`` and ``coopfdi_env/TeamOptions-v1``);
  the ground truth (rows 1-4) only with ``truth=True``.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from coopfdi_env.fdi.continuous import PROBE_STATES, WITHDRAW_REASONS
from coopfdi_env.fdi.ledger import KINDS, SENSORS, STATUSES
from coopfdi_env.fdi.models import N_HYPOTHESES
from coopfdi_env.sim.faults import FAULTS

from .base import _sim_of, find_layer
from .continuous import ContinuousLayer
from .cooperative import CooperativeLayer

__all__ = [
    "FAULT_CODES",
    "PROBE_CODES",
    "STATUS_CODES",
    "KIND_CODES",
    "WITHDRAW_CODES",
    "InfoFlattener",
    "FlatInfo",
    "ParallelFlatInfo",
    "GymFlatInfo",
]

FAULT_CODES: dict[str | None, int] = {name: code for code, name in enumerate((None, *FAULTS))}
PROBE_CODES: dict[str, int] = {name: code for code, name in enumerate(PROBE_STATES)}
STATUS_CODES: dict[str, int] = {name: code for code, name in enumerate(STATUSES)}
KIND_CODES: dict[str | None, int] = {name: code for code, name in enumerate((None, *KINDS))}
WITHDRAW_CODES: dict[str | None, int] = {name: code for code, name in enumerate((None, *WITHDRAW_REASONS))}

_INT, _FLOAT, _BOOL, _MASK = np.dtype(np.int64), np.dtype(np.float64), np.dtype(bool), np.dtype(np.int8)


def _put_number(out: dict, key: str, value: float | None) -> None:
    """``out[key]``: the value, 0.0 when missing; ``out[key + "_valid"]``: whether it is present."""
    out[key] = np.array(0.0 if value is None else float(value), _FLOAT)
    out[f"{key}_valid"] = np.array(value is not None, _BOOL)


class InfoFlattener:
    """One agent's nested info -> the flat arrays of the module docstring (the plain class both wrappers use).

    ``fields`` maps each key to its (shape, dtype), in output order. ``n_options`` (the option
    layer's): the width of ``action_mask``; None: no option layer, no ``action_mask`` nor
    ``options_steps``. ``truth``: the ground-truth keys (rows 1-4) too.
    """

    def __init__(self, continuous: bool, cooperative: bool, n_options: int | None = None, truth: bool = False):
        if not isinstance(truth, bool):
            raise TypeError(f"truth: expected a bool, got {truth!r}")
        self.continuous, self.cooperative, self.truth = bool(continuous), bool(cooperative), truth
        self.n_options = None if n_options is None else int(n_options)
        fields = {}
        if truth:
            fields.update(
                truth_fault=((), _INT),
                truth_onset_s=((), _FLOAT),
                truth_onset_s_valid=((), _BOOL),
                truth_magnitude=((), _FLOAT),
                truth_magnitude_valid=((), _BOOL),
                truth_in_collision=((), _BOOL),
            )
        if self.continuous:
            fields.update(
                continuous_probabilities=((N_HYPOTHESES,), _FLOAT),
                continuous_detected=((), _BOOL),
                continuous_isolated=((), _INT),
                continuous_probe=((), _INT),
                continuous_virtual_bumper=((), _BOOL),
                continuous_rate_dropped=((), _BOOL),
                continuous_withdrawn=((), _INT),
                continuous_withdrawn_reason=((), _INT),
            )
        if self.cooperative:
            for sensor in SENSORS:
                fields[f"cooperative_{sensor}_status"] = ((), _INT)
                fields[f"cooperative_{sensor}_kind"] = ((), _INT)
                for key in (f"cooperative_{sensor}_magnitude", f"cooperative_{sensor}_magnitude_max"):
                    fields[key] = ((), _FLOAT)
                    fields[f"{key}_valid"] = ((), _BOOL)
        if self.n_options is not None:
            fields["action_mask"] = ((self.n_options,), _MASK)
            fields["options_steps"] = ((), _INT)
        self.fields: dict[str, tuple[tuple[int, ...], np.dtype]] = fields

    def __call__(self, info: dict) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        if self.truth:
            truth = info["truth"]
            out["truth_fault"] = np.array(FAULT_CODES[truth["fault"]], _INT)
            _put_number(out, "truth_onset_s", truth["onset_s"])
            _put_number(out, "truth_magnitude", truth["magnitude"])
            out["truth_in_collision"] = np.array(truth["in_collision"], _BOOL)
        if self.continuous:
            rep = info["fdi"]["continuous"]
            out["continuous_probabilities"] = np.array(rep["probabilities"], _FLOAT)
            out["continuous_detected"] = np.array(rep["detected"], _BOOL)
            out["continuous_isolated"] = np.array(FAULT_CODES[rep["isolated"]], _INT)
            out["continuous_probe"] = np.array(PROBE_CODES[rep["probe"]], _INT)
            out["continuous_virtual_bumper"] = np.array(rep["virtual_bumper"], _BOOL)
            out["continuous_rate_dropped"] = np.array(rep["rate_channel"] == "dropped", _BOOL)
            out["continuous_withdrawn"] = np.array(FAULT_CODES[rep["withdrawn"]], _INT)
            out["continuous_withdrawn_reason"] = np.array(WITHDRAW_CODES[rep["withdrawn_reason"]], _INT)
        if self.cooperative:
            rep = info["fdi"]["cooperative"]
            for sensor in SENSORS:
                r = rep[sensor]
                out[f"cooperative_{sensor}_status"] = np.array(STATUS_CODES[r["status"]], _INT)
                out[f"cooperative_{sensor}_kind"] = np.array(KIND_CODES[r["kind"]], _INT)
                _put_number(out, f"cooperative_{sensor}_magnitude", r["magnitude"])
                _put_number(out, f"cooperative_{sensor}_magnitude_max", r["magnitude_max"])
        if self.n_options is not None:
            mask = np.array(info["action_mask"], _MASK)
            if mask.shape != (self.n_options,):
                raise ValueError(f"FlatInfo: info['action_mask'] has shape {mask.shape}, expected ({self.n_options},)")
            out["action_mask"] = mask
            out["options_steps"] = np.array(info["options"]["steps"] if "options" in info else 0, _INT)
        return out

    def arrays(self, infos: dict) -> dict[str, np.ndarray]:
        """The same keys for a whole batch at once, from the batched env's array infos (the table of
        ``coopfdi_env.wrappers.batched``; on the option layer also ``action_mask`` (E, n, n_options)
        and ``options_steps`` (E,)): each key's array has the leading axes (E, n) before its shape
        above, and equals :meth:`__call__` of team k's robot i's nested info at [k, i]."""
        out: dict[str, np.ndarray] = {}
        if self.truth:
            code = infos["fault"]
            faulty = code >= 0
            out["truth_fault"] = (code + 1).astype(_INT)  # FAULT_CODES: FAULTS[c] is code c + 1
            _put_numbers(out, "truth_onset_s", infos["onset_s"], faulty)
            magnitude = infos["magnitude"]
            _put_numbers(out, "truth_magnitude", magnitude, faulty & ~np.isnan(magnitude))
            out["truth_in_collision"] = infos["in_collision"].astype(_BOOL)
        if self.continuous:
            out["continuous_probabilities"] = infos["probabilities"].astype(_FLOAT)
            out["continuous_detected"] = infos["detected"].astype(_BOOL)
            out["continuous_isolated"] = infos["isolated"].astype(_INT)  # hypothesis j is FAULT_CODES' code j
            out["continuous_probe"] = infos["probe"].astype(_INT)  # PROBE_CODES is PROBE_STATES' order
            out["continuous_virtual_bumper"] = infos["virtual_bumper"].astype(_BOOL)
            out["continuous_rate_dropped"] = infos["rate_dropped"].astype(_BOOL)
            out["continuous_withdrawn"] = infos["withdrawn"].astype(_INT)
            out["continuous_withdrawn_reason"] = (infos["withdrawn_reason"] + 1).astype(_INT)  # -1: none, code 0
        if self.cooperative:
            for s, sensor in enumerate(SENSORS):
                out[f"cooperative_{sensor}_status"] = infos["status"][..., s].astype(_INT)
                out[f"cooperative_{sensor}_kind"] = (infos["kind"][..., s] + 1).astype(_INT)  # -1: none, code 0
                for key, entry in (("magnitude", "sensor_magnitude"), ("magnitude_max", "sensor_magnitude_max")):
                    value = infos[entry][..., s]
                    _put_numbers(out, f"cooperative_{sensor}_{key}", value, ~np.isnan(value))
        if self.n_options is not None:
            mask = infos["action_mask"]
            if mask.shape[2:] != (self.n_options,):
                raise ValueError(f"FlatInfo: action_mask has shape {mask.shape}, expected (E, n, {self.n_options})")
            out["action_mask"] = mask.astype(_MASK)
            steps = infos["options_steps"]
            out["options_steps"] = np.repeat(steps[:, None], mask.shape[1], axis=1).astype(_INT)
        return out


def _put_numbers(out: dict, key: str, values: np.ndarray, valid: np.ndarray) -> None:
    """:func:`_put_number` on arrays: ``values`` where ``valid``, 0.0 elsewhere."""
    out[key] = np.where(valid, values, 0.0).astype(_FLOAT)
    out[f"{key}_valid"] = valid.astype(_BOOL)


def _chain(env):
    """The envs of ``env``'s wrapper stack, outermost first (through each wrapper's ``env``)."""
    e = env
    while e is not None:
        yield e
        inner = e.__dict__.get("env") if hasattr(e, "__dict__") else None
        e = None if inner is e else inner


def _option_layer_of(env):
    """The view of a batch of one in ``env``'s stack (the task's ``ParallelTaskEnv``, ``GymTaskEnv``, the option
    layer's ``ParallelTeamOptions``, ``GymTeamOptions``), or None.

    Such a view is not a wrapper (it runs a batch of one team), so the stack walk stops at it. It names the FDI layers that run as
    ``flat_layers`` (layer 1, layer 2: bools) and gives the batch's array infos of its last reset or
    step as ``batch_infos``, which ``InfoFlattener.arrays`` encodes (duck-typed: the wrappers cannot
    import the task package).
    """
    return next((e for e in _chain(env) if getattr(type(e), "flat_layers", None) is not None), None)


def _n_options(options) -> int | None:
    """The option layer's number of options; None for a view whose actions are not options (the task's)."""
    space = options.action_space(options.possible_agents[0]) if hasattr(options, "possible_agents") else None
    if space is None:
        space = options.action_space
    if isinstance(space, gymnasium.spaces.Discrete):
        return int(space.n)
    if isinstance(space, gymnasium.spaces.MultiDiscrete):
        return int(space.nvec.reshape(-1)[0])
    return None


def _flattener_for(env, truth: bool) -> InfoFlattener:
    options = _option_layer_of(env)
    if options is None:
        _sim_of(env)  # a coopfdi env (TypeError otherwise)
    # refuse a second FlatInfo: the infos inside are flat already
    if any(isinstance(e, (ParallelFlatInfo, GymFlatInfo)) for e in _chain(env)):
        raise ValueError("FlatInfo: this env is already wrapped in FlatInfo; wrap it once, outermost")
    if options is None:
        continuous, cooperative = (
            find_layer(env, ContinuousLayer) is not None,
            find_layer(env, CooperativeLayer) is not None,
        )
    else:
        continuous, cooperative = options.flat_layers
    return InfoFlattener(
        continuous=continuous,
        cooperative=cooperative,
        n_options=None if options is None else _n_options(options),
        truth=truth,
    )


class ParallelFlatInfo(BaseParallelWrapper):
    """FlatInfo on a PettingZoo parallel coopfdi env (a ``BaseParallelWrapper``); see the module docstring."""

    def __init__(self, env, truth: bool = False):
        flatten = _flattener_for(env, truth)
        super().__init__(env)
        self.flatten = flatten
        self.metadata = env.metadata
        self._options = _option_layer_of(env)

    def _flat(self, infos: dict) -> dict:
        if self._options is None:
            return {agent: self.flatten(info) for agent, info in infos.items()}
        arrays = self.flatten.arrays(self._options.batch_infos)  # the batch of one's: team 0
        rows = {a: i for i, a in enumerate(self._options.possible_agents)}
        return {agent: {key: v[0, rows[agent], ...].copy() for key, v in arrays.items()} for agent in infos}

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        return obs, self._flat(infos)

    def step(self, actions: dict):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        return obs, rewards, terms, truncs, self._flat(infos)


class GymFlatInfo(gymnasium.Wrapper, gymnasium.utils.RecordConstructorArgs):
    """FlatInfo on a coopfdi gym env (a ``gymnasium.Wrapper``): keys with a leading robot axis; see the module docstring."""

    def __init__(self, env: gymnasium.Env, truth: bool = False):
        gymnasium.utils.RecordConstructorArgs.__init__(self, truth=truth)
        flatten = _flattener_for(env, truth)
        gymnasium.Wrapper.__init__(self, env)
        self.flatten = flatten
        self._options = _option_layer_of(env)
        self._agents = _sim_of(env).agents if self._options is None else None

    def _flat(self, info: dict) -> dict:
        if self._options is not None:  # the batch of one's arrays: team 0
            return {key: v[0].copy() for key, v in self.flatten.arrays(self._options.batch_infos).items()}
        rows = [self.flatten(info[a]) for a in self._agents]
        return {key: np.stack([row[key] for row in rows]) for key in self.flatten.fields}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, self._flat(info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._flat(info)


def FlatInfo(env, truth: bool = False):
    """Wrap ``env`` so that its infos are flat numeric arrays (see the module docstring for the manual);
    ``truth=True`` keeps the ground truth in them too (rows 1-4; left out by default).

    Returns a :class:`ParallelFlatInfo` for a PettingZoo parallel env and a :class:`GymFlatInfo`
    for a gym env, as ``ContinuousFDI`` and ``CooperativeFDI`` do.
    """
    cls = ParallelFlatInfo if hasattr(env, "possible_agents") else GymFlatInfo
    return cls(env, truth=truth)
