"""Residual control over the scripted policy: the policy's action is a correction to the scripted one.

Residual policy learning (Silver et al. 2018, "Residual Policy Learning"; Johannink et al. 2019,
"Residual Reinforcement Learning for Robot Control"): a learned policy adds its action to a
hand-written controller's, so learning starts from the controller's behaviour, not from nothing,
and has to learn only what the controller gets wrong. Here the controller is
``agents.scripted.ScriptedPolicy`` (probe at an alarm, meet the peers in turn), in one of its named
variants (``agents.scripted.VARIANTS``: the plain ``scripted``; ``scripted-investigate``, which
drives straight while a wheel slip is suspected; ``scripted-huddle``, which also meets by a
schedule and rocks in place, ``coopfdi_env.control.huddle``), and the learner is PPO (``residual: {base: NAME}``
in ``agents/hyperparams/ppo.yml``; training saves the name in the model as ``residual_base``).

Per robot:

* **observation**: the task observation (``coopfdi_env.task``, 41 entries) followed by the
  scripted action for it (3 entries in [-1, 1]: right wheel, left wheel, probe request);
* **action**: ``Box(-2, 2, (3,))``, the residual; the env gets ``clip(base + residual, -1, 1)``,
  where the base is the scripted action with its probe request (+1) lowered to ``PROBE_ON``
  (0.25), just above the env's threshold (a probe starts when the component is > 0). A probe
  request not made stays at -1. So exploration noise on the probe component often withholds a
  requested probe (which the scripted policy asks for again at the next step: a cheap delay)
  and rarely starts one nobody asked for (a probe stops the robot's meeting: measured with the
  scripted policy plus Gaussian noise on 100 validation episodes, on the plain +-1 scale, a
  probe noise of 0.3 with 0.02 on the wheels left the accuracy at 68.5 % and 2.6 meetings per
  episode, 0.4 alone brought them to 64.0 % and 1.8). The bound 2 lets a residual turn any
  command into any other.

One implementation of the composition, :class:`ScriptedBase`, serves the training env
(:class:`ScriptedResidual`, a PettingZoo parallel wrapper over the task env) and the evaluation
(``agents.ppo.PPOPolicy``, which runs its own :class:`ScriptedBase` beside the plain task env).
The scripted policy is reset with the episode's seed (the task wrapper's ``episode_seed``, which
``reset(seed)`` sets and ``reset()`` draws), so an episode is a function of its seed.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

from agents.scripted import make_scripted

RESIDUAL_BOUND = 2.0
BASE_DIM = 3  # the scripted action appended to the observation
PROBE_ON = 0.25  # a requested probe's base level: just above the env's threshold, 0


class ScriptedBase:
    """The scripted policy's actions as the base of residual control, and the composition.

    ``base``: the scripted variant's name (``agents.scripted.VARIANTS``)."""

    def __init__(self, n_agents: int = 3, base: str = "scripted"):
        self.scripted = make_scripted(base, n_agents)
        self.base: dict[str, np.ndarray] = {}

    @property
    def name(self) -> str:
        """The scripted variant's name."""
        return self.scripted.name

    def reset(self, seed: int | None = None) -> None:
        """A new episode of the scripted base (see :class:`coopfdi_env.control.Policy`)."""
        self.scripted.reset(seed)
        self.base = {}

    def observe(self, observations: dict) -> dict:
        """The scripted actions for these observations (the robot's next base) appended to them."""
        self.base = self.scripted(observations) if observations else {}
        for b in self.base.values():
            b[2] = PROBE_ON if b[2] > 0 else -1.0
        return {a: np.concatenate([o, self.base[a]]).astype(np.float32) for a, o in observations.items()}

    def compose(self, residuals: dict) -> dict:
        """The actions the env gets: ``clip(base + residual, -1, 1)`` per robot."""
        out = {}
        for a, r in residuals.items():
            if a not in self.base:
                raise ValueError(f"residual action for {a!r}: expected one of the live agents {sorted(self.base)}")
            r = np.asarray(r, dtype=np.float64)
            if r.shape != (BASE_DIM,) or not np.all(np.isfinite(r)):
                raise ValueError(f"residual action of {a!r}: expected {BASE_DIM} finite numbers, got {r!r}")
            out[a] = np.clip(self.base[a] + r, -1.0, 1.0).astype(np.float32)
        return out


def residual_observation_space(inner: spaces.Box) -> spaces.Box:
    """The task's observation box followed by the scripted action's [-1, 1]^3."""
    return spaces.Box(
        np.concatenate([inner.low, -np.ones(BASE_DIM)]).astype(np.float32),
        np.concatenate([inner.high, np.ones(BASE_DIM)]).astype(np.float32),
        dtype=np.float32,
    )


RESIDUAL_ACTION_SPACE = spaces.Box(-RESIDUAL_BOUND, RESIDUAL_BOUND, (BASE_DIM,), np.float32)


class ScriptedResidual(BaseParallelWrapper):
    """The task's parallel env with residual actions over the scripted policy (see the module docstring)."""

    def __init__(self, env, base: str = "scripted"):
        super().__init__(env)
        self.metadata = env.metadata
        self._base = ScriptedBase(len(env.possible_agents), base)
        self._obs_spaces = {a: residual_observation_space(env.observation_space(a)) for a in env.possible_agents}

    def observation_space(self, agent):
        return self._obs_spaces[agent]

    def action_space(self, agent):
        return RESIDUAL_ACTION_SPACE

    @property
    def records(self):
        return self.env.records

    def reset(self, seed: int | None = None, options: dict | None = None):
        obs, infos = self.env.reset(seed=seed, options=options)
        self._base.reset(self.env.episode_seed)
        return self._base.observe(obs), infos

    def step(self, actions: dict):
        if not isinstance(actions, dict):
            raise TypeError(f"actions: expected a dict of residual actions per agent, got {type(actions).__name__}")
        obs, rewards, terms, truncs, infos = self.env.step(self._base.compose(actions))
        return self._base.observe(obs), rewards, terms, truncs, infos


class BatchedResidual:
    """:class:`ScriptedResidual` for a batch of teams: a ``BatchedTaskEnv`` with one :class:`ScriptedBase`
    per team (the same composition), for ``coopfdi_env.task.batched_vec.BatchedSB3VecEnv``.

    ``step(residuals)`` takes ``(E, n, 3)``; observations are ``(E, n, 43 + 3)``, the task's followed
    by the scripted action, as :class:`ScriptedResidual` gives them; a team that ended is reset in
    the same step (its last observation in ``infos["final_obs"]``)."""

    def __init__(self, task, base: str = "scripted"):
        self.task = task
        self.num_envs, self.n_robots, self.agents = task.num_envs, task.n_robots, task.agents
        self.bases = [ScriptedBase(task.n_robots, base) for _ in range(task.num_envs)]
        self.single_observation_space = residual_observation_space(task.single_observation_space)
        self.single_action_space = RESIDUAL_ACTION_SPACE

    def records(self, k: int):
        return self.task.records(k)

    def _observe(self, teams, obs: np.ndarray) -> np.ndarray:
        out = np.zeros((self.num_envs, self.n_robots, self.single_observation_space.shape[0]), np.float32)
        for k in teams:
            rows = self.bases[k].observe(dict(zip(self.agents, obs[k])))
            out[k] = np.stack([rows[a] for a in self.agents])
        return out

    def reset(self, seed=None, options=None):
        obs, infos = self.task.reset(seed=seed, options=options)
        for b, s in zip(self.bases, self.task.episode_seed.tolist()):
            b.reset(s)
        return self._observe(range(self.num_envs), obs), infos

    def step(self, residuals):
        r = np.asarray(residuals)
        E, n = self.num_envs, self.n_robots
        if r.shape != (E, n, BASE_DIM):
            raise ValueError(f"residuals: expected shape ({E}, {n}, {BASE_DIM}), got {r.shape}")
        actions = np.stack(
            [np.stack(list(b.compose(dict(zip(self.agents, r[k]))).values())) for k, b in enumerate(self.bases)]
        )
        obs, rewards, terms, truncs, infos = self.task.step(actions)
        ended = np.flatnonzero(terms | truncs).tolist()
        final = self._observe(ended, infos["final_obs"]) if ended else None  # the base sees the last step
        for k in ended:
            self.bases[k].reset(int(infos["episode_seed"][k]))
        out = self._observe(range(E), obs)
        if ended:
            infos["final_obs"] = final
        return out, rewards, terms, truncs, infos
