"""``TeamSim``: one team's episode, the view of a batch of one that the envs adapt; ``TeamView``: team k of any batch.

``TeamSim`` knows nothing of Gymnasium or PettingZoo; the envs in ``envs.py`` are adapters over
it. It is team 0 of a :class:`~coopfdi_env.sim.batched.BatchSim` of E = 1 in exact seed mode
(a :class:`TeamView` that owns its batch and steps it):
the same code steps one team and a batch of them, so a scalar env's episode is team k's of a
batch reset with the same seed, bit for bit. One control step (dt = 0.1 s by default, as in the
paper): wheel commands -> actuator faults -> plant -> true state -> sensors (noise, then sensor
faults) -> readings.

Seeding: ``reset`` takes the episode's seed, from which five independent generators are spawned
(:mod:`~coopfdi_env.sim.episode`), for the arena layout, the start poses, the fault schedule, the
sensor noise and the camera's range noise. So a wrapper that draws random numbers of its own
cannot shift the fault schedule, and the same seed gives the same episode, bit for bit, in any
process.
"""

from __future__ import annotations

import copy
import numbers
from collections.abc import Mapping

import numpy as np

from .arrays import Measurements
from .batched import BatchSim
from .episode import RESET_OPTIONS, agent_names, draw_episode, teleport_target
from .faults import FaultSpec, fault_slots, truth_report
from .world import Layout

__all__ = ["TeamSim", "TeamView", "RESET_OPTIONS", "agent_names", "draw_episode", "teleport_target"]


class _PlantView:
    """The true state of team k's robots (the batch's rows): ``pose`` (n, 3: x_m, y_m,
    heading_rad), ``wheel_speed`` (n, 2: right, left, rad/s), ``in_collision`` (n,)."""

    def __init__(self, batch: BatchSim, k: int):
        self._batch, self._k = batch, k

    @property
    def pose(self) -> np.ndarray:
        return self._batch.pose[self._k]

    @property
    def wheel_speed(self) -> np.ndarray:
        return self._batch.wheel_speed[self._k]

    @property
    def in_collision(self) -> np.ndarray:
        return self._batch.in_collision[self._k]


class TeamView:
    """Team k of a :class:`~coopfdi_env.sim.batched.BatchSim`, read only: its configuration, episode
    state, readings and truth, as the FDI layers, the task and the renderer read a team. The batch
    steps it; :class:`TeamSim` is the view of a batch of one that it owns and steps."""

    def __init__(self, batch: BatchSim, k: int = 0):
        if isinstance(k, bool) or not isinstance(k, numbers.Integral) or not 0 <= k < batch.num_envs:
            raise ValueError(f"k: expected a team index in [0, {batch.num_envs}), got {k!r}")
        self.batch, self.k = batch, int(k)
        spec = self.spec = batch.spec
        self.noise, self.robot, self.arena, self.fault_distribution = (
            spec.noise,
            spec.robot,
            spec.arena,
            spec.fault_distribution,
        )
        self.plant_name, self.n, self.dt_s, self.max_steps = spec.plant_name, spec.n, spec.dt_s, spec.max_steps
        self.physics_substeps, self.agents, self.n_peers = spec.physics_substeps, spec.agents, spec.n_peers
        self.peer_order, self.obs_dim, self.obs_low, self.obs_high = (
            spec.peer_order,
            spec.obs_dim,
            spec.obs_low,
            spec.obs_high,
        )
        self.episode_s = spec.episode_s
        self.plant = _PlantView(batch, self.k)
        self._last_of = self._last = None  # the batch's readings and their team-k views

    # ------------------------------------------------------------------ episode
    @property
    def step_count(self) -> int:
        return int(self.batch.step_count[self.k])

    @property
    def time_s(self) -> float:
        return self.step_count * self.dt_s

    @property
    def layout(self) -> Layout | None:
        return self.batch.layouts[self.k]

    @property
    def faults(self) -> tuple[FaultSpec, ...]:
        """The episode's fault schedule (by robot; a robot's faults in slot order)."""
        return self.batch.fault_specs[self.k]

    @property
    def last(self) -> Measurements | None:
        """The last step's readings, (n, ...) (None before the first reset)."""
        m = self.batch.last
        if m is not self._last_of:  # the batch reads a new Measurements each step: its team-k views once
            self._last_of, self._last = m, None if m is None else m.team(self.k)
        return self._last

    @property
    def commands_rad_s(self) -> np.ndarray:
        """(n, 2) the wheel-speed commands of the last step, rad/s."""
        return self.batch.commands_rad_s[self.k]

    # ------------------------------------------------------------------ outputs
    def observations(self) -> np.ndarray:
        """(n, obs_dim) float32: each robot's own readings (layout in the envs' manual)."""
        return self.batch.observations()[self.k]

    def truth(self, i: int) -> dict:
        """Ground truth of robot i (for scoring and rewards; never an input to a detector)."""
        b, k = self.batch, self.k
        f = b.faults
        return truth_report(
            f.code[k, i],
            f.onset_s[k, i],
            f.magnitude[k, i],
            b.in_collision[k, i],
            fault_slots(f, b.time_s, k, i),
        )

    def infos(self) -> list[dict]:
        return [{"truth": self.truth(i)} for i in range(self.n)]

    def active_fault(self, i: int) -> str | None:
        """Robot i's first fault acting now, or None: started, and for an intermittent fault in an on period."""
        for spec in self.faults:
            if (
                spec.robot == i
                and spec.active(self.time_s)
                and (spec.profile != "intermittent" or spec.level(self.time_s) > 0)
            ):
                return spec.fault
        return None


class TeamSim(TeamView):
    """n robots in an arena, with sensors and faults: the keyword arguments of every env
    (:class:`~coopfdi_env.sim.episode.TeamSpec`). See the envs for the public manual."""

    def __init__(self, **config):
        super().__init__(BatchSim(1, seed_mode="exact", **config))  # validates the configuration
        self._episode: tuple | None = None
        self._actions: list = []

    # Pickling replays the episode: its seed, options, actions and teleports. pymunk can pickle a
    # space, but not the solver's warm-start impulses, so a pickled space would drift from the
    # original; a replay is exact.
    def __getstate__(self):
        return {"config": self.spec.config, "episode": self._episode, "actions": self._actions}

    def __setstate__(self, state):
        self.__init__(**state["config"])
        if state["episode"] is not None:
            self.reset(*state["episode"])
            for event in state["actions"]:
                if isinstance(event, tuple):  # ("teleport", poses)
                    self.teleport(event[1])
                else:
                    self.step(event)

    def reset(self, seed: int | np.random.SeedSequence, options: Mapping | None = None) -> np.ndarray:
        """Start an episode from ``seed`` (an int in [0, 2**63), or a ``SeedSequence`` of one, with no spawn
        key); ``options`` may hold ``faults`` and ``poses`` (see the envs' manual).

        Everything is validated before anything changes, so a bad option leaves the current
        episode as it was.
        """
        if isinstance(seed, np.random.SeedSequence):
            if seed.spawn_key or not isinstance(seed.entropy, numbers.Integral):
                raise ValueError(f"seed: expected an int >= 0 or a SeedSequence(int) with no spawn key, got {seed!r}")
            seed = int(seed.entropy)
        options = {} if options is None else options
        if not isinstance(options, Mapping):
            raise TypeError(f"options: expected a dict or None, got {type(options).__name__}")
        obs = self.batch.reset([seed], [options])
        self._episode, self._actions = (seed, copy.deepcopy(dict(options))), []
        return obs[0]

    def teleport(self, poses: Mapping) -> None:
        """Move robots to ``poses`` (``{agent: (x_m, y_m, heading_deg)}``) in the running episode,
        at rest: :meth:`BatchSim.teleport` for the team. Pickling replays teleports with the actions."""
        if self.layout is None:
            raise ValueError("teleport: call reset() first")
        self.batch.teleport(0, poses)
        self._actions.append(("teleport", copy.deepcopy(dict(poses))))

    def step(self, action: np.ndarray) -> np.ndarray:
        """One control step with normalised, already validated and clipped commands (n, 2)."""
        self._actions.append(action.copy())
        return self.batch.step(action[None])[0]
