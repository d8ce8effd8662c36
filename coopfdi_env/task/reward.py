"""The task's reward and the episode ledger, from the infos of each step (the task manual's *Rewards*).

A plain class, :class:`TaskScorer`, shared by the PettingZoo and the gym wrapper
(:mod:`coopfdi_env.task.env`); it reads ground truth (``info[agent]["truth"]``) and the FDI
layers' reports, never the other way round.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields

import numpy as np

from coopfdi_env._checks import real
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, SENSOR_FAULTS

from .records import RobotRecord, sensor_of

__all__ = ["RewardParams", "TaskScorer", "TERMS", "SLIP_STUCK"]

SLIP_STUCK = ACTUATOR_FAULTS[:5]  # what the probe tests (H1..H5)
_COLLISION_WINDOW_S = 3.0  # an isolation this soon after a contact counts as a misdiagnosed collision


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
        self._sensor_score = [
            dict.fromkeys(("correct_sensor", "correct_kind", "wrong_sensor"), 0.0) for _ in range(self.n)
        ]
        for i, info in enumerate(infos):
            self.records[i].sensors = _sensors(info)

    def step(
        self, infos: Sequence[dict], time_before_s: float, time_after_s: float, meetings: Sequence[tuple[int, int]] = ()
    ) -> np.ndarray:
        p = self.params
        n = self.n
        terms = [dict.fromkeys(TERMS, 0.0) for _ in range(n)]
        team = dict.fromkeys(TERMS, 0.0)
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
                true_sensor = sensor_of(active)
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
                    solved = sensors.get(sensor_of(active), {}).get("status") == "faulty"
                if not solved:
                    if active in SENSOR_FAULTS:
                        team["undiagnosed"] += p.undiagnosed_per_step
                    else:
                        t["undiagnosed"] += p.undiagnosed_per_step
        # meetings (shaping)
        for pair in meetings:
            for a, b in (pair, pair[::-1]):
                rec = self.records[a]
                rec.meetings += 1
                if (
                    rec.onset_s is not None
                    and time_after_s + 1e-9 >= rec.onset_s
                    and b not in rec.peers_met_after_onset
                ):
                    rec.peers_met_after_onset.append(b)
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


def _sensors(info: dict) -> dict:
    coop = info.get("fdi", {}).get("cooperative")
    if coop is None:
        return {}
    return {s: dict(rep) for s, rep in coop.items()}
