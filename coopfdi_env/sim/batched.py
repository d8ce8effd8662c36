"""``BatchSim``: E teams stepped as arrays, the one team simulation (the README, *Batched simulator*).

Every team of every env is a team of a ``BatchSim``: the scalar envs run one of E = 1 (through
``coopfdi_env.sim.core.TeamSim``, a view of it), the batched envs one of E teams. A control step:
wheel commands -> actuator faults -> plant -> true state -> sensors (noise, then sensor faults)
-> readings, with one episode draw (:func:`~coopfdi_env.sim.episode.draw_episode`) and the array
programs and kernels of :mod:`coopfdi_env.sim.arrays`. The kinematic plant is one compiled update
for all teams; the pymunk plant is one physics space per team, stepped team by team. With either
plant the sonar and the camera are the compiled ray casts of :mod:`~coopfdi_env.sim.raycast`
(chipmunk's queries, bit for bit), for all teams at once: one geometry path, whatever E is.

Seeding. ``reset(seed)`` starts team k's episode from ``SeedSequence(seed + k)``, as
the scalar env's ``reset(seed=seed + k)`` would; a team that ends starts its next episode from ``seed + k + m E`` (m the
episode count of that team, 1, 2, ...), so every episode of a batch is a scalar episode of a
known seed. ``reset([s_0, ..., s_{E-1}])`` gives each team its own seed (then ``s_k + m E``); seeds are
ints in [0, 2**63), these sums taken modulo 2**63. The sensor noise:

* ``seed_mode="exact"`` (the default): each team draws its noise from its own two generators,
  spawned from its episode seed: team k is then the scalar env reset with seed s + k, bit for
  bit (E small draws a step).
* ``seed_mode="fast"``: one generator pair for the whole batch (one draw a step), seeded from
  the reset seed (``SeedSequence(seed, spawn_key=(5,))`` and ``(6,)``, streams no episode uses):
  episodes start as the scalar ones (pillars, poses, faults) and their noise is equal in
  distribution, not in value.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Mapping, Sequence

import numpy as np

from . import raycast
from .arrays import FaultTable, Measurements, actuator_faults, kinematic_step, observations, pillar_limits
from .dynamics import motor_pole
from .episode import RESET_OPTIONS, TeamSpec, draw_episode, teleport_target
from .faults import FaultSpec
from .plants import PymunkPlant
from .world import Layout

SEED_MODES = ("exact", "fast")
SEED_LIMIT = 2**63  # episode seeds are int64


class BatchSim:
    """``num_envs`` teams; ``config`` are every env's keyword arguments (:class:`~coopfdi_env.sim.episode.TeamSpec`:
    plant, noise, robot, arena, faults, dt_s, physics_substeps, n_robots, max_steps)."""

    def __init__(self, num_envs: int, *, seed_mode: str = "exact", **config):
        if isinstance(num_envs, bool) or not isinstance(num_envs, numbers.Integral):
            raise TypeError(f"num_envs: expected an int >= 1, got {type(num_envs).__name__} {num_envs!r}")
        if num_envs < 1:
            raise ValueError(f"num_envs: expected an int >= 1, got {num_envs!r}")
        if not isinstance(seed_mode, str) or seed_mode not in SEED_MODES:
            raise ValueError(f"seed_mode: expected one of {', '.join(SEED_MODES)}, got {seed_mode!r}")
        self.spec = spec = TeamSpec(**config)  # validates the configuration; one team's shapes and limits
        self.num_envs, self.seed_mode = int(num_envs), seed_mode
        self.n, self.robot, self.arena, self.noise = spec.n, spec.robot, spec.arena, spec.noise
        self.dt_s, self.max_steps, self.plant_name = spec.dt_s, spec.max_steps, spec.plant_name
        self.agents, self.peer_order, self.obs_dim = spec.agents, spec.peer_order, spec.obs_dim
        self.obs_low, self.obs_high = spec.obs_low, spec.obs_high
        self.model = spec.model
        E, n = self.num_envs, self.n
        arena = self.arena
        self.max_pillars = len(arena.obstacles) if arena.obstacles is not None else arena.n_obstacles
        self.pose = np.zeros((E, n, 3))
        self.wheel_speed = np.zeros((E, n, 2))
        self.in_collision = np.zeros((E, n), dtype=bool)
        self.commands_rad_s = np.zeros((E, n, 2))
        self.step_count = np.zeros(E, dtype=np.int64)
        self.faults = FaultTable.empty(E, n)
        self.fault_specs: list[tuple[FaultSpec, ...]] = [()] * E
        self.layouts: list[Layout | None] = [None] * E
        self._set_pillars([Layout(())] * E)
        self.episode_seed = np.zeros(E, dtype=np.int64)
        self.episodes = np.zeros(E, dtype=np.int64)  # episodes started per team since reset(seed)
        self._pole = motor_pole(self.dt_s, self.robot.motor_time_constant_s)
        # the pymunk plant: one physics space per team (the kinematic plant is the array step)
        self._plants = (
            [PymunkPlant(spec.robot, spec.arena, spec.dt_s, n, spec.physics_substeps) for _ in range(E)]
            if self.plant_name == "pymunk"
            else []
        )
        # what each plant's joints were last given (a plant's reset makes its wheels healthy)
        self._plant_faults = (np.ones((E, n, 2)), np.zeros((E, n, 2), dtype=bool))
        self._noise_rngs: list[np.random.Generator] = []
        self._range_rngs: list[np.random.Generator] = []
        self._prev_compass = np.zeros((E, n))
        self._fresh = np.ones(E, dtype=bool)  # the team's next reading is its episode's first
        self._seed = None
        self.last: Measurements | None = None

    @property
    def time_s(self) -> np.ndarray:
        """(E,) each team's episode time, s."""
        return self.step_count * self.dt_s

    # ------------------------------------------------------------------ episodes
    def reset(self, seed, options=None) -> np.ndarray:
        """Start every team: team k from seed ``seed + k`` (or ``seed[k]``, a sequence of E seeds).
        Returns the observations (E, n, obs_dim).

        ``options``: None, one dict for every team, or a sequence of E dicts (or None) — the envs'
        reset options (``faults``, ``poses``) for each team's first episode; later episodes draw
        theirs. Everything is validated before anything changes.
        """
        seeds = self._seeds(seed)
        per_team = self._team_options(options)
        draws = [self._draw(seeds[k], per_team[k]) for k in range(self.num_envs)]  # raises before any change
        self._seeds_of = seeds
        self._seed = int(seed) if isinstance(seed, numbers.Integral) else seeds  # the fast mode's entropy
        self.episodes[:] = 0
        if self.seed_mode == "fast":
            self._noise_rngs = [np.random.default_rng(np.random.SeedSequence(self._seed, spawn_key=(5,)))]
            self._range_rngs = [np.random.default_rng(np.random.SeedSequence(self._seed, spawn_key=(6,)))]
        else:
            self._noise_rngs = [None] * self.num_envs
            self._range_rngs = [None] * self.num_envs
        self._start(np.ones(self.num_envs, dtype=bool), draws)
        return observations(self.last, self.peer_order)

    def _seeds(self, seed) -> list[int]:
        def check(s, what):
            if isinstance(s, bool) or not isinstance(s, numbers.Integral) or not 0 <= s < SEED_LIMIT:
                raise ValueError(f"{what}: expected an int in [0, 2**63), got {s!r}")
            return int(s)

        if isinstance(seed, numbers.Integral) and not isinstance(seed, bool):
            return [(check(seed, "seed") + k) % SEED_LIMIT for k in range(self.num_envs)]
        if isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence | np.ndarray) or len(seed) != self.num_envs:
            raise ValueError(
                f"seed: expected an int in [0, 2**63) or a sequence of {self.num_envs} of them, got {seed!r}"
            )
        return [check(s, f"seed[{k}]") for k, s in enumerate(seed)]

    def _next_seed(self, k: int) -> int:
        """Team k's next episode seed: its reset seed + m E (m its episodes so far), modulo 2**63."""
        return (self._seeds_of[k] + int(self.episodes[k]) * self.num_envs) % SEED_LIMIT

    def _team_options(self, options) -> list:
        if options is None or isinstance(options, Mapping):
            return [options] * self.num_envs
        if isinstance(options, (str, bytes)) or not isinstance(options, Sequence) or len(options) != self.num_envs:
            raise TypeError(
                f"options: expected None, a dict for every team or a sequence of {self.num_envs} dicts, got {options!r}"
            )
        for k, o in enumerate(options):
            if o is not None and not isinstance(o, Mapping):
                raise TypeError(f"options[{k}]: expected a dict or None, got {type(o).__name__}")
        return list(options)

    def _draw(self, seed: int, options) -> tuple:
        options = {} if options is None else options
        unknown = set(options) - set(RESET_OPTIONS)
        if unknown:
            # a warning, not an error: wrappers and checkers (PettingZoo's parallel_api_test) pass
            # options of their own through reset
            warnings.warn(
                f"reset ignores unknown option(s) {sorted(unknown)}; it reads {list(RESET_OPTIONS)}", stacklevel=4
            )
        return seed, draw_episode(
            np.random.SeedSequence(seed), options, self.agents, self.arena, self.robot,
            self.spec.fault_distribution, self.spec.episode_s, streams=self.seed_mode == "exact",
        )  # fmt: skip

    def reset_done(self, done: np.ndarray, seeds=None, options=None) -> None:
        """Start the next episode of the teams in ``done`` (E,) bool (the others go on); refreshes ``last``.

        By default team k's next episode has the seed ``s_k + m E`` (see the module docstring);
        ``seeds`` and ``options`` (one per team of ``done``, in team order) set them instead, as
        ``reset`` does: a bad one raises before anything changes."""
        if seeds is None and options is None:
            self._start(done)
            return
        teams = np.flatnonzero(done).tolist()
        seeds = [None] * len(teams) if seeds is None else list(seeds)
        options = [None] * len(teams) if options is None else list(options)
        if len(seeds) != len(teams) or len(options) != len(teams):
            raise ValueError(
                f"seeds, options: expected one per restarted team ({len(teams)}), got {len(seeds)} and {len(options)}"
            )
        draws: list = [None] * self.num_envs
        for k, s, o in zip(teams, seeds, options):
            if s is None:
                s = self._next_seed(k)
            elif isinstance(s, bool) or not isinstance(s, numbers.Integral) or not 0 <= s < SEED_LIMIT:
                raise ValueError(f"seeds: expected ints in [0, 2**63) (or None), got {s!r}")
            if o is not None and not isinstance(o, Mapping):
                raise TypeError(f"options: expected dicts or None, got {type(o).__name__}")
            draws[k] = self._draw(int(s), o)
        self._start(done, draws)

    def _start(self, teams: np.ndarray, draws: list | None = None) -> None:
        for k in np.flatnonzero(teams).tolist():
            if draws is not None:
                seed, draw = draws[k]
            else:
                seed, draw = self._draw(self._next_seed(k), None)
            layout, poses, faults, noise_rng, range_rng = draw
            self.episodes[k] += 1
            self.episode_seed[k] = seed
            if self.seed_mode == "exact":
                self._noise_rngs[k], self._range_rngs[k] = noise_rng, range_rng
            self.layouts[k], self.fault_specs[k] = layout, faults
            self.faults.set_team(k, faults)
            self.pose[k], self.wheel_speed[k], self.in_collision[k] = poses, 0.0, False
            self.commands_rad_s[k] = 0.0
            self.step_count[k] = 0
            if self.plant_name == "pymunk":
                self._plants[k].reset(layout, poses)
                self._plant_faults[0][k], self._plant_faults[1][k] = 1.0, False
        self._set_pillars(self.layouts)
        self._fresh |= teams
        self._read(None if teams.all() else np.flatnonzero(teams))

    def _set_pillars(self, layouts) -> None:
        """The teams' pillars as the sensors read them (padded, with their mask) and as the kinematic step does."""
        self.pillars, self.pillar_mask = raycast.pillar_arrays(layouts, self.max_pillars)
        self._pillar_limits = pillar_limits(self.pillars, self.pillar_mask, self.robot)

    def teleport(self, k: int, poses: Mapping) -> None:
        """Move team k's robots to ``poses`` (``{agent: (x_m, y_m, heading_deg)}``) in the running
        episode, at rest; the other teams go on.

        Robots not named stay where they are. The episode, its fault schedule, the sensors' noise
        streams and any FDI wrapper's state go on untouched; the new poses take effect at the next
        ``step`` (its readings are the first from there; the rate channel jumps once). A pose that
        overlaps a wall, a pillar or another robot (moved or not) is a ``ValueError``, and nothing
        moves."""
        if isinstance(k, bool) or not isinstance(k, numbers.Integral) or not 0 <= k < self.num_envs:
            raise ValueError(f"k: expected a team index in [0, {self.num_envs}), got {k!r}")
        if self.layouts[k] is None:
            raise ValueError("teleport: call reset() first")
        target = teleport_target(poses, self.pose[k], self.agents, self.layouts[k], self.arena, self.robot)
        if self.plant_name == "pymunk":
            plant = self._plants[k]
            plant.place(target)
            self.pose[k], self.wheel_speed[k], self.in_collision[k] = plant.pose, plant.wheel_speed, plant.in_collision
            return
        moved = ~np.all(target == self.pose[k], axis=1)  # as the plants' place: unmoved robots keep their motion
        self.pose[k] = target
        self.wheel_speed[k][moved] = 0.0
        self.in_collision[k][moved] = False

    # ------------------------------------------------------------------ one step
    def step(self, action: np.ndarray) -> np.ndarray:
        """One control step of every team with normalised, validated, clipped commands (E, n, 2)."""
        transmit, locked = actuator_faults(self.faults, self.time_s)
        self.commands_rad_s = action * self.robot.max_wheel_speed_rad_s
        if self.plant_name == "kinematic":
            self.pose, self.wheel_speed, self.in_collision = kinematic_step(
                self.pose, self.wheel_speed, self.commands_rad_s, transmit, locked, self._pole,
                self.robot, self.arena, self.dt_s, self._pillar_limits,
            )  # fmt: skip
        else:
            # a team's joints change only at a fault's onset: only those teams set theirs
            was_transmit, was_locked = self._plant_faults
            changed = (transmit != was_transmit).any(axis=(1, 2)) | (locked != was_locked).any(axis=(1, 2))
            for k in np.flatnonzero(changed).tolist():
                self._plants[k].set_faults(transmit[k], locked[k])
            self._plant_faults = transmit, locked
            plants = self._plants
            for plant, u in zip(plants, self.commands_rad_s):
                plant.step(u)
            np.stack([p.pose for p in plants], out=self.pose)
            np.stack([p.wheel_speed for p in plants], out=self.wheel_speed)
            np.stack([p.in_collision for p in plants], out=self.in_collision)
        self.step_count += 1
        self._read()
        return observations(self.last, self.peer_order)

    def _read(self, teams: np.ndarray | None = None) -> None:
        """The readings of every team after a step, or of the ``teams`` (indices) that just started:
        only theirs are read (and drawn), so the other teams' noise streams go on as in the scalar env."""
        idx = slice(None) if teams is None else teams
        count, n, size = (self.num_envs if teams is None else len(teams)), self.n, self.model.size
        if self.seed_mode == "fast":
            v = self._noise_rngs[0].standard_normal((count, size))
            z = self._range_rngs[0].standard_normal((count, n, n))
        else:
            rngs = self._noise_rngs if teams is None else [self._noise_rngs[k] for k in teams]
            ranges = self._range_rngs if teams is None else [self._range_rngs[k] for k in teams]
            v, z = np.empty((count, size)), np.empty((count, n, n))
            for k, (rng, range_rng) in enumerate(zip(rngs, ranges)):  # each team's draws from its own streams
                rng.standard_normal(out=v[k])
                range_rng.standard_normal(out=z[k])
        pose = self.pose[idx]
        pillars, mask = self.pillars[idx], self.pillar_mask[idx]
        sonar = raycast.sonar(pose, pillars, mask, self.arena, self.robot)
        visible, bearing = raycast.camera(pose, pillars, mask, self.robot)
        faults = self.faults if teams is None else self.faults.rows(teams)
        fresh = self._fresh[idx]
        prev = None if fresh.all() else self._prev_compass[idx]
        m = self.model.read(
            self.time_s[idx], pose, self.wheel_speed[idx], sonar, visible, bearing, faults, v, z, prev, fresh
        )
        if teams is None:
            self.last = m
        else:  # the started teams' rows in a copy of the batch's readings
            fields = {f: getattr(self.last, f).copy() for f in Measurements.__dataclass_fields__}
            for f, rows in fields.items():
                rows[teams] = getattr(m, f)
            self.last = Measurements(**fields)
        self._prev_compass[idx] = m.compass_deg
        self._fresh[idx] = False

    # ------------------------------------------------------------------ outputs
    def observations(self) -> np.ndarray:
        return observations(self.last, self.peer_order)
