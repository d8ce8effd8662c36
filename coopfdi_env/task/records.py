"""The evaluation's records: what each robot's episode came to, and the summary ``coopfdi evaluate`` prints.

Data first: :class:`RobotRecord` is what :class:`~coopfdi_env.task.reward.TaskScorer` keeps per
robot and episode; :func:`summarise` turns a list of episodes' records into the evaluation's
figures; :mod:`coopfdi_env.task.compare` pairs two such lists on the same seeds.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields

import numpy as np

from coopfdi_env.sim.faults import ACTUATOR_FAULTS, FAULTS, SENSOR_FAULTS

__all__ = ["FAULT_CLASSES", "LAYER1_CLASSES", "fault_class", "sensor_of", "RobotRecord", "run_episode", "summarise"]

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


def sensor_of(fault: str | None) -> str | None:
    """The sensor (``sonar``, ``compass``) of a sensor fault's name; None for any other fault or None."""
    return fault.split("_")[0] if fault in SENSOR_FAULTS else None


@dataclass
class RobotRecord:
    """What one robot's episode came to, for the evaluation (times in s from the episode start)."""

    fault: str | None
    onset_s: float | None
    isolated: str | None = None  # layer 1's final isolation
    isolated_s: float | None = None
    withdrawn: str | None = None  # a layer-1 isolation withdrawn (its compass found faulty by layer 2)
    sensors: dict | None = None  # layer 2's final {"sonar": {...}, "compass": {...}}
    correct_s: float | None = None  # first time the diagnosis was exactly right (strict), None if never
    sensor_isolated_s: float | None = None  # first time the faulty sensor was marked faulty
    probes: int = 0
    dismissals: int = 0
    collisions: int = 0  # contacts started
    misdiagnosed_collisions: int = 0  # layer-1 isolations on a fault-free wheel soon after a contact
    meetings: int = 0
    repeat_meetings: int = 0  # meetings with the same partner as this robot's previous one
    peers_met_after_onset: list[int] = field(default_factory=list)  # peers of meetings completed after the onset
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
    def from_dict(cls, d: Mapping) -> RobotRecord:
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


def run_episode(env, policy, seed: int, frame=None) -> list[RobotRecord]:
    """One episode of ``policy`` (``reset(seed)`` and ``policy(observations) -> actions``) on seed ``seed``.

    ``env``: the task's parallel env (``make_task_parallel_env``'s :class:`~coopfdi_env.task.scalar.ParallelTaskEnv`), whose records it returns.
    ``frame``: called with ``env.render()`` after the reset and after every step (a video writer's
    ``append_data``; ``env`` made with ``render_mode="rgb_array"``); rendering changes nothing of the
    episode.
    """
    policy.reset(seed)
    obs, _ = env.reset(seed=seed)
    if frame is not None:
        frame(env.render())
    while env.agents:
        obs, *_ = env.step(policy(obs))
        if frame is not None:
            frame(env.render())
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
    * ``sensor_met_all_peers``: share of sensor faults whose robot completed a meeting with every
      peer after the onset (what the paper's rules need to isolate; the opportunity the meeting
      behaviour gave); ``sensor_isolated_met_all_peers`` and ``sensor_accuracy_met_all_peers``:
      the isolated share and the accuracy over those robots.
    * ``sensor_wrong``: the sensor faults that ended wrong, by why (counts, each robot under its
      first reason): ``never_met`` (no meeting completed after the onset), ``kind_unknown`` (the
      sensor ``faulty`` but of unknown kind), ``suspect`` (left ``suspect``: one peer alone cannot
      tell which sensor), ``layer1_beside`` (the sensor right, a layer-1 isolation beside it),
      ``other``; with ``n``, the sensor faults; and ``offset_unsized``: offsets diagnosed right
      whose size stayed unknown (every test clipped; see the README's final-diagnosis rule).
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
    met_every_peer = [
        len(r.peers_met_after_onset) == len(ep) - 1 for ep in episodes for r in ep if r.fault in SENSOR_FAULTS
    ]
    met_all = [r for r, met in zip(sensor, met_every_peer) if met]

    def isolated(r: RobotRecord) -> bool:  # its faulty sensor ends faulty, kind or not
        return (r.sensors or {}).get(sensor_of(r.fault), {}).get("status") == "faulty"

    wrong = dict.fromkeys(("never_met", "kind_unknown", "suspect", "layer1_beside", "other"), 0)
    for r in sensor:
        if not r.correct:
            rep = (r.sensors or {}).get(sensor_of(r.fault), {})
            if not r.peers_met_after_onset:
                wrong["never_met"] += 1
            elif rep.get("status") == "faulty" and rep.get("kind") is None:
                wrong["kind_unknown"] += 1
            elif rep.get("status") == "suspect":
                wrong["suspect"] += 1
            elif rep.get("status") == "faulty" and r.isolated is not None:
                wrong["layer1_beside"] += 1
            else:
                wrong["other"] += 1
    unsized = sum(
        r.correct
        and r.fault.endswith("_offset")
        and (r.sensors or {}).get(sensor_of(r.fault), {}).get("magnitude") is None
        for r in sensor
    )
    returns = [sum(r.episode_return for r in ep) for ep in episodes]
    return {
        "episodes": len(episodes),
        "robots": len(robots),
        "accuracy": acc,
        "accuracy_faulty": _mean([r.correct for r in faulty]),
        "time_to_correct_s": times,
        "time_to_diagnosis_s": censored,
        "sensor_isolated": _mean([isolated(r) for r in sensor]),
        "sensor_met_all_peers": _mean(met_every_peer),
        "sensor_isolated_met_all_peers": _mean([isolated(r) for r in met_all]),
        "sensor_accuracy_met_all_peers": _mean([r.correct for r in met_all]),
        "sensor_wrong": {"n": len(sensor), **wrong, "offset_unsized": unsized},
        "layer1_right": layer1,
        "false_sensor_isolations_per_episode": sum(
            rep["status"] == "faulty" and sensor != sensor_of(r.fault)
            for r in robots
            for sensor, rep in (r.sensors or {}).items()
        )
        / n_ep,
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
