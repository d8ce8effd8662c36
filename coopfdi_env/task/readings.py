"""What a team's robots know at one control step, by name: the option driver's input.

The task's observation (:mod:`coopfdi_env.task.env`, :func:`~coopfdi_env.task.env.obs_layout`)
packs per robot the core env's readings, layer 2's statuses, layer 1's probabilities and probe
state and the task's meeting memory into one float32 row. :class:`TeamReadings` holds the parts
the option layer reads, for the whole team, as named arrays (robot i in row i):

| field | shape, dtype | meaning |
|---|---|---|
| ``core`` | (n, 5 + 3 (n - 1)) float64 | the core env's readings (``coopfdi_env.sim.envs``), as the behaviours of ``coopfdi_env.control`` read them |
| ``sonar_m`` | (n,) float64 | the sonar's distance ahead |
| ``peer_visible``, ``peer_range_m`` | (n, n - 1) bool, float64 | per peer k (cyclic order: robot (i + 1 + k) mod n): in the camera's view; its range (0 when not in view) |
| ``status`` | (n, 2) int64 | layer 2, the team's view of each robot's sonar and compass: an index into ``STATUSES`` (unknown, ok, suspect, faulty) |
| ``probabilities`` | (n, 8) float64 | layer 1, P(H0) .. P(H7) |
| ``probe`` | (n,) int64 | layer 1, the probe's state: an index into ``PROBE_STATES`` (idle, running, collision, confirmed) |
| ``met_now`` | (n, n - 1) bool | robot i's meeting with its peer k completed at this step |

:meth:`TeamReadings.from_task_obs` takes them from the task's observations, the one place that
knows where they lie; ``OptionDriver`` (its wheel commands, action masks and decision-level
observation) and the choosers that look at the driver (the oracle) read names only. The readings
are the observation's, float32 values included, and not the FDI layers' objects: a policy of the
task env (``OptionPolicy``) has only its observations, and the option layer decides on exactly
what the robots observe, in the option env, on the batch and as a policy alike.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Mapping

import numpy as np

from coopfdi_env.control.team import Capability
from coopfdi_env.fdi.continuous import PROBE_STATES
from coopfdi_env.fdi.cooperative import STATUSES

from .env import capability_of, obs_layout

__all__ = ["TeamReadings", "PROBE_RUNNING", "PROBE_CONFIRMED", "STATUS_SUSPECT", "STATUS_FAULTY"]

PROBE_RUNNING, PROBE_CONFIRMED = PROBE_STATES.index("running"), PROBE_STATES.index("confirmed")
STATUS_SUSPECT, STATUS_FAULTY = STATUSES.index("suspect"), STATUSES.index("faulty")


@functools.lru_cache(maxsize=8)
def _layout(n: int) -> dict[str, slice]:
    return obs_layout(n)


@dataclasses.dataclass(frozen=True, eq=False)  # arrays: compare them field by field
class TeamReadings:
    """A team's readings at one control step, by name (the module docstring has the fields).

    Leading axes before the robot's are teams: :meth:`from_task_obs` of a batch's ``(E, n, d)``
    observations gives ``(E, n, ...)`` arrays, and :meth:`team` team k's readings.
    """

    core: np.ndarray
    status: np.ndarray
    probabilities: np.ndarray
    probe: np.ndarray
    met_now: np.ndarray

    @classmethod
    def from_task_obs(cls, obs) -> TeamReadings:
        """The readings in the task's observations: ``{agent: row}`` (robots in the agents' sorted
        order), or rows ``(..., n, d)`` (robot i in row i; leading axes: teams)."""
        if isinstance(obs, Mapping):
            obs = np.stack([obs[a] for a in sorted(obs)])
        rows = np.asarray(obs, dtype=np.float64)
        if rows.ndim < 2 or rows.shape[-2] < 2:
            raise ValueError(f"obs: expected the task observations of a team, (..., n >= 2, d), got shape {rows.shape}")
        n = rows.shape[-2]
        lay = _layout(n)
        if rows.shape[-1] != lay["all"].stop:
            raise ValueError(
                f"obs: expected rows of the task's {lay['all'].stop} entries (team of {n}), got shape {rows.shape}"
            )
        status = rows[..., lay["coop_status"]].reshape(*rows.shape[:-1], 2, len(STATUSES))
        return cls(
            core=rows[..., lay["core"]],
            status=status.argmax(axis=-1),  # one-hot rows
            probabilities=rows[..., lay["probabilities"]],
            probe=rows[..., lay["probe"]].argmax(axis=-1),
            met_now=rows[..., lay["since_met"]] == 0.0,  # steps since the last meeting with the peer: none
        )

    @property
    def n(self) -> int:
        """Robots in the team."""
        return self.probe.shape[-1]

    def team(self, k: int) -> TeamReadings:
        """Team k's readings, of readings with a leading axis of teams."""
        return TeamReadings(self.core[k], self.status[k], self.probabilities[k], self.probe[k], self.met_now[k])

    @property
    def sonar_m(self) -> np.ndarray:
        return self.core[..., 4]

    @property
    def peer_visible(self) -> np.ndarray:
        return self.core[..., 5::3] > 0.5

    @property
    def peer_range_m(self) -> np.ndarray:
        return self.core[..., 7::3]

    @property
    def probe_running(self) -> np.ndarray:
        """(n,) bool: a probe runs."""
        return self.probe == PROBE_RUNNING

    @property
    def probe_confirmed(self) -> np.ndarray:
        """(n,) bool: a probe confirmed a fault."""
        return self.probe == PROBE_CONFIRMED

    def capability(self, i: int) -> Capability:
        """Robot i's capability (:func:`~coopfdi_env.task.env.capability`'s rule, from these fields)."""
        sonar = int(self.status[i, 0]) not in (STATUS_SUSPECT, STATUS_FAULTY)
        return capability_of(sonar, self.probabilities[i].tolist())
