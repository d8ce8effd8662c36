"""Choosers for the option layer (``coopfdi_env.task.options``): options at random, and the oracle.

Both are ``chooser(features, policy) -> choices`` for :class:`~coopfdi_env.task.options.OptionPolicy`,
so ``coopfdi evaluate`` runs them on the task's parallel env through the same driver as the
option env (``--policy options-random``, ``--policy oracle``). Both choose every 0.5 s
(``EVALUATED_PARAMS``, ``decision_steps=5``), as they did when their figures in the README and
docs/options.md were measured; the option layer's default, and ppo-baseline's, is 1 s.

* :class:`RandomChooser`: each robot's option uniform among the seven at every decision; the
  learned policy's "choices made at random" row.
* :class:`OracleChooser`: privileged, it reads the faults from the env's ground truth (no FDI
  layer ever does): the ceiling of active diagnosis with these options in a 30 s episode. Per
  decision, per robot:

  - an active slip or stuck wheel (H1..H5) not yet confirmed: ``probe`` once layer 1 alarms
    (P(H0) < 0.01 with a fault the probe tests most probable) and while the probe runs, else
    ``excite``;
  - an active dead encoder (H6, H7) not yet isolated: ``excite``, or ``probe`` while layer 1
    alarms on a slip or stuck wheel (the probe tells a dead encoder from a stuck wheel);
  - otherwise its part in the team's sensor work: the robot with the earliest-begun active
    sensor fault whose kind layer 2 has not named (not yet ``faulty``, or ``faulty`` but not
    sized: layer 2's report, read through the env) (the subject) meets its peers in turn, each
    one it has not met since the onset (a peer with an undiagnosed wheel fault last, one the team's
    picture does not place next to last), then again
    the one met longest ago (while its sonar asks for tests at the sizing gap, the nearest by the
    team's picture, met or not); that
    partner meets it; every other robot ``rock``\\ s in place. With
    no such subject (before any onset, or all found), the pairs take turns by the clock as in
    ``HuddlePolicy`` (slots of 4 s), so that the team is together when a sensor fault begins.
"""

from __future__ import annotations

import math

import numpy as np

from agents.scripted import P_DETECT
from coopfdi_env.control.huddle import HuddleParams, round_robin
from coopfdi_env.fdi.models import BankParams
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, SENSOR_FAULTS
from coopfdi_env.task.options import EXCITE, MEET, PROBE, ROCK, OptionParams, OptionPolicy, option_names
from coopfdi_env.wrappers import find_diagnoser

__all__ = ["RandomChooser", "OracleChooser", "make_option_policy", "OPTION_POLICIES", "EVALUATED_PARAMS"]

P_ISOLATE = BankParams().p_isolate  # layer 1's isolation threshold P_IS (0.99)
ENCODER = {f for f in ACTUATOR_FAULTS if "encoder" in f}
WHEEL = set(ACTUATOR_FAULTS) - ENCODER  # the slips and stuck wheels: H1..H5, the faults the probe tests
SENSOR = set(SENSOR_FAULTS)


class RandomChooser:
    """Every robot's option uniform at random, at every decision. Deterministic given ``reset(seed)``."""

    def __init__(self, n_options: int, seed: int = 0):
        self.n_options = int(n_options)
        self.reset(seed)

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng([int(seed), 0x0971])

    def __call__(self, features: np.ndarray, policy: OptionPolicy) -> np.ndarray:
        return self.rng.integers(0, self.n_options, size=len(features))


class OracleChooser:
    """The privileged scheduler (see the module docstring); ``env`` is the task env it reads the truth of."""

    def __init__(self, env):
        self.sim = env.unwrapped.sim
        self.diagnoser = find_diagnoser(env)
        self.rounds = round_robin(self.sim.n)
        self.slot_steps = HuddleParams().slot_steps

    def __call__(self, features: np.ndarray, policy: OptionPolicy) -> np.ndarray:
        sim, drv = self.sim, policy.driver
        readings = drv.readings  # the team's, by name (coopfdi_env.task.readings)
        n = sim.n
        choices = np.full(n, ROCK, dtype=np.int64)
        pending = {}  # robots with work of their own, and the undiagnosed wheels
        subjects = []
        for i in range(n):
            fault = sim.active_fault(i)
            p = readings.probabilities[i]
            running, confirmed = readings.probe_running[i], readings.probe_confirmed[i]
            if fault in WHEEL and not confirmed:
                lead = int(np.argmax(p[1:])) + 1
                alarm = p[0] < P_DETECT and lead <= 5
                pending[i] = PROBE if (alarm or running) else EXCITE
            elif fault in ENCODER and p[6:8].max() < P_ISOLATE:  # a probe tells it from a stuck wheel
                lead = int(np.argmax(p[1:])) + 1
                pending[i] = PROBE if (running or (p[0] < P_DETECT and lead <= 5)) else EXCITE
            elif fault in SENSOR:
                sensor = fault.split("_")[0]
                if self.diagnoser.report(i)[sensor]["kind"] is None:  # not found, or found but not sized
                    onset = next(s.onset_s for s in sim.faults if s.robot == i)
                    subjects.append((onset, i))
        for i, c in pending.items():
            choices[i] = c
        if not subjects:  # nothing to test now: the pairs take turns by the clock, so the team stays together
            for a, b in self.rounds[(drv.step // self.slot_steps) % len(self.rounds)]:
                for i, j in ((a, b), (b, a)):
                    if i not in pending:
                        choices[i] = MEET + drv.peer_order[i].index(j)
        else:
            onset_s, a = min(subjects)
            onset_step = int(np.ceil(onset_s / sim.dt_s - 1e-9))
            peers = drv.peer_order[a]

            sizing = drv.motion.sizing_left[a] > 0  # found, its sonar clipped: tests at the sizing gap next

            def rank(j: int) -> tuple:
                met_after = drv.met_step[a, j] >= onset_step
                if sizing:  # the nearest by the team's picture
                    where = drv.motion.picture.locate(a, j)
                    return (j in pending, math.inf if where is None else where[1])
                placed = drv.motion.picture.locate(a, j, drv.motion.p.located_steps) is not None
                return (met_after, j in pending, not placed, drv.met_step[a, j])

            j = min(peers, key=rank)
            choices[a] = MEET + peers.index(j)
            if j not in pending:
                choices[j] = MEET + drv.peer_order[j].index(a)
        return choices


OPTION_POLICIES = ("options-random", "oracle")
# The option layer as options-random and the oracle were evaluated (the README's and docs/options.md's
# figures): a decision every 0.5 s, OptionParams' default until the default became the shipped model's 1 s.
EVALUATED_PARAMS = OptionParams(decision_steps=5)


def make_option_policy(spec: str, env, seed: int = 0) -> OptionPolicy:
    """``options-random`` or ``oracle`` as a policy of the task's parallel env ``env``, on the option
    layer of ``EVALUATED_PARAMS``."""
    n = len(env.possible_agents)
    if spec == "options-random":
        chooser = RandomChooser(len(option_names(n)), seed=seed)
    elif spec == "oracle":
        chooser = OracleChooser(env)
    else:
        raise ValueError(f"option policy: expected one of {', '.join(OPTION_POLICIES)}, got {spec!r}")
    policy = OptionPolicy(chooser, n, params=EVALUATED_PARAMS, seed=seed)
    policy.name = spec
    return policy
