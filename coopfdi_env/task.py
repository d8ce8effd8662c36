"""The active-diagnosis task: both FDI layers, faults drawn per episode, and a reward from ground truth.

Description
===========
Three robots (``robot_0`` .. ``robot_2``) share the walled arena of the core env. Each episode
draws faults for them (actuator faults, sensor faults, healthy robots; see *Starting state*);
collisions arise by themselves from the walls, the pillars and the robots. Each robot runs layer 1
of the paper (``ContinuousFDI``, ``probe="policy"``: the robot decides when to run the
wheel-reversal probe of the virtual bumper) and the team runs layer 2 (``CooperativeFDI``: sonars
and compasses are cross-checked when two robots meet, face to face). The policy drives the wheels
and asks for probes; the FDI layers diagnose. A good policy probes when a slip or stuck alarm is
real and not when it is a collision it can resolve, keeps moving so that layer 1 sees the wheels
work, and brings robots together, pair after pair, so that layer 2 can isolate a faulty sensor.

The FDI layers never see ground truth. This wrapper, the outermost, reads ``info[agent]["truth"]``
and the layers' reports (``info[agent]["fdi"]``) and turns them into rewards; it also keeps the
per-episode ledger that ``coopfdi evaluate`` scores (:class:`RobotRecord`).

Wrapper stack (PettingZoo): ``TaskReward(ContinuousFDI(CooperativeFDI(parallel_env(max_cycles=300),
observe=True), probe="policy", observe=True))``; the gym ids stack the same layers on
``CoopRobots-v0`` (centralised) or, without layer 2, on ``SingleRobot-v0``.

Action space
============
Per robot ``Box(-1, 1, (3,), float32)``:

| index | meaning | unit | bounds |
|---|---|---|---|
| 0 | right wheel speed command | x max wheel speed (10 rad/s) | [-1, 1] |
| 1 | left wheel speed command | x max wheel speed | [-1, 1] |
| 2 | probe request: > 0 asks for the wheel-reversal probe (ignored while one runs, or after isolation) | - | [-1, 1] |

While a robot's probe runs (1.5 s), its probed wheel(s) ignore indices 0-1: layer 1 holds them
at the opposite of their last command before the probe (see
:meth:`~coopfdi_env.fdi.continuous.ContinuousDetector.command_override`), so that no policy can
undo the test.

``coopfdi_env/TeamDiagnosis-v0`` takes the three robots' triples concatenated, ``(9,)``;
``coopfdi_env/SingleDiagnosis-v0`` one triple.

Observation space
=================
Per robot ``Box(low, high, (41,), float32)`` (team settings), the robot's own view:

| index | meaning | unit | bounds |
|---|---|---|---|
| 0-8 | the core env's readings: encoders, turn rate, compass, sonar, peers in view and bearings | see ``coopfdi_env.envs`` | |
| 9-16 | layer 2: sonar status one-hot, compass status one-hot (unknown, ok, suspect, faulty) | - | [0, 1] |
| 17-22 | layer 2: per peer, in view (0/1), bearing (deg), sonar distance to it (m; range if not ahead) | | see ``CooperativeFDI`` |
| 23-30 | layer 1: P(H0) .. P(H7) | - | [0, 1] |
| 31-34 | layer 1: probe state one-hot (idle, running, collision, confirmed) | - | [0, 1] |
| 35 | episode progress, step / max_cycles | - | [0, 1] |
| 36 | in a layer-2 meeting now (0/1) | - | [0, 1] |
| 37, 38 | per peer (cyclic order): steps since the last completed meeting with it / ``memory_steps``, 1 if never or long ago | - | [0, 1] |
| 39, 40 | per peer: 1 if it was this robot's last meeting partner, else 0 | - | [0, 1] |

Entries 36-40 are what a robot knows of its own meetings (no ground truth): a memoryless policy
needs them to take turns with its peers (the scripted policy's memory is exactly "whom did I
meet last"). ``SingleDiagnosis-v0`` (one robot, no layer 2): 5 core
readings, the 12 layer-1 entries, progress: 18 entries.

Rewards
=======
Per robot and step, the sum of these terms (defaults of :class:`RewardParams`); the terms of the
step are in ``info[agent]["task"]["terms"]``:

| term | when | default |
|---|---|---|
| ``correct_isolation`` | layer 1 isolates the robot's active actuator fault (a slip or stuck confirmed by the probe, or a dead encoder) | +5 |
| ``wrong_isolation`` | layer 1 isolates a fault the robot does not have, or before its fault began (mostly a collision taken for a slip or stuck) | -5 |
| ``dismissal`` | a probe ends ``"collision"`` (virtual bumper) and the robot has no slip or stuck wheel | +0.5 |
| ``wrong_dismissal`` | a probe ends ``"collision"`` although a slip or stuck wheel is active | -1 |
| ``correct_sensor`` | layer 2 marks the truly faulty sensor ``faulty`` (team term; reverted if the status is withdrawn) | +5 |
| ``correct_kind`` | ... and names its kind (offset or stuck) right (team term, reverted likewise) | +1 |
| ``wrong_sensor`` | layer 2 marks a healthy sensor ``faulty`` (team term, reverted likewise) | -5 |
| ``undiagnosed`` | per step while the robot's active fault is not correctly diagnosed (a sensor fault: a team term; a layer-1 isolation made before the onset does not count) | -0.02 |
| ``collision`` | the robot's first step of a contact (with a wall, a pillar or a robot) | -0.5 |
| ``contact`` | per step in contact | -0.02 |
| ``probe`` | per probe started | -0.2 |
| ``meeting`` | per completed meeting with a peer other than the previous one (shaping; 0 by default) | 0 |
| ``repeat_meeting`` | per completed meeting with the previous partner again: two robots alone never isolate a sensor (shaping) | 0 |

A *team term* goes to every robot of the team in full: layer 2 isolates a sensor through the
meetings of two or three robots, and each of them did its part. Layer-1 isolations latch, so
those terms come once; layer-2 statuses can change, so their terms are potential-based (a
status withdrawn takes its reward or penalty back) and the episode's sum reflects the final
diagnosis. Deliberate crashes do not pay: a collision (-0.5) plus a probe (-0.2) cost more than
a dismissal earns (+0.5).

Starting state
==============
The core env's random layout and poses. Faults (:class:`TaskFaults`): each robot is healthy with
``p_healthy`` (0.3), else has one actuator fault (``p_actuator`` 0.4, uniform among the seven),
else one sensor fault (uniform among the four), onset uniform in ``onset_range_s`` (1-10 s; capped
at the episode's length),
magnitudes as the core env draws them. Layer 2 assumes at most one faulty sensor of each type in
the team: a sensor fault whose type is taken is redrawn among the other type's, or becomes an
actuator fault when both are taken. The faults are drawn from a generator derived from the reset
seed alone, and handed to the core env as ``options["faults"]``; ``reset(options={"faults": [...]})``
overrides them as in the core env.

Episode end
===========
No termination; truncation after ``max_cycles`` steps (300 = 30 s), all robots together.

Info
====
The inner layers' ``truth`` and ``fdi`` keys, plus ``info[agent]["task"] = {"terms": {name:
float}, "episode_seed": int}`` (the seed the episode was built from: the reset seed, or, after
``reset(seed=None)``, one drawn from the wrapper's generator, itself seeded by the last reset
seed, in ``[DRAWN_SEED_LOW, 2**62)`` = ``[2**32, 2**62)``). Evaluation seeds lie below
``DRAWN_SEED_LOW`` and training seeds at or above it, so they never meet.

Arguments
=========
:func:`make_task_parallel_env` (and the gym ids) take ``max_cycles`` (300), ``rewards``
(:class:`RewardParams`), ``faults`` (:class:`TaskFaults`), ``memory_steps`` (300),
``sample_count`` (layer 2, ``"eq14"``), ``render_mode``, and the core env's ``plant``, ``noise``,
``robot``, ``arena``, ``dt_s``, ``physics_substeps``.

Version history
===============
* v0: initial release. Amended before any release (2026-12-13): a layer-1 isolation made before the
  robot's fault began no longer counts as its diagnosis, so the ``undiagnosed`` term goes on after the
  onset (it had stopped when the latched isolation happened to name the fault).
"""

from __future__ import annotations

import copy
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

from ._checks import real
from .core import TeamSim
from .envs import CoopRobotsEnv, SingleRobotEnv, parallel_env
from .faults import ACTUATOR_FAULTS, FAULTS, SENSOR_FAULTS, FaultDistribution, sample_faults
from .fdi.cooperative import CooperativeDiagnoser
from .wrappers.base import find_layer
from .wrappers.continuous import ContinuousFDI
from .wrappers.cooperative import CooperativeFDI, CooperativeLayer

__all__ = [
    "RewardParams",
    "TaskFaults",
    "RobotRecord",
    "TaskScorer",
    "TaskReward",
    "GymTaskReward",
    "make_task_parallel_env",
    "make_task_gym_env",
    "register_task_envs",
    "FAULT_CLASSES",
    "LAYER1_CLASSES",
    "obs_layout",
    "fault_class",
    "TEAM_ID",
    "SINGLE_ID",
    "MAX_CYCLES",
    "DRAWN_SEED_LOW",
    "run_episode",
    "summarise",
]

TEAM_ID = "coopfdi_env/TeamDiagnosis-v0"
SINGLE_ID = "coopfdi_env/SingleDiagnosis-v0"
MAX_CYCLES = 300  # 30 s at dt = 0.1 s
# Seeds below this are for evaluation; episodes the wrapper seeds itself (reset(seed=None)) draw
# theirs from [DRAWN_SEED_LOW, 2**62), and training seeds its envs there too: the ranges are disjoint.
DRAWN_SEED_LOW = 2**32
SLIP_STUCK = ACTUATOR_FAULTS[:5]  # what the probe tests (H1..H5)
_FAULT_SEED_KEY = 0x7A5C  # the task's fault generator: default_rng([episode_seed, this])
_COLLISION_WINDOW_S = 3.0  # an isolation this soon after a contact counts as a misdiagnosed collision

# Fault classes for the evaluation table.
FAULT_CLASSES = ("healthy", "wheel_slip", "wheel_stuck", "encoder_zero", "sonar", "compass")
LAYER1_CLASSES = ("wheel_slip", "wheel_stuck", "encoder_zero")  # the classes layer 1 isolates


def fault_class(fault: str | None) -> str:
    """The evaluation class of a fault name (None: ``healthy``)."""
    if fault is None:
        return "healthy"
    if fault not in FAULTS:
        raise ValueError(f"fault: expected None or one of {', '.join(FAULTS)}, got {fault!r}")
    if fault.endswith("_slip"):
        return "wheel_slip"
    if fault.endswith("_stuck") and fault in ACTUATOR_FAULTS:
        return "wheel_stuck"
    if fault.endswith("_encoder_zero"):
        return "encoder_zero"
    return fault.split("_")[0]  # sonar, compass




def obs_layout(n_robots: int = 3) -> dict[str, slice]:
    """Where each part of a robot's task observation lies (team settings for n >= 2; 1: alone).

    Keys: ``core`` (the core env's readings), ``coop_status``, ``coop_peers`` (layer 2, absent
    for a robot alone), ``probabilities`` (P(H0)..P(H7)), ``probe`` (state one-hot),
    ``progress``, ``in_meeting``, ``since_met``, ``last_partner`` (the last three absent for a
    robot alone).
    """
    if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral) or n_robots < 1:
        raise ValueError(f"n_robots: expected an int >= 1, got {n_robots!r}")
    peers = n_robots - 1
    sizes = [("core", 5 + 2 * peers)]
    if n_robots > 1:
        sizes += [("coop_status", 8), ("coop_peers", 3 * peers)]
    sizes += [("probabilities", 8), ("probe", 4), ("progress", 1)]
    if n_robots > 1:
        sizes += [("in_meeting", 1), ("since_met", peers), ("last_partner", peers)]
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    out["all"] = slice(0, start)
    return out


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


def _real(obj: str, name: str, value) -> float:
    return real(value, f"{obj}.{name}")


@dataclass(frozen=True)
class RewardParams:
    """The reward terms (see the module docstring's table). Signs are part of the values."""

    correct_isolation: float = 5.0
    """Layer 1 isolates the robot's active actuator fault (once: isolations latch)."""
    wrong_isolation: float = -5.0
    """Layer 1 isolates a fault the robot does not have."""
    dismissal: float = 0.5
    """A probe ends "collision" on a robot without a slip or stuck wheel."""
    wrong_dismissal: float = -1.0
    """A probe ends "collision" although a slip or stuck wheel is active."""
    correct_sensor: float = 5.0
    """Team term: the faulty sensor is marked faulty (reverted if withdrawn)."""
    correct_kind: float = 1.0
    """Team term: ... with the right kind (offset, stuck)."""
    wrong_sensor: float = -5.0
    """Team term: a healthy sensor is marked faulty (reverted if withdrawn)."""
    undiagnosed_per_step: float = -0.02
    """Per step while an active fault is not correctly diagnosed (sensor faults: team term)."""
    collision: float = -0.5
    """First step of a contact."""
    contact_per_step: float = -0.02
    """Per step in contact."""
    probe: float = -0.2
    """Per probe started."""
    meeting: float = 0.0
    """Shaping: per completed meeting with a peer other than the robot's previous partner."""
    repeat_meeting: float = 0.0
    """Shaping: per completed meeting with the robot's previous partner again (it cannot isolate anything)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            _real(type(self).__name__, f.name, getattr(self, f.name))

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TaskFaults:
    """How the task draws an episode's faults (see *Starting state* in the module docstring)."""

    p_healthy: float = 0.3
    p_actuator: float = 0.4
    p_sensor: float = 0.3
    onset_range_s: tuple[float, float] = (1.0, 10.0)
    actuator_faults: tuple[str, ...] = ACTUATOR_FAULTS
    sensor_faults: tuple[str, ...] = SENSOR_FAULTS

    def __post_init__(self) -> None:
        # FaultDistribution validates probabilities, ranges and names with its own messages
        object.__setattr__(self, "onset_range_s", tuple(float(v) for v in self.onset_range_s))
        self.distribution()

    def distribution(self, episode_s: float | None = None) -> FaultDistribution:
        """The core env's FaultDistribution of these figures, onsets capped at ``episode_s``."""
        lo, hi = self.onset_range_s
        if episode_s is not None:
            lo, hi = min(lo, episode_s), min(hi, episode_s)
        return FaultDistribution(p_healthy=self.p_healthy, p_actuator=self.p_actuator, p_sensor=self.p_sensor,
                                 onset_range_s=(lo, hi), actuator_faults=tuple(self.actuator_faults),
                                 sensor_faults=tuple(self.sensor_faults))

    def sample(self, episode_seed: int, agents: Sequence[str], sonar_range_m: float,
               sensors: bool = True, episode_s: float | None = None) -> list[dict]:
        """The episode's faults as ``options["faults"]`` entries, from ``episode_seed`` alone.

        ``sensors=False`` (a robot alone: no layer 2) draws actuator faults where a sensor fault
        would be. ``episode_s`` caps the onsets (an episode shorter than the onset range).
        """
        rng = np.random.default_rng([int(episode_seed), _FAULT_SEED_KEY])
        dist = self.distribution(episode_s)
        specs = sample_faults(rng, len(agents), dist, sonar_range_m)
        taken: set[str] = set()
        out = []
        for spec in specs:
            fault, magnitude = spec.fault, spec.magnitude
            if fault in SENSOR_FAULTS:
                sensor = fault.split("_")[0]
                free = [f for f in dist.sensor_faults if f.split("_")[0] not in taken] if sensors else []
                if sensor in taken or not sensors:
                    if free:
                        fault = free[int(rng.integers(len(free)))]
                    else:
                        fault = dist.actuator_faults[int(rng.integers(len(dist.actuator_faults)))]
                    magnitude = _redraw_magnitude(rng, fault, dist, sonar_range_m)
                if fault in SENSOR_FAULTS:
                    taken.add(fault.split("_")[0])
            entry = {"agent": agents[spec.robot], "fault": fault, "onset_s": round(spec.onset_s, 6)}
            if magnitude is not None:
                entry["magnitude"] = magnitude
            out.append(entry)
        return out


def _redraw_magnitude(rng: np.random.Generator, fault: str, dist: FaultDistribution, sonar_range_m: float):
    sign = 1.0 if rng.random() < 0.5 else -1.0
    if fault.endswith("_slip"):
        return dist.slip_traction
    if fault == "sonar_offset":
        return sign * float(rng.uniform(*dist.sonar_offset_range_m))
    if fault == "compass_offset":
        return sign * float(rng.uniform(*dist.compass_offset_range_deg))
    if fault == "sonar_stuck":
        return float(rng.uniform(0.0, sonar_range_m))
    if fault == "compass_stuck":
        return float(rng.uniform(0.0, 360.0))
    return None


# --------------------------------------------------------------------------------------------
# The ledger and the reward: a plain class, shared by the PettingZoo and the gym wrapper
# --------------------------------------------------------------------------------------------


@dataclass
class RobotRecord:
    """What one robot's episode came to, for the evaluation (times in s from the episode start)."""

    fault: str | None
    onset_s: float | None
    isolated: str | None = None  # layer 1's final isolation
    isolated_s: float | None = None
    sensors: dict | None = None  # layer 2's final {"sonar": {...}, "compass": {...}}
    correct_s: float | None = None  # first time the diagnosis was exactly right (strict), None if never
    sensor_isolated_s: float | None = None  # first time the faulty sensor was marked faulty
    probes: int = 0
    dismissals: int = 0
    collisions: int = 0  # contacts started
    misdiagnosed_collisions: int = 0  # layer-1 isolations on a fault-free wheel soon after a contact
    meetings: int = 0
    repeat_meetings: int = 0  # meetings with the same partner as this robot's previous one
    episode_return: float = 0.0
    end_s: float | None = None  # the time of the episode's last step so far
    false_alarm: bool = False  # layer 1 isolated during normal operation, before any fault of this robot began

    def diagnoses(self) -> list[str]:
        """The final diagnoses: layer 1's isolation, and ``<sensor>_<kind>`` (or ``<sensor>_fault``)."""
        out = [] if self.isolated is None else [self.isolated]
        for sensor, rep in (self.sensors or {}).items():
            if rep["status"] == "faulty":
                out.append(f"{sensor}_{rep['kind'] or 'fault'}")
        return out

    @property
    def correct(self) -> bool:
        """The final diagnosis names exactly the robot's fault (nothing, for a healthy robot), and
        was not a false alarm: a layer-1 isolation made before the fault began (the paper's false
        alarm, section 5: "faults detected while on normal operation") latches, and does not count
        as a diagnosis of the fault that comes later, even when it happens to name it."""
        return self.diagnoses() == ([] if self.fault is None else [self.fault]) and not self.false_alarm

    def as_dict(self) -> dict:
        d = asdict(self)
        d["fault_class"] = fault_class(self.fault)
        d["diagnoses"] = self.diagnoses()
        d["correct"] = self.correct
        return d

    @classmethod
    def from_dict(cls, d: Mapping) -> "RobotRecord":
        """The record back from :meth:`as_dict` (an evaluate JSON's ``records``); derived keys are ignored."""
        if not isinstance(d, Mapping):
            raise TypeError(f"a robot record: expected a mapping, got {type(d).__name__}")
        names = [f.name for f in fields(cls)]
        missing = [n for n in ("fault", "onset_s") if n not in d]
        if missing:
            raise ValueError(f"a robot record: expected the keys of RobotRecord.as_dict, missing {missing}")
        return cls(**{n: d[n] for n in names if n in d})

    @property
    def time_to_correct_s(self) -> float | None:
        """Onset to the first exactly right diagnosis, for a robot diagnosed right at the end; else None."""
        if self.fault is None or not self.correct or self.correct_s is None:
            return None
        return self.correct_s - self.onset_s

    @property
    def time_to_diagnosis_s(self) -> float | None:
        """Like :attr:`time_to_correct_s`, a robot not diagnosed right counting until the episode's end
        (right-censored); None for a healthy robot or a fault that did not begin within the episode."""
        if self.fault is None or self.end_s is None or not self.onset_s < self.end_s:
            return None
        t = self.time_to_correct_s
        return self.end_s - self.onset_s if t is None else t


def _sensor_of(fault: str | None) -> str | None:
    return fault.split("_")[0] if fault in SENSOR_FAULTS else None


class TaskScorer:
    """Rewards and the episode ledger from the infos of each step (see the module docstring).

    ``reset(infos)`` at the episode start, then ``step(infos, time_before_s, time_after_s,
    meetings)`` after each env step, with the infos the FDI layers have annotated and the
    meetings layer 2 completed at that step (pairs of robot indices); returns the (n,) rewards
    and writes ``info[agent]["task"]``.
    """

    def __init__(self, agents: Sequence[str], rewards: RewardParams, cooperative: bool):
        if not isinstance(rewards, RewardParams):
            raise TypeError(f"rewards: expected a RewardParams, got {type(rewards).__name__}")
        self.agents, self.n, self.params, self.cooperative = list(agents), len(agents), rewards, cooperative
        self.records: list[RobotRecord] = []

    def reset(self, infos: Sequence[dict]) -> None:
        self.records = [RobotRecord(info["truth"]["fault"], info["truth"]["onset_s"]) for info in infos]
        self._isolated = [None] * self.n
        self._probe = ["idle"] * self.n
        self._contact = [False] * self.n
        self._last_contact_s = [-math.inf] * self.n
        self._partner: list[int | None] = [None] * self.n
        # potentials of each robot's layer-2 diagnosis
        self._sensor_score = [dict.fromkeys(("correct_sensor", "correct_kind", "wrong_sensor"), 0.0)
                              for _ in range(self.n)]
        for i, info in enumerate(infos):
            self.records[i].sensors = _sensors(info)

    def step(self, infos: Sequence[dict], time_before_s: float, time_after_s: float,
             meetings: Sequence[tuple[int, int]] = ()) -> np.ndarray:
        p = self.params
        n = self.n
        terms = [dict.fromkeys(_TERMS, 0.0) for _ in range(n)]
        team = dict.fromkeys(_TERMS, 0.0)
        for i, info in enumerate(infos):
            rec, truth, t = self.records[i], info["truth"], terms[i]
            rec.end_s = time_after_s
            fault, onset = truth["fault"], truth["onset_s"]
            active = fault if fault is not None and time_before_s + 1e-9 >= onset else None
            cont = info["fdi"]["continuous"]
            # contacts
            if truth["in_collision"]:
                t["contact"] += p.contact_per_step
                self._last_contact_s[i] = time_after_s
                if not self._contact[i]:
                    t["collision"] += p.collision
                    rec.collisions += 1
            self._contact[i] = bool(truth["in_collision"])
            # probes and their outcomes
            probe = cont["probe"]
            if probe == "running" and self._probe[i] != "running":
                t["probe"] += p.probe
                rec.probes += 1
            if probe == "collision" and self._probe[i] == "running":
                if active in SLIP_STUCK:
                    t["wrong_dismissal"] += p.wrong_dismissal
                else:
                    t["dismissal"] += p.dismissal
                    rec.dismissals += 1
            self._probe[i] = probe
            # layer-1 isolation (latches)
            iso = cont["isolated"]
            if iso is not None and self._isolated[i] is None:
                rec.isolated, rec.isolated_s = iso, time_after_s
                rec.false_alarm = active is None
                if iso == active:
                    t["correct_isolation"] += p.correct_isolation
                else:
                    t["wrong_isolation"] += p.wrong_isolation
                    if active not in ACTUATOR_FAULTS and time_after_s - self._last_contact_s[i] <= _COLLISION_WINDOW_S:
                        rec.misdiagnosed_collisions += 1
            self._isolated[i] = iso
            # layer-2 statuses: a potential, so withdrawn statuses take their terms back
            sensors = _sensors(info)
            rec.sensors = sensors
            if self.cooperative:
                true_sensor = _sensor_of(active)
                scores = dict.fromkeys(("correct_sensor", "correct_kind", "wrong_sensor"), 0.0)
                for sensor, rep in sensors.items():
                    if rep["status"] != "faulty":
                        continue
                    if sensor == true_sensor:
                        scores["correct_sensor"] += p.correct_sensor
                        if rep["kind"] is not None and rep["kind"] == active.split("_")[1]:
                            scores["correct_kind"] += p.correct_kind
                        if rec.sensor_isolated_s is None:
                            rec.sensor_isolated_s = time_after_s
                    else:
                        scores["wrong_sensor"] += p.wrong_sensor
                for key, value in scores.items():
                    team[key] += value - self._sensor_score[i][key]
                self._sensor_score[i] = scores
            # undiagnosed time, and the first time the diagnosis was exactly right
            if active is not None:
                right = rec.diagnoses() == [active] and not rec.false_alarm
                if right and rec.correct_s is None:
                    rec.correct_s = time_after_s
                if active in ACTUATOR_FAULTS:
                    solved = iso == active and not rec.false_alarm
                else:
                    solved = sensors.get(_sensor_of(active), {}).get("status") == "faulty"
                if not solved:
                    if active in SENSOR_FAULTS:
                        team["undiagnosed"] += p.undiagnosed_per_step
                    else:
                        t["undiagnosed"] += p.undiagnosed_per_step
        # meetings (shaping)
        for pair in meetings:
            for a, b in (pair, pair[::-1]):
                self.records[a].meetings += 1
                if self._partner[a] != b:
                    terms[a]["meeting"] += p.meeting
                else:
                    terms[a]["repeat_meeting"] += p.repeat_meeting
                    self.records[a].repeat_meetings += 1
                self._partner[a] = b
        rewards = np.zeros(n)
        for i in range(n):
            for k, v in team.items():
                terms[i][k] += v
            r = float(sum(terms[i].values()))
            rewards[i] = r
            self.records[i].episode_return += r
            infos[i]["task"] = {"terms": terms[i]}
        return rewards


_TERMS = ("correct_isolation", "wrong_isolation", "dismissal", "wrong_dismissal", "correct_sensor", "correct_kind",
          "wrong_sensor", "undiagnosed", "collision", "contact", "probe", "meeting", "repeat_meeting")


def _sensors(info: dict) -> dict:
    coop = info.get("fdi", {}).get("cooperative")
    if coop is None:
        return {}
    return {s: dict(rep) for s, rep in coop.items()}


# --------------------------------------------------------------------------------------------
# Meeting memory: the task's extra observation entries
# --------------------------------------------------------------------------------------------


def _sim_of(env) -> TeamSim:
    sim = getattr(env.unwrapped, "sim", None)
    if not isinstance(sim, TeamSim):
        raise TypeError(f"expected a coopfdi env wrapped in the FDI layers, got {env!r}")
    return sim


class _TaskCore:
    """What both adapters share: the scorer, fault sampling, seeds, the extra observation entries."""

    def __init__(self, env, rewards: RewardParams | None, faults: TaskFaults | None, memory_steps: int):
        from .wrappers.continuous import ContinuousLayer

        rewards = RewardParams() if rewards is None else rewards
        faults = TaskFaults() if faults is None else faults
        if not isinstance(faults, TaskFaults):
            raise TypeError(f"faults: expected a TaskFaults, got {type(faults).__name__}")
        if isinstance(memory_steps, bool) or not isinstance(memory_steps, numbers.Integral) or memory_steps < 1:
            raise ValueError(f"memory_steps: expected an int >= 1, got {memory_steps!r}")
        self.sim = _sim_of(env)
        cont = find_layer(env, ContinuousLayer)
        if cont is None or cont.probe != "policy":
            raise TypeError("expected an env wrapped in ContinuousFDI(probe='policy'); see make_task_parallel_env")
        coop = find_layer(env, CooperativeLayer)
        self.diagnoser: CooperativeDiagnoser | None = None if coop is None else coop.diagnoser
        self.faults, self.memory_steps = faults, int(memory_steps)
        self.n = self.sim.n
        self.scorer = TaskScorer(self.sim.agents, rewards, cooperative=coop is not None)
        self.seed_rng = np.random.default_rng()
        self.episode_seed: int | None = None
        # progress, [in meeting, since-met per peer, last-partner flag per peer]
        k = 1 + (1 + 2 * (self.n - 1) if self.diagnoser is not None else 0)
        self.feat_low = np.zeros(k, np.float32)
        self.feat_high = np.ones(k, np.float32)

    def reset_args(self, seed: int | None, options: Mapping | None) -> tuple[int, dict]:
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
                raise ValueError(f"seed: expected an int >= 0 or None, got {seed!r}")
            self.seed_rng = np.random.default_rng([int(seed), _FAULT_SEED_KEY + 1])
            episode_seed = int(seed)
        else:
            episode_seed = int(self.seed_rng.integers(DRAWN_SEED_LOW, 2**62))
        options = {} if options is None else dict(options)
        if options.get("faults") is None:
            options["faults"] = self.faults.sample(episode_seed, self.sim.agents, self.sim.robot.sonar_range_m,
                                                   sensors=self.diagnoser is not None, episode_s=self.sim.episode_s)
        return episode_seed, options

    def start(self, episode_seed: int, infos: list[dict]) -> None:
        self.episode_seed = episode_seed
        self.last_met = np.full((self.n, self.n), -10**9, dtype=np.int64)
        self.last_partner = np.zeros((self.n, self.n), dtype=np.float32)
        self.scorer.reset(infos)
        for info in infos:
            info["task"] = {"terms": dict.fromkeys(_TERMS, 0.0), "episode_seed": episode_seed}

    def score(self, infos: list[dict]) -> np.ndarray:
        sim = self.sim
        meetings = []
        if self.diagnoser is not None:
            for m in self.diagnoser.last_meetings:
                i, j = m.robots
                meetings.append((i, j))
                self.last_met[i, j] = self.last_met[j, i] = sim.step_count
                self.last_partner[i] = 0.0
                self.last_partner[j] = 0.0
                self.last_partner[i, j] = self.last_partner[j, i] = 1.0
        rewards = self.scorer.step(infos, sim.time_s - sim.dt_s, sim.time_s, meetings)
        for info in infos:
            info["task"]["episode_seed"] = self.episode_seed
        return rewards

    def features(self) -> np.ndarray:
        sim = self.sim
        progress = np.full((self.n, 1), min(1.0, sim.step_count / sim.max_steps), np.float32)
        if self.diagnoser is None:
            return progress
        busy = {r for i, j, _ in self.diagnoser.active_meetings for r in (i, j)}
        meeting = np.array([[1.0 if i in busy else 0.0] for i in range(self.n)], np.float32)
        since = (sim.step_count - self.last_met) / self.memory_steps
        rows = np.arange(self.n)[:, None]
        since = np.clip(since[rows, sim.peer_order], 0.0, 1.0).astype(np.float32)
        partner = self.last_partner[rows, sim.peer_order]
        return np.concatenate([progress, meeting, since, partner], axis=1)


class TaskReward(BaseParallelWrapper):
    """The task's reward on the PettingZoo stack (see the module docstring for the manual)."""

    def __init__(self, env, rewards: RewardParams | None = None, faults: TaskFaults | None = None,
                 memory_steps: int = 300):
        super().__init__(env)
        self._core = core = _TaskCore(env, rewards, faults, memory_steps)
        self.metadata = env.metadata
        inner = env.observation_space(env.possible_agents[0])
        box = spaces.Box(np.concatenate([inner.low, core.feat_low]).astype(np.float32),
                         np.concatenate([inner.high, core.feat_high]).astype(np.float32), dtype=np.float32)
        self._obs_spaces = {a: box for a in env.possible_agents}

    def observation_space(self, agent):
        return self._obs_spaces[agent]

    def action_space(self, agent):
        return self.env.action_space(agent)

    @property
    def records(self) -> list[RobotRecord]:
        """The current episode's ledger, one :class:`RobotRecord` per robot."""
        return self._core.scorer.records

    @property
    def episode_seed(self) -> int | None:
        return self._core.episode_seed

    def _augment(self, obs: dict) -> dict:
        if not obs:
            return obs
        rows = np.concatenate([np.stack(list(obs.values())), self._core.features()], axis=1).astype(np.float32)
        return dict(zip(obs, rows))

    def reset(self, seed: int | None = None, options: dict | None = None):
        episode_seed, options = self._core.reset_args(seed, options)
        obs, infos = self.env.reset(seed=episode_seed, options=options)
        self._core.start(episode_seed, [infos[a] for a in self.env.possible_agents])
        return self._augment(obs), infos

    def step(self, actions: dict):
        obs, _, terms, truncs, infos = self.env.step(actions)
        agents = list(infos)
        r = self._core.score([infos[a] for a in agents])
        rewards = {a: float(r[k]) for k, a in enumerate(agents)}
        return self._augment(obs), rewards, terms, truncs, infos


class GymTaskReward(gymnasium.Wrapper, gymnasium.utils.RecordConstructorArgs):
    """The task's reward on a coopfdi gym stack; the reward is the sum over the robots."""

    def __init__(self, env: gymnasium.Env, rewards: RewardParams | None = None, faults: TaskFaults | None = None,
                 memory_steps: int = 300):
        gymnasium.utils.RecordConstructorArgs.__init__(self, rewards=rewards, faults=faults, memory_steps=memory_steps)
        gymnasium.Wrapper.__init__(self, env)
        self._core = core = _TaskCore(env, rewards, faults, memory_steps)
        n = core.n
        low = np.concatenate([env.observation_space.low.reshape(n, -1), np.tile(core.feat_low, (n, 1))], axis=1)
        high = np.concatenate([env.observation_space.high.reshape(n, -1), np.tile(core.feat_high, (n, 1))], axis=1)
        self.observation_space = spaces.Box(low.reshape(-1).astype(np.float32), high.reshape(-1).astype(np.float32),
                                            dtype=np.float32)

    @property
    def records(self) -> list[RobotRecord]:
        return self._core.scorer.records

    def _augment(self, obs: np.ndarray) -> np.ndarray:
        n = self._core.n
        return np.concatenate([obs.reshape(n, -1), self._core.features()], axis=1).reshape(-1).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        episode_seed, options = self._core.reset_args(seed, options)
        obs, info = self.env.reset(seed=episode_seed, options=options)
        self._core.start(episode_seed, [info[a] for a in self._core.sim.agents])
        return self._augment(obs), info

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        r = self._core.score([info[a] for a in self._core.sim.agents])
        return self._augment(obs), float(r.sum()), terminated, truncated, info


# --------------------------------------------------------------------------------------------
# Factories and gym ids
# --------------------------------------------------------------------------------------------


def make_task_parallel_env(*, max_cycles: int = MAX_CYCLES, rewards: RewardParams | None = None,
                           faults: TaskFaults | None = None, memory_steps: int = 300,
                           sample_count: str | int = "eq14", render_mode: str | None = None,
                           **env_config) -> TaskReward:
    """The task as a PettingZoo parallel env (see the module docstring for the manual).

    ``env_config``: the core env's keywords (``plant``, ``noise``, ``robot``, ``arena``,
    ``dt_s``, ``physics_substeps``); the core env rejects any other. Its ``faults`` keyword is
    replaced by the task's own (:class:`TaskFaults`).
    """
    core = parallel_env(max_cycles=max_cycles, render_mode=render_mode, **env_config)
    env = ContinuousFDI(CooperativeFDI(core, sample_count=sample_count, observe=True), probe="policy", observe=True)
    return TaskReward(env, rewards=rewards, faults=faults, memory_steps=memory_steps)


def make_task_gym_env(*, n_robots: int = 3, max_cycles: int = MAX_CYCLES, rewards: RewardParams | None = None, faults: TaskFaults | None = None,
                      memory_steps: int = 300, sample_count: str | int = "eq14", render_mode: str | None = None,
                      **env_config) -> GymTaskReward:
    """The task as a gym env: the centralised team (``n_robots=3``) or one robot alone (1, layer 1 only).

    ``max_cycles`` sets the progress entry's scale and the longest valid onset; the episode ends
    at the TimeLimit of the gym id (300 steps). Build through
    ``gymnasium.make(TEAM_ID)`` or ``gymnasium.make(SINGLE_ID)``.
    """
    if n_robots == 3:
        env = CoopRobotsEnv(render_mode=render_mode, max_steps=max_cycles, **env_config)
        env = CooperativeFDI(env, sample_count=sample_count, observe=True)
    elif n_robots == 1:
        env = SingleRobotEnv(render_mode=render_mode, max_steps=max_cycles, **env_config)
    else:
        raise ValueError(f"n_robots: expected 3 (the team, centralised) or 1 (a robot alone), got {n_robots!r}")
    env = ContinuousFDI(env, probe="policy", observe=True)
    return GymTaskReward(env, rewards=rewards, faults=faults, memory_steps=memory_steps)


def register_task_envs() -> None:
    """Register ``coopfdi_env/TeamDiagnosis-v0`` and ``coopfdi_env/SingleDiagnosis-v0`` (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for env_id, n in ((TEAM_ID, 3), (SINGLE_ID, 1)):
        if env_id not in registry:
            register(id=env_id, entry_point="coopfdi_env.task:make_task_gym_env", max_episode_steps=MAX_CYCLES,
                     kwargs={"n_robots": n})


# --------------------------------------------------------------------------------------------
# Evaluation: episodes and their summary (data first; ``coopfdi evaluate`` prints and saves it)
# --------------------------------------------------------------------------------------------


def run_episode(env: TaskReward, policy, seed: int) -> list[RobotRecord]:
    """One episode of ``policy`` (``reset(seed)`` and ``policy(observations) -> actions``) on seed ``seed``."""
    policy.reset(seed)
    obs, _ = env.reset(seed=seed)
    while env.agents:
        obs, *_ = env.step(policy(obs))
    return [copy.deepcopy(r) for r in env.records]


def summarise(episodes: Sequence[Sequence[RobotRecord]]) -> dict:
    """The evaluation's figures from the episodes' records (one list of robot records per episode).

    * ``accuracy[class]``: share of robot-episodes of that fault class whose final diagnosis is
      exactly the fault (kind included for sensors; nothing at all for a healthy robot), with
      ``n``; ``accuracy_faulty``: the same over every faulty robot.
    * ``time_to_correct_s[class]``: mean time from onset to the first exactly right diagnosis,
      over the robots diagnosed right at the end; ``overall`` over every class. A conditional
      mean: a policy that also diagnoses the slow classes (sensors) gets a larger ``overall``.
    * ``time_to_diagnosis_s[class]``: the same time over *every* faulty robot whose fault began
      within the episode, a robot not diagnosed right at the end counting the time from its onset
      to the episode's end (right-censored); the same robots for every policy, so comparable
      across policies; ``overall`` over every class.
    * ``sensor_isolated``: share of sensor faults whose sensor ends ``faulty`` (kind or not).
    * ``layer1_right[class]``, for the classes layer 1 diagnoses (slip, stuck, encoder): share of
      those robots whose layer-1 isolation at the end names their fault and was not a false alarm,
      whatever layer 2 adds. A robot right here but not in ``accuracy`` has a healthy sensor
      marked ``faulty`` beside it.
    * ``false_sensor_isolations_per_episode``: sensors that end ``faulty`` on a robot whose fault
      is not that sensor's, per episode (team): layer 2's false isolations, which cost accuracy on
      every class (a policy that never meets has none).
    * ``collisions_misdiagnosed_per_episode``: layer-1 isolations on a robot without an actuator
      fault within 3 s of a contact, per episode (team).
    * ``false_alarms_per_episode``: layer-1 isolations made during normal operation (a healthy
      robot, or before the robot's fault began; the paper's false alarms), per episode (team).
      Such an isolation latches and never counts as a correct diagnosis, even when it names the
      fault that begins later (:attr:`RobotRecord.correct`).
    * ``episode_return``: mean and std of the team's return (sum over robots).
    * per episode (team): ``probes``, ``collisions``, ``meetings`` (each meeting counts for both
      robots), ``repeat_meetings`` (meetings of a robot with its previous partner again, counted
      per robot: two robots alone never isolate a sensor, so these are wasted).
    """
    robots = [r for ep in episodes for r in ep]
    n_ep = max(1, len(episodes))
    acc, times, censored, layer1 = {}, {}, {}, {}
    all_times, all_censored = [], []
    for cls in FAULT_CLASSES:
        rs = [r for r in robots if fault_class(r.fault) == cls]
        acc[cls] = {"n": len(rs), "accuracy": _mean([r.correct for r in rs])}
        if cls in LAYER1_CLASSES:
            layer1[cls] = _mean([r.isolated == r.fault and not r.false_alarm for r in rs])
        if cls != "healthy":
            ts = [t for t in (r.time_to_correct_s for r in rs) if t is not None]
            all_times += ts
            times[cls] = _mean(ts)
            cs = [t for t in (r.time_to_diagnosis_s for r in rs) if t is not None]
            all_censored += cs
            censored[cls] = _mean(cs)
    times["overall"] = _mean(all_times)
    censored["overall"] = _mean(all_censored)
    faulty = [r for r in robots if r.fault is not None]
    sensor = [r for r in robots if r.fault in SENSOR_FAULTS]
    returns = [sum(r.episode_return for r in ep) for ep in episodes]
    return {
        "episodes": len(episodes),
        "robots": len(robots),
        "accuracy": acc,
        "accuracy_faulty": _mean([r.correct for r in faulty]),
        "time_to_correct_s": times,
        "time_to_diagnosis_s": censored,
        "sensor_isolated": _mean([(r.sensors or {}).get(_sensor_of(r.fault), {}).get("status") == "faulty"
                                  for r in sensor]),
        "layer1_right": layer1,
        "false_sensor_isolations_per_episode": sum(
            rep["status"] == "faulty" and sensor != _sensor_of(r.fault)
            for r in robots for sensor, rep in (r.sensors or {}).items()) / n_ep,
        "collisions_misdiagnosed_per_episode": sum(r.misdiagnosed_collisions for r in robots) / n_ep,
        "false_alarms_per_episode": sum(r.false_alarm for r in robots) / n_ep,
        "episode_return": {"mean": _mean(returns), "std": float(np.std(returns)) if returns else None},
        "probes_per_episode": sum(r.probes for r in robots) / n_ep,
        "collisions_per_episode": sum(r.collisions for r in robots) / n_ep,
        "meetings_per_episode": sum(r.meetings for r in robots) / n_ep / 2,
        "repeat_meetings_per_episode": sum(r.repeat_meetings for r in robots) / n_ep,
    }


def _mean(values) -> float | None:
    values = [float(v) for v in values]
    return float(np.mean(values)) if values else None
