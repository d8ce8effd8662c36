"""``batched_env``: E teams in one array step, with both FDI layers (built as docs/batched.md says).

``coopfdi_env.batched_env(num_envs, plant="pymunk", layers="both", seed_mode="exact", **env_kwargs)``
takes the parallel env's keyword arguments (``noise``, ``robot``, ``arena``, ``faults``,
``dt_s``, ``max_cycles``, ...) and returns a :class:`BatchedTeamEnv`:

* ``reset(seed=int, options=None)`` -> ``(obs, infos)``; team k starts as the scalar env reset
  with seed ``seed + k`` and its options (one dict for every team, or one per team; see
  ``coopfdi_env.sim.batched`` for the seeds of later episodes and the two seed modes);
* ``step(actions)`` -> ``(obs, rewards, terminations, truncations, infos)``;
* ``restart(teams)`` starts the next episode of some teams now, the others going on;
* ``render()`` (``render_mode`` ``"rgb_array"`` or ``"human"``: team 0, a ``"human"`` frame after
  every reset, step and restart) and ``team_frames(k)`` (any team's) draw a team as the scalar env
  with the FDI layers draws it (``coopfdi_env.sim.envs``, *Rendering*); ``close()``.

Shapes (E teams, n robots): actions ``(E, n, act_dim)`` real, finite, clipped to [-1, 1]
(``act_dim`` 2, or 3 with ``probe="policy"``: the third entry > 0 asks for the probe, as in
``ContinuousFDI``); observations ``(E, n, obs_dim)`` float32, the scalar env's entries; rewards
``(E, n)`` (0, as the core env's); with ``observe=True`` each robot's observation is followed
by layer 1's and then layer 2's features, as the scalar wrappers' ``observe=True``; terminations and truncations ``(E,)`` (no termination;
truncation after ``max_cycles`` steps, or ``episode_steps`` where given: the gym ids' TimeLimit,
which may differ from the horizon ``max_cycles`` that the fault onsets are drawn within).

**Auto-reset (same step).** A team that ends is reset inside that ``step``: the observation
returned for it is its next episode's first, its last observation is ``infos["final_obs"]``
(E, n, obs_dim; meaningful where ``infos["_final_obs"]`` (E,) is True) and its last infos are
in ``infos["final_info"]`` (the same arrays, taken before the reset). The FDI layers of that
team restart with it.

**Infos** are arrays, one entry per team and robot:

| key | shape | meaning |
|---|---|---|
| ``fault`` | (E, n) int | the scheduled fault, index into ``coopfdi_env.FAULTS``, -1 healthy |
| ``onset_s``, ``magnitude`` | (E, n) | its onset (inf if none) and magnitude (nan if none) |
| ``in_collision`` | (E, n) bool | |
| ``faults_code``, ``faults_onset_s``, ``faults_magnitude`` | (E, n, S) | every fault of each robot, one slot each (S = ``MAX_FAULTS_PER_ROBOT``, 2; slot 0 is ``fault``, ``onset_s``, ``magnitude``); -1, inf, nan for an empty slot |
| ``faults_profile`` | (E, n, S) int | index into ``PROFILES`` (0 abrupt, 1 incipient, 2 intermittent), -1 empty |
| ``faults_ramp_s``, ``faults_on_s``, ``faults_off_s`` | (E, n, S) | an incipient fault's ramp, an intermittent one's on and off periods; nan where they do not apply |
| ``faults_level`` | (E, n, S) | the fraction of each fault's magnitude acting on this step's readings (0 before the onset or in an off period; docs/faults.md) |
| ``episode_seed`` | (E,) int | the seed of the team's episode: the scalar env reset with it is the same episode |
| ``probabilities`` | (E, n, 8) | layer 1: P(H0)..P(H7) |
| ``detected`` | (E, n) bool | layer 1 |
| ``isolated`` | (E, n) int | layer 1: isolated hypothesis 1..7, 0 none |
| ``probe`` | (E, n) int | layer 1: index into ``PROBE_STATES`` |
| ``virtual_bumper`` | (E, n) bool | layer 1 |
| ``rate_dropped`` | (E, n) bool | layer 1: the rate channel dropped (its compass found faulty by layer 2) |
| ``withdrawn``, ``withdrawn_reason`` | (E, n) int | layer 1: the isolation withdrawn then, 1..7, 0 none; why, index into ``WITHDRAW_REASONS``, -1 none |
| ``status`` | (E, n, 2) int | layer 2, (sonar, compass): index into ``STATUSES`` |
| ``kind`` | (E, n, 2) int | layer 2: -1 unknown, 0 offset, 1 stuck |
| ``sensor_magnitude`` | (E, n, 2) | layer 2: the estimated offset, nan if none |
| ``sensor_magnitude_max`` | (E, n, 2) | layer 2: an upper bound on the offset while its kind is unknown, nan if none |

``team_info(infos, k)`` gives team k's infos in the scalar env's layout
(``{agent: {"truth": {...}, "fdi": {"continuous": {...}, "cooperative": {...}}}}``).

The layers run as the scalar wrappers run theirs: one ``FDILayers`` (``coopfdi_env.wrappers.layers``)
over the scalar wrappers' own adapters (``ContinuousLayer``, ``CooperativeLayer``): layer 1 is one
``ContinuousDetector`` whose robots are all the batch's robots (its Kalman bank is one product for
all of them), layer 2 one ``CooperativeDiagnoser`` per team; the infos above are its arrays.

Bad input (wrong shape or dtype, NaN or inf) raises ``ValueError``/``TypeError`` before anything
changes, and the batch steps on.
"""

from __future__ import annotations

import dataclasses
import numbers

import numpy as np
from gymnasium import spaces

from coopfdi_env.fdi.models import BankParams
from coopfdi_env.sim.batched import BatchSim
from coopfdi_env.sim.core import TeamView
from coopfdi_env.sim.envs import TeamFrames, as_commands
from coopfdi_env.sim.faults import truth_report

from .continuous import ContinuousLayer
from .cooperative import CooperativeLayer
from .layers import FDILayers, layer_reports

__all__ = ["LAYERS", "BatchedTeamEnv", "batched_env", "team_info"]

LAYERS = ("none", "continuous", "cooperative", "both")
_SLOT_KEYS = ("code", "onset_s", "magnitude", "profile", "ramp_s", "on_s", "off_s", "level")  # truth_report's slots


class _TeamOverlay:
    """Team k's rows of the overlay of a layer that runs on all the batch's robots as one team (layer 1)."""

    def __init__(self, layer, k: int, n: int):
        self._layer, self._rows = layer, slice(k * n, (k + 1) * n)

    def overlay(self):
        view = self._layer.overlay()
        return None if view is None else dataclasses.replace(view, robots=view.robots[self._rows])


class BatchedTeamEnv:
    """E teams of the coopfdi core env, optionally with both FDI layers; see the module docstring."""

    def __init__(
        self,
        num_envs: int,
        *,
        layers: str = "both",
        seed_mode: str = "exact",
        probe: str = "off",
        bank_params: BankParams | None = None,
        coop_params=None,
        meeting: str = "close",
        observe: bool = False,
        max_cycles: int = 600,
        episode_steps: int | None = None,
        autoreset: bool = True,
        trust_layer2: bool = True,
        render_mode: str | None = None,
        **env_kwargs,
    ):
        if not isinstance(autoreset, bool):
            raise TypeError(f"autoreset: expected a bool, got {autoreset!r}")
        self.autoreset = autoreset
        if not isinstance(layers, str) or layers not in LAYERS:
            raise ValueError(f"layers: expected one of {', '.join(LAYERS)}, got {layers!r}")
        if not isinstance(observe, bool):
            raise TypeError(f"observe: expected a bool, got {observe!r}")
        self.sim = sim = BatchSim(num_envs, seed_mode=seed_mode, max_steps=max_cycles, **env_kwargs)
        self.num_envs, self.n_robots, self.layers = sim.num_envs, sim.n, layers
        self.agents, self.obs_dim, self.max_cycles = sim.agents, sim.obs_dim, sim.max_steps
        if episode_steps is None:
            episode_steps = self.max_cycles
        elif isinstance(episode_steps, bool) or not isinstance(episode_steps, numbers.Integral) or episode_steps < 1:
            raise ValueError(f"episode_steps: expected an int >= 1 or None (max_cycles), got {episode_steps!r}")
        self.episode_steps = int(episode_steps)
        self.obs_low, self.obs_high = sim.obs_low, sim.obs_high
        continuous = cooperative = None
        if layers in ("continuous", "both"):
            continuous = ContinuousLayer(probe, "numpy", None, bank_params, trust_layer2)
        if layers in ("cooperative", "both"):
            cooperative = [CooperativeLayer(None, coop_params, meeting) for _ in range(self.num_envs)]
        self.fdi = FDILayers([TeamView(sim, k) for k in range(self.num_envs)], continuous, cooperative or ())
        self.continuous: ContinuousLayer | None = continuous
        self.cooperative: list[CooperativeLayer] = self.fdi.cooperative
        self.act_dim = 2 + self.fdi.action_extra
        self.observe = observe
        if observe:  # the layers' features after the core's entries, as the scalar wrappers append them
            low, high = self.fdi.feature_bounds()
            self.obs_low = np.concatenate([self.obs_low, low]).astype(np.float32)
            self.obs_high = np.concatenate([self.obs_high, high]).astype(np.float32)
            self.obs_dim = self.obs_low.size
        self._unit = sim.robot.max_wheel_speed_rad_s
        self._started = False
        self.render_mode = render_mode
        self._frames = self.team_frames(0, render_mode)  # validates render_mode

    @property
    def single_observation_space(self) -> spaces.Box:
        """One robot's observation space."""
        return spaces.Box(self.obs_low, self.obs_high, dtype=np.float32)

    @property
    def single_action_space(self) -> spaces.Box:
        """One robot's action space."""
        return spaces.Box(-1.0, 1.0, (self.act_dim,), dtype=np.float32)

    @property
    def meeting_teams(self) -> np.ndarray:
        """(E,) bool: the teams where a layer-2 meeting is in progress."""
        return self.fdi.meeting_teams

    @property
    def last_meetings(self) -> list[tuple[int, int, int]]:
        """(team, i, j): the layer-2 meetings completed at the last step."""
        return self.fdi.last_meetings

    # ------------------------------------------------------------------ API
    def reset(self, seed: int | None = None, options=None):
        """Start every team (team k from seed ``seed + k``); returns ``(obs, infos)``.

        ``options``: the scalar env's reset options (``faults``, ``poses``) for each team's first
        episode: one dict for all teams, or a sequence of E dicts (None: drawn); a bad one raises
        before anything changes. Later episodes draw theirs from their seeds.
        """
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % 2**62)  # fresh entropy, as a scalar reset(seed=None)
        obs = self.sim.reset(seed, options)
        self.fdi.reset()
        self._started = True
        infos = self._infos()
        obs = self._augment(obs, infos)
        self._human_frame()
        return obs, infos

    def step(self, actions):
        """One step of every team; see the module docstring for shapes and the auto-reset."""
        if not self._started:
            raise ValueError("step() before reset(); call reset(seed=...) first")
        E, n = self.num_envs, self.n_robots
        rows = as_commands(actions, (E, n, self.act_dim), "actions")
        if not self.autoreset and np.any(self.sim.step_count >= self.episode_steps):
            ended = np.flatnonzero(self.sim.step_count >= self.episode_steps).tolist()
            raise ValueError(f"step(): teams {ended} have ended; restart(teams) them first (autoreset=False)")
        obs = self.sim.step(self.fdi.split(rows))
        self.fdi.after_step()
        infos = self._infos()
        obs = self._augment(obs, infos)
        truncations = self.sim.step_count >= self.episode_steps
        terminations = np.zeros(E, dtype=bool)
        rewards = np.zeros((E, n), dtype=np.float32)
        if self.autoreset and truncations.any():
            infos["final_obs"], infos["_final_obs"] = obs, truncations.copy()
            infos["final_info"] = {k: v for k, v in infos.items() if not k.startswith(("final", "_final"))}
            self._restart(truncations)
            infos.update(self._infos())
            obs = self._augment(self.sim.observations(), infos)
        self._human_frame()
        return obs, rewards, terminations, truncations, infos

    def restart(self, teams, seeds=None, options=None) -> tuple[np.ndarray, dict]:
        """Start the next episode of ``teams`` (a bool mask (E,) or team indices) now, as if they had
        ended; the other teams go on untouched. Returns ``(obs, infos)`` of the whole batch.

        ``seeds``, ``options``: the restarted teams' episode seeds and reset options (one each, in
        team order; None: as an auto-reset draws them). With ``autoreset=False`` the batch never
        restarts a team itself: a team that ended waits for this call (stepping it raises)."""
        mask = np.zeros(self.num_envs, dtype=bool)
        try:
            mask[np.asarray(teams)] = True
        except (IndexError, ValueError, TypeError):
            raise ValueError(f"teams: expected a bool mask ({self.num_envs},) or team indices, got {teams!r}") from None
        if not self._started:
            raise ValueError("restart() before reset(); call reset(seed=...) first")
        self._restart(mask, seeds, options)
        infos = self._infos()
        obs = self._augment(self.sim.observations(), infos)
        self._human_frame()
        return obs, infos

    def idle_layer2(self, k: int) -> None:
        """Give team k's layer-2 diagnoser the idle steps counted for it since it last worked (the batch
        gives them when it next works, :meth:`step`), so that it reads as the scalar ``CooperativeFDI``'s
        after every step (``last_meetings`` empty after an idle step). Changes no output."""
        self.fdi.idle(k)

    # ------------------------------------------------------------------ frames
    def team_frames(self, k: int, render_mode: str | None = "rgb_array") -> TeamFrames:
        """Team k's frames (``TeamFrames``: ``render()``, ``close()``), as the scalar env of the team
        with its FDI layers draws them: the scene, then layer 2's panel and layer 1's, in the order
        the task stacks the layers. They read the batch and its layers when drawn."""
        sources: list = []
        if self.cooperative:
            sources.append(self.cooperative[k])
        if self.continuous is not None:
            sources.append(_TeamOverlay(self.continuous, k, self.n_robots))
        return TeamFrames(TeamView(self.sim, k), render_mode, sources)

    def render(self):
        """Team 0's frame in ``render_mode``: ``(H, W, 3)`` uint8 (``"rgb_array"``), or None (``"human"``:
        drawn in the window, as after every ``reset``, ``step`` and ``restart``); as the scalar envs' ``render()``."""
        return self._frames.render()

    def close(self) -> None:
        """Shut the window (``"human"``) or surface; safe to call twice."""
        self._frames.close()

    def _human_frame(self) -> None:
        if self.render_mode == "human":
            self._frames.render()

    def _restart(self, teams: np.ndarray, seeds=None, options=None) -> None:
        self.sim.reset_done(teams, seeds, options)
        self.fdi.reset(teams)

    def _augment(self, obs: np.ndarray, infos: dict) -> np.ndarray:
        """``observe=True``: the layers' features appended (``FDILayers.features``: layer 1's, then
        layer 2's), as ``ContinuousFDI(observe=True)`` and ``CooperativeFDI(observe=True)`` append them."""
        if not self.observe:
            return obs
        return np.concatenate([obs, self.fdi.features()], axis=2).astype(np.float32, copy=False)

    # ------------------------------------------------------------------ infos
    def _infos(self) -> dict:
        sim = self.sim
        f = sim.faults
        infos = {
            "fault": f.code.astype(np.int64),
            "onset_s": f.onset_s.copy(),
            "magnitude": f.magnitude.copy(),
            "in_collision": sim.in_collision.copy(),
            "episode_seed": sim.episode_seed.copy(),
            "faults_code": f.codes.astype(np.int64),
            "faults_onset_s": f.onsets_s.copy(),
            "faults_magnitude": f.magnitudes.copy(),
            "faults_profile": f.profile.astype(np.int64),
            "faults_ramp_s": f.ramp_s.copy(),
            "faults_on_s": f.on_s.copy(),
            "faults_off_s": f.off_s.copy(),
            "faults_level": f.levels(sim.time_s),
        }
        infos.update(self.fdi.infos())
        return infos


def team_info(infos: dict, k: int, agents=None) -> dict:
    """Team k's infos in the scalar env's per-agent layout, from the batched arrays."""
    if isinstance(k, bool) or not isinstance(k, numbers.Integral):
        raise TypeError(f"k: expected a team index (int), got {type(k).__name__} {k!r}")
    code = infos["fault"]
    if not 0 <= k < code.shape[0]:
        raise ValueError(f"k: expected a team index in [0, {code.shape[0]}), got {k!r}")
    n = code.shape[1]
    agents = tuple(f"robot_{i}" for i in range(n)) if agents is None else agents
    reports = {
        key: layer_reports(infos, key, k)
        for key, first in (("continuous", "probabilities"), ("cooperative", "status"))
        if first in infos
    }
    out = {}
    for i, agent in enumerate(agents):
        slots = None
        if "faults_code" in infos and (
            infos["faults_profile"][k, i, 0] > 0 or (infos["faults_code"][k, i, 1:] >= 0).any()
        ):
            slots = tuple(infos[f"faults_{key}"][k, i] for key in _SLOT_KEYS)
        info = {
            "truth": truth_report(
                code[k, i], infos["onset_s"][k, i], infos["magnitude"][k, i], infos["in_collision"][k, i], slots
            )
        }
        for key, robots in reports.items():
            info.setdefault("fdi", {})[key] = robots[i]
        out[agent] = info
    return out


def batched_env(num_envs: int, *, plant: str = "pymunk", layers: str = "both", seed_mode: str = "exact", **env_kwargs):
    """E teams in one array step; see the module docstring for the manual."""
    return BatchedTeamEnv(num_envs, plant=plant, layers=layers, seed_mode=seed_mode, **env_kwargs)
