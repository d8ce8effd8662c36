"""The option layer by hand, for the tests: the task by hand on the scalar FDI stack
(``tests.helpers.hand_task``) driven by an ``OptionDriver`` decision by decision, as the option layer's
manual (``coopfdi_env.task.options``) says. It shares the driver with the option layer and nothing
else (not the batch, not its loop), so an option layer that equals it equals the scalar task stack."""

from coopfdi_env.task.driver import OptionDriver
from coopfdi_env.task.readings import TeamReadings

from .hand_task import HandTask


class HandOptions:
    """``reset(seed, options)`` and ``step({agent: option})`` as ``ParallelTeamOptions``'s, on the scalar task env."""

    def __init__(self, params=None, **task_kwargs):
        self.task = HandTask(**task_kwargs)
        self.agents = list(self.task.possible_agents)
        sim = self.task.sim
        self.driver = OptionDriver(
            len(self.agents),
            params,
            memory_steps=self.task.memory_steps,
            max_cycles=sim.max_steps,
            camera_range_m=sim.robot.camera_range_m,
        )

    def _out(self, infos: dict) -> tuple[dict, dict]:
        for a, mask in zip(self.agents, self.driver.action_masks()):
            infos[a]["action_mask"] = mask
        return dict(zip(self.agents, self.driver.features())), infos

    def reset(self, seed=None, options=None):
        obs, infos = self.task.reset(seed=seed, options=options)
        self.driver.reset(self.task.episode_seed)
        self.driver.observe(TeamReadings.from_task_obs(obs))
        return self._out(infos)

    def step(self, choices: dict):
        self.driver.choose([choices[a] for a in self.agents])
        total, steps = dict.fromkeys(self.agents, 0.0), 0
        while steps < self.driver.p.decision_steps and self.task.agents:
            obs, rewards, terms, truncs, infos = self.task.step(self.driver.actions())
            steps += 1
            for a, r in rewards.items():
                total[a] += r
            self.driver.observe(TeamReadings.from_task_obs(obs))
        for i, a in enumerate(self.agents):
            infos[a]["options"] = {"steps": steps, "option": self.driver.names[int(self.driver.option[i])]}
        obs, infos = self._out(infos)
        return obs, total, terms, truncs, infos
