"""How the task draws an episode's faults (the task manual's *Starting state*: ``coopfdi_env.task.env``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coopfdi_env.sim.faults import ACTUATOR_FAULTS, SENSOR_FAULTS, FaultDistribution, sample_faults

__all__ = ["TaskFaults", "FAULT_SEED_KEY"]

FAULT_SEED_KEY = 0x7A5C  # the task's fault generator: default_rng([episode_seed, this])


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
        return FaultDistribution(
            p_healthy=self.p_healthy,
            p_actuator=self.p_actuator,
            p_sensor=self.p_sensor,
            onset_range_s=(lo, hi),
            actuator_faults=tuple(self.actuator_faults),
            sensor_faults=tuple(self.sensor_faults),
        )

    def sample(
        self,
        episode_seed: int,
        agents: Sequence[str],
        sonar_range_m: float,
        sensors: bool = True,
        episode_s: float | None = None,
    ) -> list[dict]:
        """The episode's faults as ``options["faults"]`` entries, from ``episode_seed`` alone.

        ``sensors=False`` (a robot alone: no layer 2) draws actuator faults where a sensor fault
        would be. ``episode_s`` caps the onsets (an episode shorter than the onset range).
        """
        rng = np.random.default_rng([int(episode_seed), FAULT_SEED_KEY])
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
