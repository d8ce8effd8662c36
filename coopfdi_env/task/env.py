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

The FDI layers never see ground truth. The task's scorer reads the truth and the layers' reports
(``info[agent]["truth"]``, ``info[agent]["fdi"]``) and turns them into rewards; it also keeps the
per-episode ledger that ``coopfdi evaluate`` scores (:class:`RobotRecord`, the env's ``records``).

The envs (:mod:`coopfdi_env.task.scalar`: ``make_task_parallel_env``, PettingZoo parallel, and the
gym ids, one centralised controller) are views of team 0 of the batch of one,
``TaskEnv(1, autoreset=False)`` (:mod:`coopfdi_env.task.batched`): the batch's sim and FDI
layers (layer 1 as ``ContinuousFDI(probe="policy", observe=True)``, layer 2 as
``CooperativeFDI(observe=True)`` over ``parallel_env(max_cycles=300)``, the same numbers) and the
task's orchestration, which runs once, in the batch. ``SingleDiagnosis-v0`` is layer 1 alone
(``layers="continuous"``). This module holds what the batch and the envs share: the observation
layout, the per-team episode bookkeeping and the task's observation entries.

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
Per robot ``Box(low, high, (43,), float32)`` (team settings), the robot's own view:

| index | meaning | unit | bounds |
|---|---|---|---|
| 0-10 | the core env's readings: encoders, turn rate, compass, sonar, per peer in view, bearing, range | see ``coopfdi_env.sim.envs`` | |
| 11-18 | layer 2: sonar status one-hot, compass status one-hot (unknown, ok, suspect, faulty) | - | [0, 1] |
| 19-24 | layer 2: per peer, in view (0/1), bearing (deg), sonar distance to it (m; range if not ahead) | | see ``CooperativeFDI`` |
| 25-32 | layer 1: P(H0) .. P(H7) | - | [0, 1] |
| 33-36 | layer 1: probe state one-hot (idle, running, collision, confirmed) | - | [0, 1] |
| 37 | episode progress, step / max_cycles | - | [0, 1] |
| 38 | in a layer-2 meeting now (0/1) | - | [0, 1] |
| 39, 40 | per peer (cyclic order): steps since the last completed meeting with it / ``memory_steps``, 1 if never or long ago | - | [0, 1] |
| 41, 42 | per peer: 1 if it was this robot's last meeting partner, else 0 | - | [0, 1] |

Entries 38-42 are what a robot knows of its own meetings (no ground truth): a memoryless policy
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

A fault *has begun* for these terms from the step it can show in: a slip or stuck wheel from the
step that begins at (or after) its onset (the step's motion is simulated with the faults active at
its start); a reading fault (a dead encoder, a sensor) from the step its onset falls in, whose
end-of-step readings carry it.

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
``reset(seed=None)``, one drawn from the env's generator, itself seeded by the last reset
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
* v0: initial release. Amended before any release (CHANGELOG): a layer-1 isolation made before the
  robot's fault began no longer counts as its diagnosis, so the ``undiagnosed`` term goes on after the
  onset (it had stopped when the latched isolation happened to name the fault).
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping

import numpy as np

from coopfdi_env.control.team import CAPABLE, Capability
from coopfdi_env.fdi.cooperative import CooperativeDiagnoser
from coopfdi_env.fdi.models import BankParams

from .faults import FAULT_SEED_KEY, TaskFaults
from .reward import RewardParams

__all__ = [
    "obs_layout",
    "capability",
    "capability_of",
    "TEAM_ID",
    "SINGLE_ID",
    "MAX_CYCLES",
    "DRAWN_SEED_LOW",
]

TEAM_ID = "coopfdi_env/TeamDiagnosis-v0"
SINGLE_ID = "coopfdi_env/SingleDiagnosis-v0"
MAX_CYCLES = 300  # 30 s at dt = 0.1 s
# Seeds below this are for evaluation; episodes the env seeds itself (reset(seed=None)) draw
# theirs from [DRAWN_SEED_LOW, 2**62), and training seeds its envs there too: the ranges are disjoint.
DRAWN_SEED_LOW = 2**32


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
    sizes = [("core", 5 + 3 * peers)]
    if n_robots > 1:
        sizes += [("coop_status", 8), ("coop_peers", 3 * peers)]
    sizes += [("probabilities", 8), ("probe", 4), ("progress", 1)]
    if n_robots > 1:
        sizes += [("in_meeting", 1), ("since_met", peers), ("last_partner", peers)]
    return slices_of(sizes)


_STATUS_SUSPECT, _STATUS_FAULTY = 2, 3  # in a status one-hot (unknown, ok, suspect, faulty)
_P_ISOLATE = BankParams().p_isolate


def capability(row, layout: dict[str, slice]) -> Capability:
    """What a robot's task observation ``row`` says it can do (:class:`~coopfdi_env.control.team.Capability`),
    from its FDI entries alone: a sonar is not trusted once layer 2 marks it suspect or faulty; a
    stuck wheel (P(H3), P(H4) or P(H5) above layer 1's P_IS) stops it driving straight, both stuck
    (H5) also turning. ``layout``: :func:`obs_layout`'s."""
    status = layout["coop_status"].start
    p = layout["probabilities"].start
    sonar = not (row[status + _STATUS_SUSPECT] > 0.5 or row[status + _STATUS_FAULTY] > 0.5)
    return capability_of(sonar, row[p : p + 8])


def capability_of(sonar_trusted: bool, probabilities) -> Capability:
    """:func:`capability` from its two inputs: whether layer 2 leaves the sonar trusted (neither
    suspect nor faulty), and layer 1's P(H0)..P(H7)."""
    p_is = _P_ISOLATE
    both = probabilities[5] > p_is
    drives = not (both or probabilities[3] > p_is or probabilities[4] > p_is)
    if sonar_trusted and drives:
        return CAPABLE
    return Capability(sonar=sonar_trusted, drives=drives, turns=not both)


def slices_of(sizes: list[tuple[str, int]]) -> dict[str, slice]:
    """Consecutive slices for named parts of the given sizes, and ``"all"`` over them."""
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    out["all"] = slice(0, start)
    return out


# --------------------------------------------------------------------------------------------
# Meeting memory: the task's extra observation entries
# --------------------------------------------------------------------------------------------


class _TaskCore:
    """One team's episode bookkeeping in a :class:`~coopfdi_env.task.batched.TaskEnv`: fault
    sampling, episode seeds and the meeting memory of the task's observation entries (the batch
    scores its teams at once)."""

    def __init__(
        self,
        sim,
        diagnoser: CooperativeDiagnoser | None,
        rewards: RewardParams | None,
        faults: TaskFaults | None,
        memory_steps: int,
    ):
        """``sim``: the team's ``TeamView``; ``diagnoser``: its layer-2 diagnoser, None without layer 2."""
        rewards = RewardParams() if rewards is None else rewards
        faults = TaskFaults() if faults is None else faults
        if not isinstance(faults, TaskFaults):
            raise TypeError(f"faults: expected a TaskFaults, got {type(faults).__name__}")
        if isinstance(memory_steps, bool) or not isinstance(memory_steps, numbers.Integral) or memory_steps < 1:
            raise ValueError(f"memory_steps: expected an int >= 1, got {memory_steps!r}")
        self.sim, self.diagnoser = sim, diagnoser
        self.faults, self.memory_steps = faults, int(memory_steps)
        self.n = self.sim.n
        self.rewards = rewards
        self.seed_rng = np.random.default_rng()
        self.episode_seed: int | None = None
        self.last_met = np.full((self.n, self.n), -(10**9), dtype=np.int64)  # filled in place (a batch's views)
        self.last_partner = np.zeros((self.n, self.n), dtype=np.float32)
        # progress, [in meeting, since-met per peer, last-partner flag per peer]
        k = 1 + (1 + 2 * (self.n - 1) if self.diagnoser is not None else 0)
        self.feat_low = np.zeros(k, np.float32)
        self.feat_high = np.ones(k, np.float32)

    def reset_args(self, seed: int | None, options: Mapping | None) -> tuple[int, dict]:
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
                raise ValueError(f"seed: expected an int >= 0 or None, got {seed!r}")
            self.seed_rng = np.random.default_rng([int(seed), FAULT_SEED_KEY + 1])
            episode_seed = int(seed)
        else:
            episode_seed = int(self.seed_rng.integers(DRAWN_SEED_LOW, 2**62))
        options = {} if options is None else dict(options)
        if options.get("faults") is None:
            options["faults"] = self.faults.sample(
                episode_seed,
                self.sim.agents,
                self.sim.robot.sonar_range_m,
                sensors=self.diagnoser is not None,
                episode_s=self.sim.episode_s,
            )
        return episode_seed, options

    def begin(self, episode_seed: int) -> None:
        """A new episode's seed and meeting memory."""
        self.episode_seed = episode_seed
        self.last_met[...] = -(10**9)
        self.last_partner[...] = 0.0

    def note_meeting(self, i: int, j: int) -> None:
        """Robots i and j completed a meeting at this step."""
        self.last_met[i, j] = self.last_met[j, i] = self.sim.step_count
        self.last_partner[i] = 0.0
        self.last_partner[j] = 0.0
        self.last_partner[i, j] = self.last_partner[j, i] = 1.0

    def busy(self) -> np.ndarray:
        """(n,) bool: the robots in a layer-2 meeting now."""
        busy = np.zeros(self.n, dtype=bool)
        for i, j, _ in self.diagnoser.active_meetings:
            busy[i] = busy[j] = True
        return busy


def task_features(step_count, last_met, last_partner, busy, peer_order, memory_steps: int, max_steps: int):
    """The task's entries after the layers' (..., n, 1 + 1 + 2 (n - 1)) float32: progress, in a
    meeting, per peer the steps since the last meeting with it / ``memory_steps`` and the
    last-partner flag. Leading axes are teams (``step_count`` (...,), ``last_met`` (..., n, n),
    ``busy`` (..., n)) or none (one team)."""
    n = peer_order.shape[0]
    step = np.asarray(step_count)[..., None, None]
    progress = np.broadcast_to(np.minimum(1.0, step / max_steps), (*busy.shape, 1)).astype(np.float32)
    rows = np.arange(n)[:, None]
    since = (step - last_met) / memory_steps
    since = np.clip(since[..., rows, peer_order], 0.0, 1.0).astype(np.float32)
    partner = last_partner[..., rows, peer_order]
    return np.concatenate([progress, busy[..., None].astype(np.float32), since, partner], axis=-1)
