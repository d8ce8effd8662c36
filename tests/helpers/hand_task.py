"""The task by hand, for the tests: the FDI wrapper stack of the task's manual (``coopfdi_env.task.env``),
``ContinuousFDI(CooperativeFDI(parallel_env(...), observe=True), probe="policy", observe=True)`` (layer
1 alone for one robot), driven with the task's seeds and fault draws (``TaskFaults.sample`` from the
episode's seed), its reward (``TaskScorer`` fed the stack's nested infos and the diagnoser's meetings)
and its entries (``task_features`` from the meetings). It shares with the task env the plain parts
(the FDI wrappers and the parallel env, ``TaskFaults``, ``TaskScorer``, ``task_features``) and nothing
of the batch (``TaskEnv``, ``BatchedTeamEnv``, ``BatchScorer`` on array infos), so a task env
that equals it is the task's definition over the scalar stack."""

import numpy as np

from coopfdi_env.sim.envs import parallel_env
from coopfdi_env.task import DRAWN_SEED_LOW, MAX_CYCLES, RewardParams, TaskFaults, TaskScorer
from coopfdi_env.task.env import task_features
from coopfdi_env.task.faults import FAULT_SEED_KEY
from coopfdi_env.task.reward import TERMS
from coopfdi_env.wrappers import ContinuousFDI, CooperativeFDI, find_diagnoser


class HandTask:
    """``reset(seed, options)``, ``step({agent: action})``, ``records``, ``episode_seed`` and ``render()``
    as the task's parallel env's, on the scalar FDI stack (``n_robots=1``: layer 1 alone, as
    ``SingleDiagnosis-v0``)."""

    def __init__(self, *, rewards=None, faults=None, memory_steps=300, max_cycles=MAX_CYCLES, n_robots=3, **kw):
        core = parallel_env(max_cycles=max_cycles, n_robots=n_robots, **kw)
        self.team = n_robots > 1
        env = CooperativeFDI(core, observe=True) if self.team else core
        self.env = ContinuousFDI(env, probe="policy", observe=True)
        self.sim = self.env.unwrapped.sim
        self.diagnoser = find_diagnoser(self.env) if self.team else None
        self.possible_agents = list(self.env.possible_agents)
        self.faults = TaskFaults() if faults is None else faults
        self.memory_steps = memory_steps
        self.scorer = TaskScorer(self.possible_agents, RewardParams() if rewards is None else rewards, self.team)
        self.seed_rng = np.random.default_rng()
        self.episode_seed = None
        n = self.sim.n
        self.last_met = np.full((n, n), -(10**9), dtype=np.int64)
        self.last_partner = np.zeros((n, n), dtype=np.float32)

    @property
    def agents(self):
        return self.env.agents

    @property
    def records(self):
        return self.scorer.records

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()

    def _obs(self, obs: dict) -> dict:
        if not obs:
            return obs
        sim = self.sim
        if self.team:
            busy = np.zeros(sim.n, dtype=bool)
            for i, j, _ in self.diagnoser.active_meetings:
                busy[i] = busy[j] = True
            task = task_features(
                np.asarray(sim.step_count), self.last_met, self.last_partner, busy, sim.peer_order,
                self.memory_steps, sim.max_steps,
            )  # fmt: skip
        else:
            task = np.full((sim.n, 1), min(1.0, sim.step_count / sim.max_steps), np.float32)
        rows = np.concatenate([np.stack(list(obs.values())), task], axis=1).astype(np.float32)
        return dict(zip(obs, rows))

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.seed_rng = np.random.default_rng([int(seed), FAULT_SEED_KEY + 1])
            self.episode_seed = int(seed)
        else:
            self.episode_seed = int(self.seed_rng.integers(DRAWN_SEED_LOW, 2**62))
        options = {} if options is None else dict(options)
        if options.get("faults") is None:
            sim = self.sim
            options["faults"] = self.faults.sample(
                self.episode_seed, sim.agents, sim.robot.sonar_range_m, sensors=self.team, episode_s=sim.episode_s
            )
        obs, infos = self.env.reset(seed=self.episode_seed, options=options)
        self.last_met[...] = -(10**9)
        self.last_partner[...] = 0.0
        self.scorer.reset([infos[a] for a in self.possible_agents])
        for a in self.possible_agents:
            infos[a]["task"] = {"terms": dict.fromkeys(TERMS, 0.0), "episode_seed": self.episode_seed}
        return self._obs(obs), infos

    def step(self, actions: dict):
        obs, _, terms, truncs, infos = self.env.step(actions)
        sim, meetings = self.sim, []
        for m in self.diagnoser.last_meetings if self.team else ():
            i, j = m.robots
            meetings.append((i, j))
            self.last_met[i, j] = self.last_met[j, i] = sim.step_count
            self.last_partner[i] = self.last_partner[j] = 0.0
            self.last_partner[i, j] = self.last_partner[j, i] = 1.0
        agents = list(infos)
        r = self.scorer.step([infos[a] for a in agents], sim.time_s - sim.dt_s, sim.time_s, meetings)
        for a in agents:
            infos[a]["task"]["episode_seed"] = self.episode_seed
        return self._obs(obs), {a: float(r[k]) for k, a in enumerate(agents)}, terms, truncs, infos
