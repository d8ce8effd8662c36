"""``FDILayers``: the FDI layers of E teams, run step by step; what the scalar wrappers and the batch both run.

An :class:`FDILayers` holds layer 1 (a ``ContinuousLayer`` whose robots are all the E x n robots
of a ``BatchSim``, one Kalman bank for all of them), layer 2 (one ``CooperativeLayer`` per team),
or both, and does their work around each step of the batch:

* :meth:`FDILayers.split`: the policy's actions -> the commands for what is inside. Layer 1's
  probe holds a wheel reversed while it runs, and layer 1 first reads layer 2's compass statuses
  as the last step left them (the link, :meth:`FDILayers.link`);
* :meth:`FDILayers.after_step`: layer 1 reads the step's measurements and commands; layer 2's
  teams where no pair faces each other and no meeting runs (``may_meet``, for the whole batch at
  once) take the diagnoser's idle step, counted and given when the diagnoser next works, or by
  :meth:`FDILayers.idle` (at once after every step with ``defer_idle=False``); the others the full step.
  Every robot's sonar and compass are compared with the last step's for the whole batch at once, and
  each diagnoser is told, when it next works, whose readings changed since it last heard of a
  change from that robot (``unseen``: evidence against a stuck sensor); a team with a sensor faulty
  of unknown kind is told at once, so that the kind shows in that step's infos;
* :meth:`FDILayers.infos`: the layers' infos as arrays, the batch's schema (the table in
  ``coopfdi_env.wrappers.batched``); :func:`layer_reports` gives each robot's nested report from them;
* :meth:`FDILayers.features`: the appended observation features, layer 1's then layer 2's.

``BatchedTeamEnv`` runs one with both layers for its E teams. Each scalar wrapper (``ContinuousFDI``,
``CooperativeFDI``) runs one of E = 1 with its own layer over its env's ``TeamSim``, with
``defer_idle=False`` so that its diagnoser reads as after every step; the wrappers of one stack
link theirs (:meth:`FDILayers.link`), whichever was wrapped first.
"""

from __future__ import annotations

import numpy as np

from coopfdi_env.fdi.continuous import continuous_report
from coopfdi_env.fdi.cooperative import SENSORS, STATUSES, sensor_codes, sensor_report
from coopfdi_env.fdi.models import HYPOTHESES
from coopfdi_env.sim.arrays import Measurements
from coopfdi_env.sim.batched import BatchSim
from coopfdi_env.sim.core import TeamView

__all__ = ["FDILayers", "cooperative_features", "layer_reports"]

_FAULTY = STATUSES.index("faulty")
_L2_KEYS = ("status", "kind", "sensor_magnitude", "sensor_magnitude_max")  # sensor_report's arguments
_L1_KEYS = (
    "probabilities", "detected", "isolated", "probe", "virtual_bumper", "rate_dropped", "withdrawn", "withdrawn_reason"
)  # fmt: skip  # continuous_report's arguments


class _FlatView:
    """All robots of a batch as one team of E x n robots: what ``ContinuousLayer`` reads of a sim.
    It reaches the batch through a view of one of its teams (a ``TeamSim`` rebuilds its batch when
    copied)."""

    def __init__(self, team: TeamView):
        self._team = team
        sim = team.batch
        self.n, self.robot, self.dt_s, self.noise = sim.num_envs * sim.n, sim.robot, sim.dt_s, sim.noise

    @property
    def last(self) -> Measurements:
        m = self._team.batch.last
        return Measurements(m.encoders_rad_s.reshape(-1, 2), m.rate_rad_s.reshape(-1), *([None] * 5))

    @property
    def commands_rad_s(self) -> np.ndarray:
        return self._team.batch.commands_rad_s.reshape(-1, 2)


class FDILayers:
    """The FDI layers of the E teams of a batch (see the module docstring).

    ``teams``: a view of each team of one ``BatchSim`` (``TeamView``; a ``TeamSim`` for a scalar env),
    in team order; layer 2's layers bind to them. ``continuous``: a ``ContinuousLayer`` or None;
    ``cooperative``: one ``CooperativeLayer`` per team, or none. The layers are bound here.
    """

    def __init__(self, teams, continuous=None, cooperative=(), defer_idle: bool = True):
        self._teams = list(teams)
        sim = self.sim
        if [t.k for t in self._teams] != list(range(sim.num_envs)):
            raise ValueError(f"teams: expected a view of each of the batch's {sim.num_envs} teams, in order")
        self.num_envs, self.n = E, n = sim.num_envs, sim.n
        self.continuous, self.cooperative = continuous, list(cooperative)
        if self.cooperative and len(self.cooperative) != E:
            raise ValueError(f"cooperative: expected one layer per team ({E}), got {len(self.cooperative)}")
        self.keys = tuple(
            key for key, on in (("continuous", continuous is not None), ("cooperative", bool(self.cooperative))) if on
        )
        self.action_extra = 0 if continuous is None else continuous.action_extra
        self._defer_idle = defer_idle
        if continuous is not None:
            self._flat = _FlatView(self._teams[0])
            continuous.bind(self._flat)
        for layer, team in zip(self.cooperative, self._teams):
            layer.bind(team)
        shape = (E, n, len(SENSORS))
        self._l2_status = np.zeros(shape, dtype=np.int64)
        self._l2_kind = np.full(shape, -1, dtype=np.int64)
        self._l2_magnitude = np.full(shape, np.nan)
        self._l2_bound = np.full(shape, np.nan)  # magnitude_max
        self._l2_changed = np.ones(E, dtype=bool)  # teams whose layer-2 statuses must be read again
        self._l2_meeting = np.zeros(E, dtype=bool)  # a meeting is in progress
        self._l2_idle = np.zeros(E, dtype=np.int64)  # idle steps not yet given to the diagnoser
        self._l2_unseen = np.zeros(shape, dtype=bool)  # readings changed since the diagnoser's last call
        self._l2_told = np.zeros(shape, dtype=bool)  # the diagnoser knows of a change since the robot's last test
        self._l2_told_all = [False] * E  # ... for every robot and sensor of the team: nothing is news
        self._l2_readings: np.ndarray | None = None  # (E, n, 2) sonar and compass at the last step
        self._l2_awaiting = False  # some sensor is faulty of unknown kind (as the statuses were last read)
        self.last_meetings: list[tuple[int, int, int]] = []  # (team, i, j): layer-2 meetings completed at the last step
        self.link(self)

    @property
    def sim(self) -> BatchSim:
        """The batch the layers read."""
        return self._teams[0].batch

    def link(self, other: FDILayers) -> None:
        """Layer 1 here reads layer 2's compass statuses there (as :meth:`infos` last read them),
        when both run and layer 1 trusts layer 2 (``trust_layer2``); otherwise nothing."""
        if self.continuous is not None and self.continuous.trust_layer2 and other.cooperative:
            self.continuous.compass_faulty = other.compass_faulty

    def compass_faulty(self) -> np.ndarray:
        """(E x n,) bool: the robots whose compass layer 2 marks faulty, as :meth:`infos` last read them."""
        return self._l2_status[..., 1].reshape(-1) == _FAULTY

    @property
    def meeting_teams(self) -> np.ndarray:
        """(E,) bool: the teams where a layer-2 meeting is in progress."""
        return self._l2_meeting.copy()

    def feature_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Low and high (float32) of the features :meth:`features` appends per robot."""
        bounds = [
            layer.feature_bounds() for layer in ([self.continuous] if self.continuous else []) + self.cooperative[:1]
        ]
        low = np.concatenate([np.zeros(0, np.float32)] + [b[0] for b in bounds]).astype(np.float32)
        high = np.concatenate([np.zeros(0, np.float32)] + [b[1] for b in bounds]).astype(np.float32)
        return low, high

    # ------------------------------------------------------------------ the step
    def reset(self, teams: np.ndarray | None = None) -> None:
        """A new episode of every team (``teams`` None), or of the teams of the bool mask ``teams`` (E,)."""
        if teams is None:
            if self.continuous is not None:
                self.continuous.reset()
            for layer in self.cooperative:
                layer.reset()
            self._l2_changed[:] = True
            self._l2_meeting[:] = False
            self._l2_idle[:] = 0
            self._l2_unseen[:] = self._l2_told[:] = False
            self._l2_told_all = [False] * self.num_envs
            self.last_meetings = []
            return
        if self.continuous is not None:
            self.continuous.detector.reset(np.repeat(teams, self.n))
        for k in np.flatnonzero(teams).tolist():
            if self.cooperative:
                self.cooperative[k].reset()
                self._l2_changed[k] = True
                self._l2_meeting[k] = False
                self._l2_idle[k] = 0
                self._l2_unseen[k] = self._l2_told[k] = False
                self._l2_told_all[k] = False

    def split(self, rows: np.ndarray, inner_width: int = 2) -> np.ndarray:
        """(E, n, inner_width + action_extra) validated actions -> (E, n, inner_width) for what is
        inside, in [-1, 1]: layer 1's extra components peeled off and its probe applied to the wheel
        commands (the first two entries). Without layer 1 the actions pass as they are."""
        if self.continuous is None:
            return rows
        E, n = self.num_envs, self.n
        extra = rows[..., inner_width:].reshape(E * n, -1) if self.action_extra else None
        inner = rows[..., :inner_width].copy()
        inner[..., :2] = self.continuous.before_step(inner[..., :2].reshape(E * n, 2), extra).reshape(E, n, 2)
        return np.minimum(np.maximum(inner, -1.0, out=inner), 1.0, out=inner)  # as the core env would clip them

    def after_step(self) -> None:
        """The layers' work after a step of the batch (see the module docstring)."""
        if self.continuous is not None:
            self.continuous.after_step(self._flat)
        if self.cooperative:
            self._cooperative_step()
            if not self._defer_idle:
                for k in range(self.num_envs):
                    self.idle(k)

    def _cooperative_step(self) -> None:
        """Layer 2 of every team: the teams where no pair faces each other and no meeting runs
        take the diagnoser's idle step, found for the whole batch at once; the others the full one."""
        m = self.sim.last
        self.last_meetings = []
        # each robot watches its own readings at every step (evidence against a stuck sensor), idle or not
        now = np.stack((m.sonar_m, m.compass_deg), axis=-1)
        if self._l2_readings is not None:
            self._l2_unseen |= now != self._l2_readings
        self._l2_readings = now
        busy = self.cooperative[0].diagnoser.may_meet(m.visible, m.bearing_deg) | self._l2_meeting
        self._l2_idle[~busy] += 1  # idle steps are counted here and given to a diagnoser when it next works
        for k in np.flatnonzero(busy).tolist():
            layer = self.cooperative[k]
            self.idle(k)
            layer.read(layer.sim.last, self._news(k))  # busy: the diagnoser's full step
            d = layer.diagnoser
            self._l2_meeting[k] = d.in_meeting
            self._l2_changed[k] |= d.revised
            for r in d.last_meetings:  # a test: what changes next is news again
                self._l2_told[k, list(r.robots)] = False
                self._l2_told_all[k] = False
                self.last_meetings.append((k, *r.robots))
        # a sensor faulty of unknown kind whose robot saw its readings change: its kind now, not when
        # the team next meets (the diagnoser's idle steps are otherwise given it later)
        self._read_statuses()
        if self._l2_awaiting:
            unknown = (self._l2_status == _FAULTY) & (self._l2_kind < 0) & self._l2_unseen & ~self._l2_told
            for k in np.flatnonzero(unknown.any(axis=(1, 2))).tolist():
                self.idle(k)

    def idle(self, k: int) -> None:
        """Give team k's diagnoser the idle steps counted for it since it last worked, so that it reads
        as after every step (``last_meetings`` empty after an idle step). Changes no output."""
        if self.cooperative and self._l2_idle[k]:
            d = self.cooperative[k].diagnoser
            news = self._news(k)
            d.idle(int(self._l2_idle[k]), news)
            self._l2_idle[k] = 0
            if news is not None:
                self._l2_changed[k] |= d.revised

    def _news(self, k: int) -> np.ndarray | None:
        """Team k's readings that changed since its diagnoser was last told, where it has not been
        told of a change since the robot's last test (the only thing it keeps: that one did), or None."""
        changed = self._l2_unseen[k]
        if self._l2_told_all[k]:
            changed[:] = False
            return None
        news = changed & ~self._l2_told[k]
        changed[:] = False
        if not news.any():
            return None
        told = self._l2_told[k]
        told |= news
        self._l2_told_all[k] = bool(told.all())
        return news

    # ------------------------------------------------------------------ outputs
    def infos(self) -> dict[str, np.ndarray]:
        """The layers' infos, fresh arrays with a team and a robot axis (the batch's schema: layer 1's
        ``probabilities`` .. ``withdrawn_reason``, layer 2's ``status`` .. ``sensor_magnitude_max``).
        Layer 2's statuses are read from the diagnosers of the teams whose statuses may have changed
        since the last read; :meth:`compass_faulty` and :meth:`features` read them as this left them."""
        infos = {}
        E, n = self.num_envs, self.n
        if self.continuous is not None:
            det = self.continuous.detector
            infos["probabilities"] = det.probabilities.reshape(E, n, len(HYPOTHESES))
            infos["detected"] = det.detected.reshape(E, n)
            infos["isolated"] = det.isolated_index.reshape(E, n)
            infos["probe"] = det.probe_index.reshape(E, n)
            infos["virtual_bumper"] = det.virtual_bumper.reshape(E, n)
            infos["rate_dropped"] = det.rate_dropped.reshape(E, n)
            infos["withdrawn"] = det.withdrawn_index.reshape(E, n)
            infos["withdrawn_reason"] = det.withdrawn_reason_index.reshape(E, n)
        if self.cooperative:
            self._read_statuses()
            infos["status"], infos["kind"] = self._l2_status.copy(), self._l2_kind.copy()
            infos["sensor_magnitude"], infos["sensor_magnitude_max"] = self._l2_magnitude.copy(), self._l2_bound.copy()
        return infos

    def _read_statuses(self) -> None:
        """Layer 2's status arrays, read again from the diagnosers of the teams whose statuses may have
        changed since the last read (a test completed, a robot's own readings decided a kind, or the
        team restarted; ``CooperativeDiagnoser.revised``)."""
        if not self._l2_changed.any():
            return
        status, kind, magnitude, bound = self._l2_status, self._l2_kind, self._l2_magnitude, self._l2_bound
        for k in np.flatnonzero(self._l2_changed).tolist():
            layer = self.cooperative[k]
            status[k], kind[k], magnitude[k], bound[k] = 0, -1, np.nan, np.nan
            for i in range(self.n):
                report = layer.report(i)
                for s, sensor in enumerate(SENSORS):
                    status[k, i, s], kind[k, i, s], magnitude[k, i, s], bound[k, i, s] = sensor_codes(report[sensor])
        self._l2_changed[:] = False
        self._l2_awaiting = bool(((status == _FAULTY) & (kind < 0)).any())  # a sensor faulty of unknown kind

    def reports(self, key: str, k: int) -> list[dict]:
        """Each robot of team k's report for ``info[agent]["fdi"][key]``, fresh objects, in robot order:
        the layers' own (``ContinuousDetector.report``, ``CooperativeDiagnoser.report``), which
        :meth:`infos` encodes and :func:`layer_reports` decodes; what the scalar wrappers write. Layer 2's
        status arrays are read as :meth:`infos` reads them (for :meth:`compass_faulty`, :meth:`features`)."""
        if key == "continuous":
            detector, first = self.continuous.detector, k * self.n
            return [detector.report(first + i) for i in range(self.n)]
        self._read_statuses()
        layer = self.cooperative[k]
        return [layer.report(i) for i in range(self.n)]

    def features(self) -> np.ndarray:
        """(E, n, k) float32: layer 1's features, then layer 2's (from the statuses :meth:`infos` last read)."""
        sim, parts = self.sim, [np.zeros((self.num_envs, self.n, 0), np.float32)]
        if self.continuous is not None:
            parts.append(self.continuous.features().reshape(self.num_envs, self.n, -1))
        if self.cooperative:
            parts.append(cooperative_features(self._l2_status, sim.last, sim.peer_order, sim.robot))
        return np.concatenate(parts, axis=2)


def layer_reports(infos: dict, key: str, k: int) -> list[dict]:
    """Each robot of team k's report for ``info[agent]["fdi"][key]`` (``"continuous"``: the detector's
    report, ``"cooperative"``: the diagnoser's), in robot order, fresh objects, built from the array
    infos of :meth:`FDILayers.infos` (each array of the team read once)."""
    if key == "continuous":
        rows = zip(*(infos[name][k].tolist() for name in _L1_KEYS))
        return [continuous_report(*row) for row in rows]
    columns = [infos[name][k].tolist() for name in _L2_KEYS]  # each (n, sensors)
    return [
        {sensor: sensor_report(*(c[i][s] for c in columns)) for s, sensor in enumerate(SENSORS)}
        for i in range(len(columns[0]))
    ]


def cooperative_features(status: np.ndarray, m, peer_order: np.ndarray, robot) -> np.ndarray:
    """Layer 2's observation features, float32 (..., n, 2 x 4 + 3 x peers): each sensor's status
    one-hot (``status`` (..., n, 2), indices into ``STATUSES``), then per peer in view, its bearing
    and the sonar's distance when the peer is in the sonar cone (else the sonar's range). Leading
    axes are teams (a batch) or none (one team)."""
    rows = np.arange(peer_order.shape[0])[:, None]
    one_hot = np.eye(len(STATUSES), dtype=np.float32)[status].reshape(*status.shape[:-1], -1)
    visible = m.visible[..., rows, peer_order]
    bearing = m.bearing_deg[..., rows, peer_order]
    ahead = visible & (np.abs(bearing) <= robot.sonar_half_angle_deg)
    distance = np.where(ahead, m.sonar_m[..., None], robot.sonar_range_m)
    peers = np.stack([visible, bearing, distance], axis=-1).reshape(*visible.shape[:-1], -1)
    return np.concatenate([one_hot, peers], axis=-1).astype(np.float32)
