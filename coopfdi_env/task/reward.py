"""The task's reward and the episode ledger, from the infos of each step (the task manual's *Rewards*).

A plain class, :class:`TaskScorer`, shared by the PettingZoo and the gym wrapper
(:mod:`coopfdi_env.task.env`); it reads ground truth (``info[agent]["truth"]``) and the FDI
layers' reports, never the other way round.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

from coopfdi_env._checks import real
from coopfdi_env.fdi.continuous import PROBE_STATES
from coopfdi_env.fdi.cooperative import KINDS, SENSORS, STATUSES
from coopfdi_env.fdi.models import HYPOTHESES
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, FAULTS, SENSOR_FAULTS

from .records import RobotRecord

__all__ = ["RewardParams", "BatchScorer", "TaskScorer", "TERMS", "SLIP_STUCK", "info_arrays"]

SLIP_STUCK = ACTUATOR_FAULTS[:5]  # what the probe tests (H1..H5)
_COLLISION_WINDOW_S = 3.0  # an isolation this soon after a contact counts as a misdiagnosed collision


def _real(obj: str, name: str, value) -> float:
    return real(value, f"{obj}.{name}")


@dataclass(frozen=True)
class RewardParams:
    """The reward terms (see the module docstring's table). Signs are part of the values."""

    correct_isolation: float = 5.0
    """Layer 1 isolates the robot's active actuator fault (once: isolations latch; taken back if
    layer 1 withdraws it, its compass found faulty)."""
    wrong_isolation: float = -5.0
    """Layer 1 isolates a fault the robot does not have (taken back likewise)."""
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


class BatchScorer:
    """Rewards and the episode ledgers of E teams of n robots, as arrays (see the module docstring).

    The one implementation of the task's reward: :class:`TaskScorer` is its batch of one, and the
    batched task (``coopfdi_env.task.batched``) feeds it the batched env's info arrays. ``reset``
    and ``step`` take the arrays of the teams' infos (``fault``, ``onset_s``, ``in_collision``,
    ``probe``, ``isolated``, and, with layer 2, ``status``, ``kind``, ``sensor_magnitude``; the keys
    and codes of ``coopfdi_env.wrappers.batched``); ``step`` returns the rewards (E, n) and the
    step's terms (E, n, len(TERMS)). ``records(k)`` builds team k's :class:`RobotRecord` list.
    """

    def __init__(self, num_envs: int, n_robots: int, rewards: RewardParams, cooperative: bool):
        if not isinstance(rewards, RewardParams):
            raise TypeError(f"rewards: expected a RewardParams, got {type(rewards).__name__}")
        self.E, self.n, self.params, self.cooperative = int(num_envs), int(n_robots), rewards, cooperative
        E, n = self.E, self.n
        self.fault = np.full((E, n), -1, dtype=np.int64)
        self.onset_s = np.full((E, n), np.inf)
        self._reading = np.zeros((E, n), dtype=bool)  # the fault shows in the readings (not the motion)
        self.end_s = np.full(E, np.nan)
        self.episode_return = np.zeros((E, n))
        z = np.zeros((E, n), dtype=np.int64)
        self.probes, self.dismissals, self.collisions, self.misdiagnosed = z.copy(), z.copy(), z.copy(), z.copy()
        self.meetings, self.repeat_meetings = z.copy(), z.copy()
        self.isolated = z.copy()  # the latched layer-1 isolation: hypothesis index, 0 none
        self.withdrawn = z.copy()  # the last layer-1 isolation withdrawn (its compass found faulty), 0 none
        self._iso_right = np.zeros((E, n), dtype=bool)  # the standing isolation was right when made
        self.isolated_s, self.correct_s, self.sensor_isolated_s = (np.full((E, n), np.nan) for _ in range(3))
        self.false_alarm = np.zeros((E, n), dtype=bool)
        self.peers_met: list[list[list[int]]] = [[[] for _ in range(n)] for _ in range(E)]
        self.status = self.kind = self.magnitude = None  # layer 2's last report (E, n, 2)
        self._probe, self._iso, self._contact = z.copy(), z.copy(), np.zeros((E, n), dtype=bool)
        self._last_contact_s = np.full((E, n), -np.inf)
        self._partner = np.full((E, n), -1, dtype=np.int64)
        self._score = np.zeros((E, n, 3))  # layer-2 potentials: correct_sensor, correct_kind, wrong_sensor

    def reset(self, teams, infos: dict) -> None:
        """A new episode for ``teams`` (indices), from the infos (arrays over every team) at its start."""
        t = np.asarray(teams, dtype=np.int64)
        self.fault[t], self.onset_s[t] = infos["fault"][t], infos["onset_s"][t]
        self._reading[t] = np.isin(self.fault[t], _READING_CODES)
        self.end_s[t] = np.nan
        for a in (self.episode_return, self._score):
            a[t] = 0.0
        for a in (self.probes, self.dismissals, self.collisions, self.misdiagnosed, self.meetings,
                  self.repeat_meetings, self.isolated, self.withdrawn, self._probe, self._iso):  # fmt: skip
            a[t] = 0
        self._iso_right[t] = False
        for a in (self.isolated_s, self.correct_s, self.sensor_isolated_s):
            a[t] = np.nan
        self.false_alarm[t], self._contact[t], self._last_contact_s[t], self._partner[t] = False, False, -np.inf, -1
        for k in t.tolist():
            self.peers_met[k] = [[] for _ in range(self.n)]
        self._read_sensors(t, infos)

    def _read_sensors(self, t, infos: dict) -> None:
        if "status" not in infos:
            return
        if self.status is None:
            self.status = np.zeros((self.E, self.n, 2), dtype=np.int64)
            self.kind = np.full((self.E, self.n, 2), -1, dtype=np.int64)
            self.magnitude = np.full((self.E, self.n, 2), np.nan)
        self.status[t], self.kind[t], self.magnitude[t] = (
            infos["status"][t],
            infos["kind"][t],
            infos["sensor_magnitude"][t],
        )

    def step(self, infos: dict, time_before_s, time_after_s, meetings=()) -> tuple[np.ndarray, np.ndarray]:
        """One step of every team: ``time_before_s``, ``time_after_s`` (E,) or scalars; ``meetings``
        the (team, i, j) completed at this step. Returns ``(rewards (E, n), terms (E, n, T))``."""
        p, E, n = self.params, self.E, self.n
        before = np.broadcast_to(np.asarray(time_before_s, dtype=np.float64), (E,))[:, None]
        after = np.broadcast_to(np.asarray(time_after_s, dtype=np.float64), (E,))[:, None]
        self.end_s[:] = after[:, 0]
        self._read_sensors(slice(None), infos)
        terms = np.zeros((E, n, len(TERMS)))
        team = np.zeros((E, len(TERMS)))
        # a wheel fault acts on the step's motion from the step that begins at its onset; a reading
        # fault (a dead encoder, a sensor) shows in the readings at the step's end
        acts_from = np.where(self._reading, after, before)
        active = np.where((self.fault >= 0) & (acts_from + 1e-9 >= self.onset_s), self.fault, -1)
        # contacts
        contact = infos["in_collision"]
        new_contact = contact & ~self._contact
        terms[..., _T["contact"]] = np.where(contact, p.contact_per_step, 0.0)
        terms[..., _T["collision"]] = np.where(new_contact, p.collision, 0.0)
        self.collisions += new_contact
        self._last_contact_s = np.where(contact, after, self._last_contact_s)
        self._contact = contact.copy()
        # probes and their outcomes
        probe = infos["probe"]
        was_running = self._probe == _RUNNING
        begun = (probe == _RUNNING) & ~was_running
        terms[..., _T["probe"]] = np.where(begun, p.probe, 0.0)
        self.probes += begun
        dismissed = (probe == _COLLISION) & was_running
        slip_stuck = np.isin(active, _SLIP_STUCK_CODES)
        terms[..., _T["wrong_dismissal"]] = np.where(dismissed & slip_stuck, p.wrong_dismissal, 0.0)
        terms[..., _T["dismissal"]] = np.where(dismissed & ~slip_stuck, p.dismissal, 0.0)
        self.dismissals += dismissed & ~slip_stuck
        self._probe = probe.copy()
        # layer-1 isolation (latches, unless layer 1 withdraws it: its terms are then taken back)
        iso = infos["isolated"]
        new_iso = (iso != 0) & (self._iso == 0)
        gone = (iso == 0) & (self._iso != 0)
        self._iso = iso.copy()
        if gone.any():
            terms[..., _T["correct_isolation"]] -= np.where(gone & self._iso_right, p.correct_isolation, 0.0)
            terms[..., _T["wrong_isolation"]] -= np.where(gone & ~self._iso_right, p.wrong_isolation, 0.0)
            self.withdrawn = np.where(gone, self.isolated, self.withdrawn)
            self.isolated = np.where(gone, 0, self.isolated)
            self.isolated_s = np.where(gone, np.nan, self.isolated_s)
            self.false_alarm &= ~gone
            self._iso_right &= ~gone
        if new_iso.any():
            self.isolated_s = np.where(new_iso, after, self.isolated_s)
            self.false_alarm = np.where(new_iso, active < 0, self.false_alarm)
            right = iso - 1 == active
            terms[..., _T["correct_isolation"]] += np.where(new_iso & right, p.correct_isolation, 0.0)
            wrong = new_iso & ~right
            terms[..., _T["wrong_isolation"]] += np.where(wrong, p.wrong_isolation, 0.0)
            soon = after - self._last_contact_s <= _COLLISION_WINDOW_S
            self.misdiagnosed += wrong & ~np.isin(active, _ACTUATOR_CODES) & soon
            self.isolated = np.where(new_iso, iso, self.isolated)
            self._iso_right = np.where(new_iso, right, self._iso_right)
        # layer-2 statuses: a potential, so withdrawn statuses take their terms back
        true_sensor = np.where(active >= _FIRST_SENSOR, (active - _FIRST_SENSOR) // 2, -1)
        true_kind = np.where(active >= _FIRST_SENSOR, (active - _FIRST_SENSOR) % 2, -1)
        if self.status is not None:
            faulty = self.status == _FAULTY  # (E, n, sensor)
            true = faulty & (true_sensor[..., None] == _SENSOR_INDEX)  # the faulty sensor, marked faulty
            mine = true.any(axis=2)
            kind_right = (true & (self.kind == true_kind[..., None])).any(axis=2)
            if self.cooperative:
                first = mine & np.isnan(self.sensor_isolated_s)
                self.sensor_isolated_s = np.where(first, after, self.sensor_isolated_s)
                scores = np.zeros((E, n, 3))
                scores[..., 0] = np.where(mine, p.correct_sensor, 0.0)
                scores[..., 1] = np.where(kind_right, p.correct_kind, 0.0)
                scores[..., 2] = np.where(faulty & ~true, p.wrong_sensor, 0.0).sum(axis=2)
                for i in range(n):  # the team's sums, robot after robot
                    for c, key in enumerate(_SENSOR_TERMS):
                        team[:, _T[key]] += scores[:, i, c] - self._score[:, i, c]
                self._score = scores
            n_faulty = faulty.sum(axis=2)
            sensor_right = (self.isolated == 0) & (n_faulty == 1) & kind_right
            actuator_right = (self.isolated != 0) & (n_faulty == 0) & (self.isolated - 1 == active)
            sensor_solved = mine
        else:
            sensor_right = np.zeros((E, n), dtype=bool)
            actuator_right = (self.isolated != 0) & (self.isolated - 1 == active)
            sensor_solved = np.zeros((E, n), dtype=bool)
        # undiagnosed time, and the first time the diagnosis was exactly right
        on = active >= 0
        right = on & (actuator_right | sensor_right) & ~self.false_alarm
        self.correct_s = np.where(right & np.isnan(self.correct_s), after, self.correct_s)
        is_sensor = active >= _FIRST_SENSOR
        solved = np.where(is_sensor, sensor_solved, (iso - 1 == active) & ~self.false_alarm)
        open_ = on & ~solved
        terms[..., _T["undiagnosed"]] = np.where(open_ & ~is_sensor, p.undiagnosed_per_step, 0.0)
        for i in range(n):
            team[:, _T["undiagnosed"]] += np.where(open_[:, i] & is_sensor[:, i], p.undiagnosed_per_step, 0.0)
        # meetings (shaping)
        for k, i, j in meetings:
            for a, b in ((i, j), (j, i)):
                self.meetings[k, a] += 1
                onset = self.onset_s[k, a]
                if self.fault[k, a] >= 0 and after[k, 0] + 1e-9 >= onset and b not in self.peers_met[k][a]:
                    self.peers_met[k][a].append(b)
                if self._partner[k, a] != b:
                    terms[k, a, _T["meeting"]] += p.meeting
                else:
                    terms[k, a, _T["repeat_meeting"]] += p.repeat_meeting
                    self.repeat_meetings[k, a] += 1
                self._partner[k, a] = b
        terms += team[:, None, :]
        rewards = np.zeros((E, n))
        for c in range(len(TERMS)):  # summed in the terms' order, as a sum over a dict of them
            rewards += terms[..., c]
        self.episode_return += rewards
        return rewards, terms

    def records(self, k: int) -> list[RobotRecord]:
        """Team k's ledger of the current episode (fresh objects)."""
        out = []
        for i in range(self.n):
            code = int(self.fault[k, i])
            rec = RobotRecord(
                None if code < 0 else FAULTS[code],
                None if code < 0 else float(self.onset_s[k, i]),
                isolated=None if self.isolated[k, i] == 0 else HYPOTHESES[int(self.isolated[k, i])],
                isolated_s=_opt(self.isolated_s[k, i]),
                withdrawn=None if self.withdrawn[k, i] == 0 else HYPOTHESES[int(self.withdrawn[k, i])],
                sensors=self._sensors(k, i),
                correct_s=_opt(self.correct_s[k, i]),
                sensor_isolated_s=_opt(self.sensor_isolated_s[k, i]),
                probes=int(self.probes[k, i]),
                dismissals=int(self.dismissals[k, i]),
                collisions=int(self.collisions[k, i]),
                misdiagnosed_collisions=int(self.misdiagnosed[k, i]),
                meetings=int(self.meetings[k, i]),
                repeat_meetings=int(self.repeat_meetings[k, i]),
                peers_met_after_onset=list(self.peers_met[k][i]),
                episode_return=float(self.episode_return[k, i]),
                end_s=_opt(self.end_s[k]),
                false_alarm=bool(self.false_alarm[k, i]),
            )
            out.append(rec)
        return out

    def _sensors(self, k: int, i: int) -> dict:
        if self.status is None:
            return {}
        return {
            sensor: {
                "status": STATUSES[int(self.status[k, i, s])],
                "kind": None if self.kind[k, i, s] < 0 else KINDS[int(self.kind[k, i, s])],
                "magnitude": _opt(self.magnitude[k, i, s]),
            }
            for s, sensor in enumerate(SENSORS)
        }


class TaskScorer:
    """:class:`BatchScorer` for one team, from the per-agent info dicts of the scalar wrappers.

    ``reset(infos)`` at the episode start, then ``step(infos, time_before_s, time_after_s,
    meetings)`` after each env step, with the infos the FDI layers have annotated and the
    meetings layer 2 completed at that step (pairs of robot indices); returns the (n,) rewards
    and writes ``info[agent]["task"]``; ``records`` is the episode's ledger.
    """

    def __init__(self, agents: Sequence[str], rewards: RewardParams, cooperative: bool):
        self.agents = list(agents)
        self.batch = BatchScorer(1, len(self.agents), rewards, cooperative)

    @property
    def records(self) -> list[RobotRecord]:
        return self.batch.records(0)

    def reset(self, infos: Sequence[dict]) -> None:
        self.batch.reset([0], info_arrays(infos))

    def step(
        self, infos: Sequence[dict], time_before_s: float, time_after_s: float, meetings: Sequence[tuple[int, int]] = ()
    ) -> np.ndarray:
        rewards, terms = self.batch.step(
            info_arrays(infos), time_before_s, time_after_s, [(0, i, j) for i, j in meetings]
        )
        for info, row in zip(infos, terms[0].tolist()):
            info["task"] = {"terms": dict(zip(TERMS, row))}
        return rewards[0]


def info_arrays(infos: Sequence[dict]) -> dict:
    """One team's per-agent info dicts as the batched env's arrays (E = 1) of what the scorer reads."""
    truth = [i["truth"] for i in infos]
    cont = [i["fdi"]["continuous"] for i in infos]
    out = {
        "fault": np.array([[-1 if t["fault"] is None else FAULTS.index(t["fault"]) for t in truth]]),
        "onset_s": np.array([[np.inf if t["onset_s"] is None else t["onset_s"] for t in truth]], dtype=np.float64),
        "in_collision": np.array([[bool(t["in_collision"]) for t in truth]]),
        "probe": np.array([[PROBE_STATES.index(c["probe"]) for c in cont]]),
        "isolated": np.array([[0 if c["isolated"] is None else HYPOTHESES.index(c["isolated"]) for c in cont]]),
    }
    coop = [i.get("fdi", {}).get("cooperative") for i in infos]
    if all(c is not None for c in coop):
        out["status"] = np.array([[[STATUSES.index(c[s]["status"]) for s in SENSORS] for c in coop]])
        out["kind"] = np.array(
            [[[-1 if c[s]["kind"] is None else KINDS.index(c[s]["kind"]) for s in SENSORS] for c in coop]]
        )
        out["sensor_magnitude"] = np.array(
            [[[np.nan if c[s]["magnitude"] is None else c[s]["magnitude"] for s in SENSORS] for c in coop]],
            dtype=np.float64,
        )
    return out


def _opt(x) -> float | None:
    return None if np.isnan(x) else float(x)


TERMS = (
    "correct_isolation",
    "wrong_isolation",
    "dismissal",
    "wrong_dismissal",
    "correct_sensor",
    "correct_kind",
    "wrong_sensor",
    "undiagnosed",
    "collision",
    "contact",
    "probe",
    "meeting",
    "repeat_meeting",
)

_T = {t: c for c, t in enumerate(TERMS)}
_SENSOR_TERMS = ("correct_sensor", "correct_kind", "wrong_sensor")
_RUNNING, _COLLISION = PROBE_STATES.index("running"), PROBE_STATES.index("collision")
_FAULTY = STATUSES.index("faulty")
_SENSOR_INDEX = np.arange(len(SENSORS))
_SLIP_STUCK_CODES = [FAULTS.index(f) for f in SLIP_STUCK]
_ACTUATOR_CODES = [FAULTS.index(f) for f in ACTUATOR_FAULTS]
_READING_CODES = [FAULTS.index(f) for f in ("right_encoder_zero", "left_encoder_zero", *SENSOR_FAULTS)]
_FIRST_SENSOR = FAULTS.index(SENSOR_FAULTS[0])
assert SENSOR_FAULTS == tuple(f"{s}_{k}" for s in SENSORS for k in KINDS)  # the codes' arithmetic above
assert HYPOTHESES[1:] == ACTUATOR_FAULTS  # hypothesis j is fault code j - 1
