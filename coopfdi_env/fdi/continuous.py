"""Layer 1 of the paper: continuous FDI per robot, with the virtual-bumper probe (sections 3.2, 3.4).

:class:`ContinuousDetector` owns a :class:`~coopfdi_env.fdi.bank.KalmanBank` for the whole team and
the decision state of every robot. It knows nothing of Gymnasium or PettingZoo; the env wrappers
call it like this every control step::

    u = det.command_override(u_cmd)      # the commands the robots must actually send (rad/s)
    y = plant_step(u)                    # measurements [phi_dot, w_right, w_left] per robot
    det.step(y, u)                       # or det.step(y, u, probe_request) with probe="policy"
    info = det.report(i)                 # per robot
"""

from __future__ import annotations

import numbers

import numpy as np

from coopfdi_env.sim.config import NoiseParams, RobotParams

from .bank import BACKENDS, KalmanBank, row_indices
from .models import HYPOTHESES, N_HYPOTHESES, BankParams, ModelSet, build_models

__all__ = [
    "PROBE_MODES", "PROBE_STATES", "PROBE_WHEELS", "RATE_CHANNEL", "WITHDRAW_REASONS", "ContinuousDetector",
    "continuous_report",
]  # fmt: skip

PROBE_MODES: tuple[str, ...] = ("off", "auto", "policy")
PROBE_STATES: tuple[str, ...] = ("idle", "running", "collision", "confirmed")
RATE_CHANNEL: tuple[str, ...] = ("used", "dropped")  # the report's "rate_channel"
WITHDRAW_REASONS: tuple[str, ...] = ("compass_faulty",)  # the report's "withdrawn_reason"
# Hypotheses a probe can test (H1..H5) and the wheels (right, left) whose command it reverses.
PROBE_WHEELS: dict[int, tuple[bool, bool]] = {
    1: (True, False),  # right_wheel_slip
    2: (False, True),  # left_wheel_slip
    3: (True, False),  # right_wheel_stuck
    4: (False, True),  # left_wheel_stuck
    5: (True, True),  # both_wheels_stuck
}
_FIRST_SENSOR_FAULT = 6  # H6, H7 (encoders) are never probed
_IDLE, _RUNNING, _COLLISION, _CONFIRMED = range(len(PROBE_STATES))
# _WHEELS[j]: the wheels (right, left) a probe of hypothesis j reverses (none for H0, H6, H7)
_WHEELS = np.zeros((N_HYPOTHESES, 2), dtype=bool)
for _j, _w in PROBE_WHEELS.items():
    _WHEELS[_j] = _w
# _COVERS[probed, j]: a probe of ``probed`` also tests fault j (1..5): it reversed every wheel j involves
_COVERS = np.array(
    [
        [j in PROBE_WHEELS and bool(np.all(_WHEELS[k] | ~_WHEELS[j])) for j in range(N_HYPOTHESES)]
        for k in range(N_HYPOTHESES)
    ]
)


class ContinuousDetector:
    """Continuous FDI for ``n_robots`` robots: the Kalman bank plus the paper's decisions.

    **Detection** (section 3.2): robot i is detected faulty when P(H0) < ``p_detect`` (P_DT) for
    ``detect_steps`` consecutive steps. **Isolation**: after detection (the same step included),
    fault j is isolated when P(H_j) > ``p_isolate`` (P_IS), j = 1..7.

    **Probe modes** (the virtual bumper of section 3.4):

    * ``"off"``: H1..H7 isolate directly (the paper's plain simulation setting).
    * ``"auto"``: a slip or stuck hypothesis (H1..H5) above P_IS after detection is not isolated;
      it starts a probe instead. The probe reverses the affected wheel(s) (both for
      ``both_wheels_stuck``) for ``probe_steps`` steps: each is held at the opposite of its last
      command before the probe, whatever the controller asks meanwhile (see
      :meth:`command_override`).
      If P(H0) climbs above ``p_recover`` during the window, the fault-like behaviour went away
      when the wheel turned the other way: outcome ``"collision"``, ``virtual_bumper`` True, and
      detection is re-armed (``detected`` False, the consecutive-step counter cleared). If the
      window ends without that and the most probable fault is still above P_IS and is one the
      reversal tested (the probed hypothesis, or another slip/stuck fault of the reversed
      wheel(s): a right-wheel probe tests H1 and H3, a both-wheel probe H1..H5), the fault
      stays: outcome ``"confirmed"``, that fault is isolated. Otherwise the probe was
      inconclusive: the state returns to ``"idle"`` and the usual rules go on (a new probe on
      the new leader, or an encoder fault isolated directly). This matters when a robot spins in
      place: H1 and H2 then predict nearly the same phi_dot, and the first probe may reverse the
      wrong wheel. Encoder faults (H6, H7) isolate without a probe.
    * ``"policy"``: the same probe, started only when ``probe_request[i]`` is True: at any time,
      also before detection, on the most probable of H1..H5. H1..H5 are never isolated without a
      confirming probe; H6 and H7 isolate as in ``"auto"``. A probe on a robot that showed no
      fault evidence (P(H0) never below P_DT during the window) cannot report a collision; if no
      fault exceeds P_IS at the end either, it ends inconclusive and the state returns to
      ``"idle"``. Requests while a probe runs, or after isolation, are ignored.

    **Start**: :meth:`reset` puts every robot at ``BankParams.initial_prior``, by default
    "nominal" (P(H0) = 1 - 7 floor): robots start healthy, which removes the start-up false
    alarms a uniform prior gives (see :class:`~coopfdi_env.fdi.models.BankParams`).

    **After isolation** the diagnosis latches until :meth:`reset`: faults in this benchmark are
    permanent and the benchmark scores the final diagnosis. Detection latches as well, except
    that a ``"collision"`` outcome re-arms it. The probe state ``"collision"`` (with
    ``virtual_bumper`` True) holds until the next probe starts; ``"confirmed"`` holds until reset.

    **A faulty compass** (beyond the paper; layer 2 tells, :meth:`drop_rate`): phi_dot is the
    compass's difference between steps, so a stuck compass reads no turn, which the bank takes for
    a slip. Once a robot's compass is known faulty its bank drops the rate channel
    (:meth:`KalmanBank.drop_rate`), and its layer-1 state starts again from the prior: a standing
    isolation is *withdrawn* (every isolation leans on phi_dot: a slip shows only there, and it is
    what tells a stuck wheel from its dead encoder), reported as ``withdrawn`` with
    ``withdrawn_reason`` ``"compass_faulty"``, and detection and the probe are re-armed. Without
    the rate the bank can still isolate both wheels stuck; the other faults stay unresolved.

    Per-robot results: :meth:`report` ``(i)``, or the team-wide properties ``probabilities``
    (n, 8), ``detected`` (n,), ``isolated`` (names or None), ``probe`` (states),
    ``virtual_bumper`` (n,). The decision thresholds, the probe window and ``p_recover`` live in
    :class:`~coopfdi_env.fdi.models.BankParams`.
    """

    def __init__(
        self,
        robot: RobotParams,
        dt_s: float,
        noise: NoiseParams,
        params: BankParams | None = None,
        n_robots: int = 3,
        backend: str = "numpy",
        probe: str = "off",
    ) -> None:
        if not isinstance(probe, str) or probe not in PROBE_MODES:
            raise ValueError(f"probe: expected one of {', '.join(PROBE_MODES)}, got {probe!r}")
        if not isinstance(backend, str) or backend not in BACKENDS:
            raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
        params = BankParams() if params is None else params
        self.models: ModelSet = build_models(robot, dt_s, noise, params)
        self.bank = KalmanBank(self.models, n_robots, backend)
        self.params = params
        self.probe_mode = probe
        self.n_robots = self.bank.n_robots
        self.reset()

    # ---- state ------------------------------------------------------------------------------

    def reset(self, robots: object = None) -> None:
        """Filters to their initial state, probabilities to ``initial_prior``, every decision cleared.

        ``robots`` (indices or a bool mask) resets only those robots, the others going on: in a
        batch of teams (``n_robots`` = teams x robots) a team whose episode ended starts again.
        """
        prior = self._prior()
        if robots is None:
            self.bank.reset(prior=prior)
            n = self.n_robots
            self._low_steps = np.zeros(n, dtype=np.int64)  # consecutive steps with P(H0) < P_DT
            self._detected = np.zeros(n, dtype=bool)
            self._isolated = np.zeros(n, dtype=np.int64)  # hypothesis index 1..7, 0 while none
            self._state = np.zeros(n, dtype=np.int64)  # index into PROBE_STATES
            self._bumper = np.zeros(n, dtype=bool)
            self._probe_hyp = np.zeros(n, dtype=np.int64)  # hypothesis under test while running
            self._probe_left = np.zeros(n, dtype=np.int64)  # steps left in the window
            self._probe_evidence = np.zeros(n, dtype=bool)  # P(H0) < P_DT seen at the start or during the window
            self._held = np.full((n, 2), np.nan)  # a running probe's held (right, left) commands, rad/s; NaN: free
            self._last_u = np.zeros((n, 2))  # each wheel's last nonzero command sent, rad/s
            self._withdrawn = np.zeros(n, dtype=np.int64)  # the isolation withdrawn (hypothesis 1..7), 0 none
            self._withdrawn_reason = np.full(n, -1, dtype=np.int64)  # index into WITHDRAW_REASONS, -1 none
            self.steps = 0
        else:
            self.bank.reset_rows(robots, prior=prior)
            rows = row_indices(robots, self.n_robots)
            for state in (
                self._low_steps,
                self._isolated,
                self._state,
                self._probe_hyp,
                self._probe_left,
                self._withdrawn,
            ):
                state[rows] = 0
            self._withdrawn_reason[rows] = -1
            for flag in (self._detected, self._bumper, self._probe_evidence):
                flag[rows] = False
            self._held[rows] = np.nan
            self._last_u[rows] = 0.0
        self._p = self.bank.probabilities

    def drop_rate(self, robots: object, reason: str = "compass_faulty") -> None:
        """The robots ``robots`` (bool mask (n,), or indices) stop using phi_dot from their next step
        on, for the rest of their episode: a standing isolation is withdrawn (``reason``, one of
        ``WITHDRAW_REASONS``) and their decisions and probabilities start again (the class
        docstring). Robots that dropped it before are unchanged, so the same mask may come every step."""
        if reason not in WITHDRAW_REASONS:
            raise ValueError(f"reason: expected one of {', '.join(WITHDRAW_REASONS)}, got {reason!r}")
        new = np.zeros(self.n_robots, dtype=bool)
        new[row_indices(robots, self.n_robots)] = True
        new &= ~self.bank.rate_free
        if not new.any():
            return
        self.bank.drop_rate(new)
        was = new & (self._isolated != 0)
        self._withdrawn[was] = self._isolated[was]
        self._withdrawn_reason[was] = WITHDRAW_REASONS.index(reason)
        for state in (self._low_steps, self._isolated, self._probe_hyp, self._probe_left):
            state[new] = 0
        self._state[new] = _IDLE
        for flag in (self._detected, self._bumper, self._probe_evidence):
            flag[new] = False
        self._held[new] = np.nan
        self.bank.restart_probabilities(new, self._prior())
        self._p = self.bank.probabilities

    def _prior(self) -> np.ndarray | None:
        if self.params.initial_prior != "nominal":
            return None
        prior = np.zeros(N_HYPOTHESES)
        prior[0] = 1.0  # floored by the bank: P(H0) = 1 - 7 floor
        return prior

    @property
    def rate_dropped(self) -> np.ndarray:
        """(n,) bool: the robots whose bank no longer uses phi_dot (:meth:`drop_rate`)."""
        return self.bank.rate_free

    def command_override(self, u_cmd: object, unit_rad_s: float = 1.0) -> np.ndarray:
        """The commands (n, 2) = [u_right, u_left] per robot to send this step.

        ``u_cmd`` unchanged, except on the wheel(s) of a running probe: for the whole window those
        are held at the opposite of their last nonzero command sent before the probe started,
        and at least ``BankParams.probe_min_speed_rad_s`` fast (backwards if the wheel was never
        commanded). The controller cannot undo the reversal, by commanding the wheel backwards
        (which a plain sign flip would turn forwards again) or by stopping it. ``u_cmd`` is in
        units of ``unit_rad_s`` rad/s: 1 (default) for rad/s, the unit of :meth:`step`'s
        ``u_sent``; the robot's ``max_wheel_speed_rad_s`` for the envs' normalised actions.
        Returns a new array; ``u_cmd`` is not modified.
        """
        u = np.array(u_cmd, dtype=float)
        if u.shape != (self.n_robots, 2):
            raise ValueError(f"u_cmd: expected shape ({self.n_robots}, 2) = [u_right, u_left], got {u.shape}")
        if (
            type(unit_rad_s) is not float and (isinstance(unit_rad_s, bool) or not isinstance(unit_rad_s, numbers.Real))
        ) or not unit_rad_s > 0.0:
            raise ValueError(f"unit_rad_s: expected a real number > 0, got {unit_rad_s!r}")
        if (self._state == _RUNNING).any():
            held = self._held / unit_rad_s
            u = np.where(np.isnan(held), u, held)
        return u

    def step(self, y: object, u_sent: object, probe_request: object = None) -> None:
        """Advance one step: ``y`` (n, 3) measured after the commands ``u_sent`` (n, 2) were applied.

        ``probe_request`` (bool (n,) or None) is used in ``probe="policy"`` mode only.
        """
        requests = self._check_requests(probe_request)
        p = self.bank.update(y, u_sent)  # checks the shapes
        self._p = p
        u = np.asarray(u_sent, dtype=float)
        np.copyto(self._last_u, u, where=u != 0.0)
        self._decide(p, requests)
        self.steps += 1

    def _check_requests(self, probe_request: object) -> np.ndarray | None:
        if probe_request is None:
            return None
        req = np.asarray(probe_request)
        if req.shape != (self.n_robots,):
            raise ValueError(f"probe_request: expected a bool array of shape ({self.n_robots},), got shape {req.shape}")
        if req.dtype != bool:
            raise TypeError(f"probe_request: expected a bool array, got dtype {req.dtype}")
        return req if self.probe_mode == "policy" else None

    # ---- decisions (sections 3.2 and 3.4) ---------------------------------------------------

    def _decide(self, p: np.ndarray, requests: np.ndarray | None) -> None:
        """Every robot's decisions for this step, as array operations over the robots (a robot's
        outcome depends on its own row only, so a batch of teams decides as each team alone)."""
        prm = self.params
        p0 = p[:, 0]
        low = p0 < prm.p_detect
        self._low_steps = np.where(low, self._low_steps + 1, 0)
        live = self._isolated == 0  # a diagnosis latches
        self._detected |= live & (self._low_steps >= prm.detect_steps)
        running = live & (self._state == _RUNNING)
        if running.any():
            self._probe_step(p, low, running)
        rest = live & ~running
        if requests is not None and self.probe_mode == "policy":
            asked = rest & requests
            if asked.any():  # a probe on the most probable slip or stuck hypothesis, at any time
                self._start_probe(asked, np.argmax(p[:, 1:_FIRST_SENSOR_FAULT], axis=1) + 1, low)
            rest &= ~asked
        waiting = rest & self._detected
        if not waiting.any():
            return
        j = np.argmax(p[:, 1:], axis=1) + 1  # the most probable fault, the first of equals
        over = waiting & (p[np.arange(self.n_robots), j] > prm.p_isolate)
        isolate = over if self.probe_mode == "off" else over & (j >= _FIRST_SENSOR_FAULT)
        self._isolated[isolate] = j[isolate]
        if self.probe_mode == "auto":
            probe = over & (j < _FIRST_SENSOR_FAULT)
            if probe.any():
                self._start_probe(probe, j, low)
        # "policy": H1..H5 wait for a probe request

    def _probe_step(self, p: np.ndarray, low: np.ndarray, running: np.ndarray) -> None:
        """The running probes: a collision when P(H0) recovers after fault evidence, else one step
        less in the window; at its end the fault is confirmed if it stayed and the reversal tested it."""
        prm = self.params
        self._probe_evidence |= running & low
        collision = running & self._probe_evidence & (p[:, 0] > prm.p_recover)
        if collision.any():  # the fault went away when the wheel turned the other way
            self._end_probe(collision, _COLLISION)
            self._bumper |= collision
            self._detected &= ~collision
            self._low_steps[collision] = 0
        going = running & ~collision
        self._probe_left[going] -= 1
        ending = going & (self._probe_left <= 0)
        if not ending.any():
            return
        j = np.argmax(p[:, 1:], axis=1) + 1
        stayed = ending & (p[np.arange(self.n_robots), j] > prm.p_isolate) & _COVERS[self._probe_hyp, j]
        self._end_probe(stayed, _CONFIRMED)
        self._isolated[stayed] = j[stayed]
        self._detected |= stayed
        self._end_probe(ending & ~stayed, _IDLE)  # inconclusive: no fault stands out, or one not tested

    def _start_probe(self, robots: np.ndarray, j: np.ndarray, low: np.ndarray) -> None:
        """Probes on hypotheses ``j`` for the ``robots`` (mask): each reversed wheel held at the
        opposite of its last nonzero command, at least ``probe_min_speed_rad_s`` fast."""
        self._state[robots] = _RUNNING
        self._bumper[robots] = False
        self._probe_hyp[robots] = j[robots]
        self._probe_left[robots] = self.params.probe_steps
        self._probe_evidence[robots] = low[robots]
        last = np.where(np.isfinite(self._last_u), self._last_u, 0.0)
        speed = np.maximum(np.abs(last), self.params.probe_min_speed_rad_s)
        held = np.where(last < 0.0, speed, -speed)
        self._held[robots] = np.where(_WHEELS[j[robots]], held[robots], np.nan)

    def _end_probe(self, robots: np.ndarray, outcome: int) -> None:
        self._state[robots] = outcome
        self._probe_left[robots] = 0
        self._held[robots] = np.nan

    # ---- results ----------------------------------------------------------------------------

    def report(self, i: int) -> dict:
        """Robot ``i``'s layer-1 result, fresh objects every call::

        {"probabilities": [8 floats, H0..H7], "detected": bool, "isolated": name or None,
         "probe": "idle" | "running" | "collision" | "confirmed", "virtual_bumper": bool,
         "rate_channel": "used" | "dropped", "withdrawn": name or None,
         "withdrawn_reason": None | "compass_faulty"}

        ``withdrawn``: the isolation :meth:`drop_rate` withdrew (the class docstring).
        """
        if type(i) is not int and (isinstance(i, bool) or not isinstance(i, numbers.Integral)):
            raise TypeError(f"i: expected a robot index (int), got {type(i).__name__} {i!r}")
        if not 0 <= i < self.n_robots:
            raise ValueError(f"i: expected a robot index in 0..{self.n_robots - 1}, got {i!r}")
        return continuous_report(
            self._p[i], self._detected[i], self._isolated[i], self._state[i], self._bumper[i],
            self.bank._rate_free[i], self._withdrawn[i], self._withdrawn_reason[i],
        )  # fmt: skip

    @property
    def probabilities(self) -> np.ndarray:
        """P(H0..H7) per robot, (n, 8), a copy."""
        return np.array(self._p, dtype=float).reshape(self.n_robots, N_HYPOTHESES)

    @property
    def detected(self) -> np.ndarray:
        return self._detected.copy()

    @property
    def isolated(self) -> tuple[str | None, ...]:
        return tuple(None if j == 0 else HYPOTHESES[j] for j in self._isolated.tolist())

    @property
    def withdrawn_index(self) -> np.ndarray:
        """(n,) int: the isolation :meth:`drop_rate` withdrew, hypothesis 1..7, 0 none."""
        return self._withdrawn.copy()

    @property
    def withdrawn_reason_index(self) -> np.ndarray:
        """(n,) int: why, an index into ``WITHDRAW_REASONS``, -1 none."""
        return self._withdrawn_reason.copy()

    @property
    def isolated_index(self) -> np.ndarray:
        """(n,) int: the isolated hypothesis 1..7 per robot, 0 while none is."""
        return self._isolated.copy()

    @property
    def probe(self) -> tuple[str, ...]:
        """Probe state per robot: ``"idle"``, ``"running"``, ``"collision"`` or ``"confirmed"``."""
        return tuple(PROBE_STATES[k] for k in self._state.tolist())

    @property
    def probe_index(self) -> np.ndarray:
        """(n,) int: the probe state per robot, an index into ``PROBE_STATES``."""
        return self._state.copy()

    @property
    def virtual_bumper(self) -> np.ndarray:
        return self._bumper.copy()

    @property
    def probing(self) -> np.ndarray:
        """(n,) bool: a probe is running (its wheel(s) held reversed)."""
        return self._state == _RUNNING


def continuous_report(
    probabilities, detected, isolated, probe, virtual_bumper, rate_dropped, withdrawn, reason
) -> dict:
    """One robot's layer-1 report (``ContinuousDetector.report``'s dict) from its array entries:
    ``probabilities`` (8,) (an array, or a list of Python floats), ``isolated`` and ``withdrawn`` hypothesis indices (0: none), ``probe`` an
    index into ``PROBE_STATES``, ``reason`` into ``WITHDRAW_REASONS`` (-1: none); the batched env's
    infos and the detector's own state both give these."""
    j, w, why = int(isolated), int(withdrawn), int(reason)
    return {
        "probabilities": probabilities.tolist() if isinstance(probabilities, np.ndarray) else list(probabilities),
        "detected": bool(detected),
        "isolated": None if j == 0 else HYPOTHESES[j],
        "probe": PROBE_STATES[int(probe)],
        "virtual_bumper": bool(virtual_bumper),
        "rate_channel": RATE_CHANNEL[int(rate_dropped)],
        "withdrawn": None if w == 0 else HYPOTHESES[w],
        "withdrawn_reason": None if why < 0 else WITHDRAW_REASONS[why],
    }
