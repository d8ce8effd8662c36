"""Scenario files (``coopfdi_env.sim.scenario``): the shipped example, reset from a file, bad files named."""

from pathlib import Path

import numpy as np
import pytest

import coopfdi_env
from coopfdi_env.sim.scenario import load_scenario

EXAMPLE = Path(__file__).resolve().parents[2] / "scenarios" / "beyond_the_paper.yml"


def _write(tmp_path, text):
    path = tmp_path / "s.yml"
    path.write_text(text)
    return path


def test_the_shipped_example_loads_and_resets_as_its_options():
    sc = load_scenario(EXAMPLE)
    assert sc["duration_s"] == 40.0 and len(sc["faults"]) == 3 and sc["poses"] == {"robot_0": (1.0, 1.0, 90.0)}
    a = coopfdi_env.parallel_env(plant="kinematic")
    b = coopfdi_env.parallel_env(plant="kinematic")
    obs_a, infos_a = a.reset(seed=4, options={"scenario": str(EXAMPLE)})
    obs_b, infos_b = b.reset(seed=4, options={"faults": sc["faults"], "poses": sc["poses"]})
    assert all(np.array_equal(obs_a[k], obs_b[k]) for k in obs_a) and infos_a == infos_b
    assert [f["fault"] for f in infos_a["robot_1"]["truth"]["faults"]] == ["right_wheel_slip", "sonar_stuck"]
    batch = coopfdi_env.batched_env(2, plant="kinematic", layers="none")
    obs, _ = batch.reset(seed=4, options={"scenario": EXAMPLE})
    assert np.array_equal(obs[0], np.stack([obs_a[k] for k in sorted(obs_a)]))


@pytest.mark.parametrize(
    "text,match",
    [
        (
            "faults:\n  - {agent: robot_1, fault: wheel_fire, onset_s: 1.0}\n",
            r"unknown fault 'wheel_fire'; expected one of right_wheel_slip",
        ),
        (
            "faults:\n  - {agent: robot_7, fault: sonar_stuck, onset_s: 1.0, magnitude: 1.0}\n",
            r"unknown agent 'robot_7'; expected one of robot_0, robot_1, robot_2",
        ),
        (
            "faults:\n  - {agent: robot_1, fault: sonar_stuck, onset_s: -1.0, magnitude: 1.0}\n",
            r"expected onset_s >= 0",
        ),
        (
            "duration_s: 10\nfaults:\n  - {agent: robot_1, fault: sonar_stuck, onset_s: 20.0, magnitude: 1.0}\n",
            r"episode length 10.0 s",
        ),
        (
            "faults:\n  - {agent: robot_1, fault: right_wheel_slip, onset_s: 1.0, magnitude: 1.2}\n",
            r"traction fraction in \(0, 1\)",
        ),
        (
            "faults:\n  - {agent: robot_1, fault: sonar_offset, onset_s: 1.0, magnitude: 0.1, profile: slow}\n",
            r"unknown profile 'slow'; expected one of abrupt, incipient, intermittent",
        ),
        (
            "fautls: []\n",
            r"unknown key\(s\) \['fautls'\]; expected some of \['description', 'duration_s', 'faults', 'poses'\]",
        ),
        ("poses:\n  robot_0: [1.0, 1.0]\n", r"poses\[robot_0\]: expected \[x_m, y_m, heading_deg\]"),
        ("duration_s: -3\n", r"duration_s: expected a time > 0 s"),
        ("- just\n- a list\n", r"expected a mapping"),
        ("faults: [unclosed\n", r"not valid YAML"),
    ],
)
def test_a_bad_file_is_named_with_what_is_valid_and_the_env_stays_as_it_was(tmp_path, text, match):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError, match=match):
        load_scenario(path)
    env = coopfdi_env.parallel_env(plant="kinematic")
    env.reset(seed=1)
    before = env.sim.faults
    with pytest.raises(ValueError, match=match):
        env.reset(seed=2, options={"scenario": str(path)})
    assert env.sim.faults == before
    env.step({a: np.zeros(2) for a in env.agents})


def test_a_missing_file_a_non_path_and_a_key_given_twice_are_errors(tmp_path):
    with pytest.raises(ValueError, match="cannot read it"):
        load_scenario(tmp_path / "nope.yml")
    with pytest.raises(TypeError, match="expected the path of a YAML file"):
        load_scenario(3)
    env = coopfdi_env.parallel_env(plant="kinematic")
    with pytest.raises(ValueError, match="'faults' is given both in the scenario"):
        env.reset(seed=1, options={"scenario": str(EXAMPLE), "faults": []})
    path = _write(tmp_path, "description: healthy\nfaults: []\n")
    _, infos = env.reset(seed=1, options={"scenario": str(path)})
    assert all(infos[a]["truth"]["fault"] is None for a in env.agents)
