"""TeamReadings (coopfdi_env.task.readings): the option driver's input by name, the task observation's
entries as the FDI layers report them in the infos; a batch's readings are its teams'."""

import numpy as np
import pytest

from agents.scripted import make_scripted
from coopfdi_env.fdi.continuous import PROBE_STATES
from coopfdi_env.fdi.cooperative import SENSORS, STATUSES
from coopfdi_env.task import make_task_parallel_env
from coopfdi_env.task.batched import TaskEnv
from coopfdi_env.task.options import OptionDriver, TeamReadings


def test_the_readings_are_what_the_layers_report():
    """Over a scripted-huddle episode with a stuck wheel and a sonar offset: each robot's status,
    probe state and probabilities (as float32, as observed) are its infos' layer reports; ``met_now``
    marks the steps a meeting completed, for both robots."""
    env = make_task_parallel_env(max_cycles=200)
    faults = [
        {"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 1.0},
        {"agent": "robot_2", "fault": "sonar_offset", "onset_s": 0.0, "magnitude": 0.3},
    ]
    policy = make_scripted("scripted-huddle", 3, seed=4)
    policy.reset(4)
    obs, infos = env.reset(seed=4, options={"faults": faults})
    seen_status, seen_probe, meetings = set(), set(), 0
    while env.agents:
        r = TeamReadings.from_task_obs(obs)
        assert r.n == 3 and r.core.shape == (3, 11) and r.met_now.shape == (3, 2)
        for i, agent in enumerate(env.possible_agents):
            fdi = infos[agent]["fdi"]
            assert [STATUSES[s] for s in r.status[i]] == [fdi["cooperative"][s]["status"] for s in SENSORS]
            assert PROBE_STATES[r.probe[i]] == fdi["continuous"]["probe"]
            assert np.array_equal(r.probabilities[i], np.float32(fdi["continuous"]["probabilities"]))
            assert r.probe_running[i] == (fdi["continuous"]["probe"] == "running")
            assert np.array_equal(r.core[i], obs[agent][:11]) and r.sonar_m[i] == obs[agent][4]
        seen_status |= {STATUSES[s] for s in r.status.ravel()}
        seen_probe |= {PROBE_STATES[p] for p in r.probe}
        assert r.met_now.sum() % 2 == 0  # a meeting completes for both its robots
        meetings += int(r.met_now.sum()) // 2
        obs, _, _, _, infos = env.step(policy(obs))
    assert {"ok", "suspect"} <= seen_status and {"idle", "running"} <= seen_probe and meetings >= 1


def test_a_batch_s_readings_are_its_teams_and_bad_input_is_refused():
    batch = TaskEnv(2, plant="kinematic", max_cycles=20)
    obs, _ = batch.reset(seed=3)
    for _ in range(5):
        obs, *_ = batch.step(np.zeros((2, 3, 3), np.float32))
    both = TeamReadings.from_task_obs(obs)
    assert both.probe.shape == (2, 3)
    for k in range(2):
        one, team = TeamReadings.from_task_obs(obs[k]), both.team(k)
        for name in ("core", "status", "probabilities", "probe", "met_now"):
            assert np.array_equal(getattr(one, name), getattr(team, name)), name
    with pytest.raises(ValueError, match="43 entries"):
        TeamReadings.from_task_obs(obs[0][:, :40])
    driver = OptionDriver(3)
    with pytest.raises(TypeError, match="TeamReadings"):
        driver.observe({f"robot_{i}": row for i, row in enumerate(obs[0])})  # the observations themselves
    with pytest.raises(ValueError, match="one team"):
        driver.observe(both)
    driver.observe(both.team(1))
    assert driver.features().shape == (3, 82)
