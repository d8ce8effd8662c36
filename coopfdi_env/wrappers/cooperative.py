"""``CooperativeFDI``: layer 2 of the paper (section 4) as a wrapper of the team envs.

Description
===========
Runs a :class:`~coopfdi_env.fdi.cooperative.CooperativeDiagnoser` on the robots' own readings:
two robots meet while each sees the other in its camera, facing it within
``CoopParams.bearing_tolerance_deg``, within sonar range; during a meeting each takes n sonar and
compass readings (n from eqs. 14-18), the averages are exchanged as messages, the sonar distances
must agree within D_THs and the headings (corrected by the bearings) differ by 180 deg within
D_THc. A third robot isolates the faulty one; two consistent differences make an offset (whose
size they give), inconsistent ones a stuck sensor. Every step, for every live agent::

    info[agent]["fdi"]["cooperative"] = {
        "sonar":   {"status": "unknown" | "ok" | "suspect" | "faulty",
                    "kind": None | "offset" | "stuck", "magnitude": float or None},
        "compass": {... the same ...}}

``magnitude`` is the signed offset (m for the sonar, degrees for the compass) once identified.

Arguments
=========
| argument | meaning |
|---|---|
| ``env`` | ``coopfdi_env.parallel_env(...)`` (or a wrapper of it) or ``gym.make("coopfdi_env/CoopRobots-v0")`` |
| ``sample_count`` | ``"eq14"`` (eq. 14 as written), ``"paper"`` (the paper's n = 2 and 3), or an int; ``None`` (default): ``params.sample_count``, itself ``"eq14"`` by default |
| ``observe`` | append each sensor's status and, per peer, in view / bearing / distance to the observation |
| ``params`` | a ``CoopParams`` (P_n, thresholds, meeting tolerances, ...); a ``sample_count`` given overrides its field |

Observation space
=================
Unchanged, or with ``observe=True`` followed by, per robot: the sonar's and the compass's status
one-hot (unknown, ok, suspect, faulty: 8 entries in [0, 1]), then for each peer (in the core
env's cyclic order): in view (0 or 1), bearing (deg, +-camera_half_fov_deg), and the sonar
distance to it when it is inside the sonar cone (m; the sonar's range otherwise).

Action space
============
Unchanged: this layer only observes.

Rendering
=========
With the env's ``render_mode`` set, each robot's panel in the frame shows this layer as
``layer 2``: the sensor it finds faulty (as ``sonar_offset``, ``compass_stuck``, or the sensor
alone while the kind is unknown; green, red or grey against the truth) and one chip per sensor,
coloured by status (unknown grey, ok green, suspect amber, faulty red, with kind and magnitude
once known); a meeting in progress is a dashed line between the two robots, labelled with the
readings taken so far.

Version history
===============
* v0: initial release.
"""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np

from coopfdi_env.fdi.cooperative import SENSORS, STATUSES, CooperativeDiagnoser, CoopParams, readings_from_arrays
from coopfdi_env.sim.scene import DiagnosisView, LinkView, OverlayView, magnitude_text

from .base import GymFDIWrapper, Layer, ParallelFDIWrapper, find_layer

_STATUS_TONES = {"unknown": "neutral", "ok": "good", "suspect": "warn", "faulty": "bad"}


class CooperativeLayer(Layer):
    """The adapter between a CooperativeDiagnoser and the env wrappers: one team's diagnoser.

    Its observation features are computed over the teams by ``FDILayers.features`` (from the
    statuses of every team at once, ``layers.cooperative_features``), not by the layer."""

    key = "cooperative"

    def __init__(self, sample_count: str | int | None = None, params: CoopParams | None = None, meeting: str = "close"):
        params = CoopParams() if params is None else params
        if not isinstance(params, CoopParams):
            raise TypeError(f"params: expected a CoopParams, got {type(params).__name__}")
        if sample_count is not None:
            params = dataclasses.replace(params, sample_count=sample_count)  # validated there
        self.params = dataclasses.replace(params, meeting=meeting)

    def bind(self, sim) -> None:
        if sim.n < 2:
            raise ValueError(f"CooperativeFDI needs a team of at least 2 robots, got an env with {sim.n}")
        self.sim = sim
        robot = sim.robot  # the close-range meeting needs the robots' size and sonar cone
        self.params = dataclasses.replace(
            self.params,
            body_radius_m=robot.body_radius_m,
            sonar_half_angle_deg=robot.sonar_half_angle_deg,
        )
        self.diagnoser = CooperativeDiagnoser(sim.n, sim.noise, self.params)
        self._readings: np.ndarray | None = None
        self._close = self.params.meeting == "close"
        self._two_radii = 2.0 * robot.body_radius_m

    def feature_bounds(self):
        robot = self.sim.robot
        peers = self.sim.n - 1
        low = [0.0] * (2 * len(STATUSES)) + [0.0, -robot.camera_half_fov_deg, 0.0] * peers
        high = [1.0] * (2 * len(STATUSES)) + [1.0, robot.camera_half_fov_deg, robot.sonar_range_m] * peers
        return np.array(low, np.float32), np.array(high, np.float32)

    def reset(self) -> None:
        self.diagnoser.reset()
        self._readings: np.ndarray | None = None  # (n, 2) sonar and compass at the last step

    def after_step(self, sim) -> None:
        m = sim.last
        d = self.diagnoser
        now = np.stack((m.sonar_m, m.compass_deg), axis=-1)
        unseen = None if self._readings is None else now != self._readings  # as FDILayers watches them
        self._readings = now
        if not d.in_meeting and not d.may_meet(m.visible, m.bearing_deg):
            d.idle(1, unseen)  # no pair faces each other: nothing to read but the robots' own sensors
            return
        self.read(m, unseen)

    def read(self, m, unseen: np.ndarray | None = None) -> None:
        """The diagnoser's step on the team's measurements ``m``, for a step where a pair faces each
        other or a meeting runs (``after_step`` finds that; ``FDILayers`` for all its teams at once); ``unseen`` as
        in :meth:`CooperativeDiagnoser.step`."""
        # the close-range meeting ranges the peer with the camera: front to front, as the sonar reads it
        gap = np.maximum(m.range_m - self._two_radii, 0.0) if self._close else None
        self.diagnoser.step(readings_from_arrays(m.compass_deg, m.sonar_m, m.visible, m.bearing_deg, gap), unseen)

    def report(self, i: int) -> dict:
        return self.diagnoser.report(i)

    def overlay(self) -> OverlayView:
        """Per robot: each sensor's status (with kind and magnitude once known), its meeting in progress.

        The verdict is the first ``faulty`` sensor, as ``"<sensor>_<kind>"`` or the sensor alone
        while its kind is unknown. Each meeting in progress is a link between its two robots.
        """
        d = self.diagnoser
        active = d.active_meetings
        views = []
        for i in range(d.n_robots):
            report = d.report(i)
            verdict, chips = None, []
            for sensor in SENSORS:
                s = report[sensor]
                text = f"{sensor}: {s['status']}"
                kind = s["kind"]
                if kind is not None:
                    text = f"{text}, {kind} {magnitude_text(f'{sensor}_{kind}', s['magnitude'])}".rstrip()
                chips.append((text, _STATUS_TONES[s["status"]]))
                if s["status"] == "faulty" and verdict is None:
                    verdict = sensor if kind is None else f"{sensor}_{kind}"
            for a, b, _ in active:
                if i in (a, b):
                    chips.append((f"meeting robot_{b if i == a else a}", "info"))
            views.append(DiagnosisView(verdict=verdict, chips=tuple(chips)))
        links = tuple(LinkView(a, b, f"meeting {k}/{d.n_readings}") for a, b, k in active)
        return OverlayView("layer 2", tuple(views), links=links)


def _check_observe(observe) -> None:
    if not isinstance(observe, bool):
        raise TypeError(f"observe: expected a bool, got {observe!r}")


class GymCooperativeFDI(GymFDIWrapper):
    """CooperativeFDI on ``coopfdi_env/CoopRobots-v0`` (a ``gymnasium.Wrapper``); see the module docstring."""

    def __init__(
        self,
        env,
        sample_count: str | int | None = None,
        observe: bool = False,
        params: CoopParams | None = None,
        meeting: str = "close",
    ):
        gymnasium.utils.RecordConstructorArgs.__init__(
            self, sample_count=sample_count, observe=observe, params=params, meeting=meeting
        )
        _check_observe(observe)
        super().__init__(env, CooperativeLayer(sample_count, params, meeting), observe)


class ParallelCooperativeFDI(ParallelFDIWrapper):
    """CooperativeFDI on the PettingZoo parallel env (a ``BaseParallelWrapper``); see the module docstring."""

    def __init__(
        self,
        env,
        sample_count: str | int | None = None,
        observe: bool = False,
        params: CoopParams | None = None,
        meeting: str = "close",
    ):
        _check_observe(observe)
        super().__init__(env, CooperativeLayer(sample_count, params, meeting), observe)


def CooperativeFDI(
    env,
    sample_count: str | int | None = None,
    observe: bool = False,
    params: CoopParams | None = None,
    meeting: str = "close",
):
    """Wrap ``env`` with the cooperative FDI layer (see the module docstring for the manual).

    Returns a :class:`ParallelCooperativeFDI` for a parallel env, a :class:`GymCooperativeFDI`
    for a gym env; composable with ``ContinuousFDI`` in either order.
    """
    cls = ParallelCooperativeFDI if hasattr(env, "possible_agents") else GymCooperativeFDI
    return cls(env, sample_count=sample_count, observe=observe, params=params, meeting=meeting)


def find_diagnoser(env) -> CooperativeDiagnoser:
    """The ``CooperativeDiagnoser`` of the CooperativeFDI wrapper in ``env``'s wrapper stack."""
    layer = find_layer(env, CooperativeLayer)
    if layer is None:
        raise TypeError(f"expected an env wrapped in CooperativeFDI, got {env!r}")
    return layer.diagnoser
