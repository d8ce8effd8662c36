"""The option layer's driver: options, their settings, the decision-level observation, and
:class:`OptionDriver`, which turns each robot's option into wheel commands and probe requests step
by step. The manual, with the options and the observation's entries, is
:mod:`coopfdi_env.task.options`, which exports these names. The driver's input is the team's
:class:`~coopfdi_env.task.readings.TeamReadings` (named arrays), not the task's observation rows."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from coopfdi_env._checks import positive_fields
from coopfdi_env.control.huddle import HuddlePolicy
from coopfdi_env.control.steering import one_wheel

from .env import MAX_CYCLES, capability_of, slices_of
from .readings import PROBE_CONFIRMED, PROBE_RUNNING, STATUS_FAULTY, STATUS_SUSPECT, TeamReadings

__all__ = [
    "OPTIONS",
    "OptionParams",
    "OptionDriver",
    "option_names",
    "option_obs_layout",
    "decision_space",
    "HOLD",
    "EXPLORE",
    "EXCITE",
    "ROCK",
    "PROBE",
    "MEET",
]

HOLD, EXPLORE, EXCITE, ROCK, PROBE = range(5)  # then MEET + k - 1 for peer k = 1 .. n - 1
MEET = 5
_WORKS_A_WHEEL = (EXCITE, ROCK, PROBE)  # options that drive the wheels to excite them, not to go somewhere
_EYE4 = np.eye(4)  # one-hot rows of a layer-2 status (4 values) and of layer 1's probe state (4)


def option_names(n_robots: int = 3) -> tuple[str, ...]:
    """The options of a robot in a team of ``n_robots``: the five behaviours, then ``meet_k`` per peer."""
    return ("hold", "explore", "excite", "rock", "probe") + tuple(f"meet_{k}" for k in range(1, n_robots))


OPTIONS = option_names(3)


@dataclass(frozen=True)
class OptionParams:
    """The option layer's settings (steps are control steps of 0.1 s). The defaults are the shipped
    model's configuration (section ``coopfdi_options`` of ``agents/hyperparams/ppo.yml``)."""

    decision_steps: int = 10
    """Control steps per decision (1 s: docs/options.md has why, and what 0.5 s gave)."""
    excite_speed: float = 1.0
    """Wheel command of ``excite`` (the scripted policy's investigation speed)."""
    clear_m: float = 0.6
    """``excite`` turns from ahead to back when the sonar reads less than this."""
    clear_margin_m: float = 0.3
    """... and from back to ahead once it reads at least ``clear_m`` plus this."""
    excite_hold_steps: int = 10
    """``excite`` keeps a direction at least this many control steps (ahead: while the sonar reads
    at least ``clear_m / 2``), so that the wheels run long enough after a reversal for layer 1 to
    tell a stuck wheel, which turns the robot, from a dead encoder, which does not."""
    probe_speed: float = 0.5
    """Wheel command ahead while a probe runs (the scripted policy's)."""
    alarm_p: float = 0.01
    """``probe`` asks for the probe (none running or confirmed) once P(H0) has been below this
    (layer 1's detection threshold P_DT) for ``alarm_steps`` control steps in a row, with a fault
    the probe tests (H1..H5) the most probable, at least ``lead_p`` (:meth:`OptionDriver.alarmed`);
    the action mask allows ``probe`` then only."""
    alarm_steps: int = 3
    """See ``alarm_p`` (the scripted policy's probe rule counts the same three steps)."""
    lead_p: float = 0.9
    """``probe`` asks for the probe only once the most probable fault has at least this probability."""

    def __post_init__(self) -> None:
        positive_fields(self)
        for name in ("excite_speed", "probe_speed"):
            if getattr(self, name) > 1:
                raise ValueError(f"OptionParams.{name}: expected a wheel command <= 1, got {getattr(self, name)!r}")
        for name in ("alarm_p", "lead_p"):
            if getattr(self, name) >= 1:
                raise ValueError(f"OptionParams.{name}: expected a probability < 1, got {getattr(self, name)!r}")


def option_obs_layout(n_robots: int = 3) -> dict[str, slice]:
    """Where each part of a robot's decision-level observation lies (see the module docstring)."""
    if isinstance(n_robots, bool) or not isinstance(n_robots, numbers.Integral) or n_robots < 2:
        raise ValueError(f"n_robots: expected an int >= 2 (a team), got {n_robots!r}")
    n, peers = int(n_robots), int(n_robots) - 1
    pairs = n * (n - 1) // 2
    sizes = [
        ("log_p", 8),
        ("probe", 4),
        ("statuses", 8 * n),
        ("since_met", pairs),
        ("met_since_suspect", pairs),
        ("peers", 2 * peers),
        ("time_left", 1),
        ("agent", n),
        ("option", 5 + peers),
        ("option_age", 1),
        ("peer_options", 4 * peers),
        ("capability", 3 * n),
        ("sizing", n),
        ("located", 2 * peers),
    ]
    return slices_of(sizes)


def decision_space(n_robots: int = 3) -> spaces.Box:
    """A robot's decision-level observation space (bounds per :func:`option_obs_layout`)."""
    lay = option_obs_layout(n_robots)
    dim = lay["all"].stop
    low = np.zeros(dim, np.float32)
    low[lay["log_p"]] = -1.0
    high = np.ones(dim, np.float32)
    high[lay["log_p"]] = 0.0
    return spaces.Box(low, high, dtype=np.float32)


class OptionDriver:
    """A team's options, step by step: ``observe(readings)``, ``features()``, ``choose(c)``, ``actions()``.

    ``observe`` takes the team's :class:`~coopfdi_env.task.readings.TeamReadings` of each control
    step (``TeamReadings.from_task_obs`` of the task's observations, after ``reset`` and after every
    ``step``; the last ones stay in ``readings``), ``features`` gives the decision-level
    observations ``(n, d)`` from them, ``choose`` sets each robot's option (ints in
    ``range(len(options))``), ``actions`` gives the task's action dict for the last readings.
    Deterministic given ``reset(seed)``.
    """

    def __init__(
        self,
        n_agents: int = 3,
        params: OptionParams | None = None,
        *,
        memory_steps: int = 300,
        max_cycles: int = MAX_CYCLES,
        camera_range_m: float = 3.0,
        seed: int = 0,
    ):
        params = OptionParams() if params is None else params
        if not isinstance(params, OptionParams):
            raise TypeError(f"params: expected an OptionParams or None, got {type(params).__name__}")
        self.p, self.n = params, int(n_agents)
        self.names = option_names(self.n)
        self.layout = option_obs_layout(self.n)
        self.memory_steps, self.max_cycles, self.camera_range_m = int(memory_steps), int(max_cycles), camera_range_m
        self.motion = HuddlePolicy(self.n, seed=seed)  # approach, face, rock; its WanderPolicy explores
        # the pairs in each robot's relative order: (self, peer 1), (self, peer 2), ..., (peer 1, peer 2), ...
        n = self.n
        rel = [[(i + k) % n for k in range(n)] for i in range(n)]
        self.peer_order = [r[1:] for r in rel]
        self.pair_rows = [[(r[a], r[b]) for a in range(n) for b in range(a + 1, n)] for r in rel]
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        """A new episode (every robot on ``hold``); an int ``seed`` restarts the generators."""
        self.motion.reset(seed)
        n = self.n
        self.option = np.full(n, HOLD, dtype=np.int64)
        self.age = np.zeros(n, dtype=np.int64)
        self.step = -1  # control steps observed so far, minus one
        self.met_step = np.full((n, n), -(10**9), dtype=np.int64)  # last completed meeting of each pair
        self.suspect_step = -(10**9)  # the latest step a status turned suspect
        self.suspects = (False,) * (2 * n)  # per robot (sonar, compass): its layer-2 status is suspect
        self.low_steps = [0] * n  # per robot: control steps in a row with P(H0) below alarm_p
        self._backing = [False] * n  # per robot: excite drives back (clear_m, clear_margin_m)
        self._held = [0] * n  # per robot: control steps excite has kept its direction
        self.readings: TeamReadings | None = None  # the last control step's
        self._sent: np.ndarray | None = None  # the last action rows, for the team's odometry

    # ---------------------------------------------------------------- per control step
    def observe(self, readings: TeamReadings) -> None:
        """Take the team's readings of a control step."""
        if not isinstance(readings, TeamReadings):
            raise TypeError(
                "readings: expected a TeamReadings (TeamReadings.from_task_obs(observations)), "
                f"got {type(readings).__name__}"
            )
        if readings.probe.shape != (self.n,):
            raise ValueError(f"readings: expected those of one team of {self.n} robots, got {readings.probe.shape}")
        self.readings = readings
        self.step += 1
        # the per-robot logic below reads Python numbers (lists), not array entries
        status = readings.status.tolist()
        suspects = tuple(v == STATUS_SUSPECT for r in status for v in r)
        if any(now and not before for now, before in zip(suspects, self.suspects)):  # a status newly suspect
            self.suspect_step = self.step
        self.suspects = suspects
        self._sonar = readings.sonar_m.tolist()
        self._probabilities = readings.probabilities.tolist()
        untrusted = (STATUS_SUSPECT, STATUS_FAULTY)  # readings.capability(i), from the lists above
        self._capability = [capability_of(r[0] not in untrusted, p) for r, p in zip(status, self._probabilities)]
        self.motion.observe_team(readings.core, self._capability, self._sent)
        self._core = self.motion.rows  # readings.core as lists (the motion's copy)
        for i, met in enumerate(readings.met_now.tolist()):
            for k, now in enumerate(met):
                if now:  # a meeting of i and its peer k completed now
                    j = self.peer_order[i][k]
                    self.met_step[i, j] = self.met_step[j, i] = self.step
                    self.motion.completed(i, j, self._core[i])
        probe = readings.probe.tolist()
        self._running = [v == PROBE_RUNNING for v in probe]
        self._confirmed = [v == PROBE_CONFIRMED for v in probe]
        self.low_steps = [k + 1 if p[0] < self.p.alarm_p else 0 for k, p in zip(self.low_steps, self._probabilities)]
        self.peers = [self.motion.observe(i, core) for i, core in enumerate(self._core)]

    def features(self) -> np.ndarray:
        """The decision-level observations ``(n, d)`` float32 of the last observed step."""
        r = self.readings
        if r is None:
            raise RuntimeError("features() before observe(): reset the env first")
        lay, n = self.layout, self.n
        motion = self.motion
        located_steps = motion.p.located_steps
        out = np.zeros((n, lay["all"].stop), dtype=np.float32)
        status = _EYE4[r.status].reshape(n, -1)  # each robot's sonar and compass status, one-hot
        visible, ranges = r.peer_visible.tolist(), r.peer_range_m.tolist()
        any_suspect = any(self.suspects)
        for i in range(n):
            row = out[i]
            p = r.probabilities[i]
            row[lay["log_p"]] = np.maximum(np.log10(np.maximum(p, 1e-300)) / 10.0, -1.0)
            row[lay["probe"]] = _EYE4[r.probe[i]]
            row[lay["statuses"]] = np.concatenate([status[j] for j in [i, *self.peer_order[i]]])
            pairs = self.pair_rows[i]
            since = [(self.step - self.met_step[a, b]) / self.memory_steps for a, b in pairs]
            row[lay["since_met"]] = np.clip(since, 0.0, 1.0)
            row[lay["met_since_suspect"]] = [
                1.0 if any_suspect and self.met_step[a, b] >= self.suspect_step else 0.0 for a, b in pairs
            ]
            row[lay["peers"]] = np.ravel(
                [(1.0, min(1.0, d / self.camera_range_m)) if s else (0.0, 0.0) for s, d in zip(visible[i], ranges[i])]
            )
            row[lay["time_left"]] = max(0.0, 1.0 - self.step / self.max_cycles)
            row[lay["agent"].start + i] = 1.0
            row[lay["option"].start + int(self.option[i])] = 1.0
            row[lay["option_age"]] = min(1.0, self.age[i] / self.memory_steps)
            order = [i, *self.peer_order[i]]
            po = lay["peer_options"].start
            for k, j in enumerate(self.peer_order[i]):
                row[po + 4 * k + self._relation(j, i)] = 1.0
            cap = lay["capability"].start
            for k, j in enumerate(order):
                c = self._capability[j]
                row[cap + 3 * k : cap + 3 * k + 3] = (c.sonar, c.drives, c.turns)
            row[lay["sizing"]] = [1.0 if motion.sizing_left[j] > 0 else 0.0 for j in order]
            loc = lay["located"].start
            for k, j in enumerate(self.peer_order[i]):
                where = motion.picture.locate(i, j, located_steps)
                if where is None:
                    row[loc + 2 * k : loc + 2 * k + 2] = (0.0, 1.0)
                else:
                    row[loc + 2 * k : loc + 2 * k + 2] = (1.0, min(1.0, where[1] / self.camera_range_m))
        return out

    def _relation(self, j: int, i: int) -> int:
        """What robot j runs, seen from robot i: 0 meets i, 1 meets another, 2 works a wheel, 3 holds or explores."""
        opt = int(self.option[j])
        if opt >= MEET:
            return 0 if self.peer_order[j][opt - MEET] == i else 1
        return 2 if opt in _WORKS_A_WHEEL else 3

    def alarmed(self, i: int) -> bool:
        """Robot i's layer 1 has alarmed for ``alarm_steps`` control steps on a fault the probe
        tests, and names it clearly: P(H0) < ``alarm_p`` all that time, the most probable fault
        one of H1..H5 and at least ``lead_p`` (a robot that spun in place leaves H1 and H2 near
        equal, and a probe then reverses a wheel at random)."""
        p = self._probabilities[i]
        lead = max(range(1, 8), key=lambda h: p[h])  # the first of equals, as argmax
        return self.low_steps[i] >= self.p.alarm_steps and lead <= 5 and p[lead] >= self.p.lead_p

    def action_masks(self) -> np.ndarray:
        """Which options each robot may choose now, ``(n, n_options)`` int8 (see the module docstring)."""
        if self.readings is None:
            raise RuntimeError("action_masks() before observe(): reset the env first")
        out = np.ones((self.n, len(self.names)), dtype=np.int8)
        for i in range(self.n):
            running, confirmed = self._running[i], self._confirmed[i]
            if running:
                out[i] = 0
                out[i, PROBE] = 1
            else:
                out[i, PROBE] = not confirmed and self.alarmed(i)
        return out

    def choose(self, choices) -> None:
        """Set each robot's option: ``choices`` a sequence of ``n`` ints in ``range(len(self.names))``."""
        c = self.check(choices)
        self.age = np.where(c == self.option, self.age, 0)
        self.option = c

    def check(self, choices) -> np.ndarray:
        """``choices`` as validated option indices (int64), or a ``ValueError`` naming what was expected."""
        c = np.asarray(choices)
        if c.shape != (self.n,) or not np.issubdtype(c.dtype, np.integer):
            if c.shape == (self.n,) and np.issubdtype(c.dtype, np.floating) and np.all(c == np.round(c)):
                c = c.astype(np.int64)  # whole floats, as some vector wrappers hand Discrete actions back
            else:
                raise ValueError(
                    f"choices: expected {self.n} ints in [0, {len(self.names)}) (one option per robot), got {choices!r}"
                )
        if np.any((c < 0) | (c >= len(self.names))):
            raise ValueError(
                f"choices: expected ints in [0, {len(self.names)}) ({', '.join(self.names)}), got {c.tolist()}"
            )
        return c.astype(np.int64)

    def actions(self) -> dict[str, np.ndarray]:
        """The task's actions (wheels, probe request) for the last observed step, per robot."""
        return {f"robot_{i}": row for i, row in enumerate(self.action_rows())}

    def action_rows(self) -> np.ndarray:
        """:meth:`actions` as rows ``(n, 3)`` float32, robot i in row i."""
        if self.readings is None:
            raise RuntimeError("actions() before observe(): reset the env first")
        p = self.p
        out = []
        for i, (opt, core) in enumerate(zip(self.option.tolist(), self._core)):
            running, confirmed, sonar = self._running[i], self._confirmed[i], self._sonar[i]
            probe = -1.0
            if opt == HOLD:
                wheels = np.zeros(2)
            elif opt == EXPLORE:
                wheels = self.motion.wander.act(i, core, self.motion.sonar_ok(i))
            elif opt == EXCITE:
                wheels = self._excite(i, sonar)
            elif opt == ROCK:
                wheels = self.motion.rock(i)
            elif opt == PROBE:
                if running or confirmed:
                    wheels = np.array([p.probe_speed, p.probe_speed])
                elif self.alarmed(i) and self._clear_ahead(i, sonar):
                    probe = 1.0
                    wheels = np.array([p.probe_speed, p.probe_speed])
                else:  # investigate: straight and hard, so that the alarm names the wheel
                    wheels = self._excite(i, sonar)
            else:
                j = self.peer_order[i][opt - MEET]
                wheels = self.motion.toward(i, j, self.peers[i], core)
            if opt != PROBE and not running:  # no probe running: a stuck wheel steers with the other
                wheels = one_wheel(wheels, self._probabilities[i])
            out.append((wheels[0], wheels[1], probe))
        self.age += 1
        self._sent = np.array(out, dtype=np.float32)
        return self._sent.copy()

    def _clear_ahead(self, i: int, sonar: float) -> bool:
        """Robot i may start a probe: the slips (H1, H2) hold under half of layer 1's probability (an
        alarmed robot then leads with a stuck wheel), or its sonar reads at least ``clear_m / 2``, or
        is not trusted. A robot pressed against a pillar reads like a slip; the
        probe, which drives ahead with a wheel reversed, would then confirm it, so ``probe`` backs off
        first (as ``excite``). A stuck wheel is probed where it is (both stuck: it cannot back off)."""
        p = self._probabilities[i]
        return p[1] + p[2] < 0.5 or sonar >= self.p.clear_m / 2 or not self.motion.sonar_ok(i)

    def _excite(self, i: int, sonar: float) -> np.ndarray:
        """Robot i's wheels in ``excite``: both at ``excite_speed``, ahead or back. It starts back
        when the sonar reads under ``clear_m``; a direction is kept ``excite_hold_steps``, then it
        turns back under ``clear_m`` and ahead again from ``clear_m + clear_margin_m``; ahead turns
        back at once under ``clear_m / 2``."""
        p = self.p
        if self.age[i] == 0:  # the option starts now: ahead unless the sonar says otherwise
            self._backing[i], self._held[i] = sonar < p.clear_m, 0
        elif self._backing[i]:
            if self._held[i] >= p.excite_hold_steps and sonar >= p.clear_m + p.clear_margin_m:
                self._backing[i], self._held[i] = False, 0
        elif sonar < p.clear_m / 2 or (self._held[i] >= p.excite_hold_steps and sonar < p.clear_m):
            self._backing[i], self._held[i] = True, 0
        self._held[i] += 1
        v = -p.excite_speed if self._backing[i] else p.excite_speed
        return np.array([v, v])
