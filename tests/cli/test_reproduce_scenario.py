"""``coopfdi reproduce --scenario``: the scenario's runs with both layers, scenario.json and scenario.md."""

import json
from pathlib import Path

from coopfdi_env import cli

EXAMPLE = Path(__file__).resolve().parents[2] / "scenarios" / "beyond_the_paper.yml"


def test_reproduce_runs_the_scenario_with_its_faults(tmp_path, capsys):
    argv = ["reproduce", "--scenario", str(EXAMPLE), "--runs", "2", "--plant", "kinematic", "--out", str(tmp_path)]
    assert cli.main([*argv, "--quiet"]) == 0
    result = json.loads((tmp_path / "scenario.json").read_text())
    assert result["schema"] == "coopfdi.scenario/1" and [r["seed"] for r in result["runs"]] == [0, 1]
    for run in result["runs"]:
        r1 = run["robots"]["robot_1"]
        assert [f["fault"] for f in r1["truth"]["faults"]] == ["right_wheel_slip", "sonar_stuck"]
        assert r1["truth"]["faults"][0]["profile"] == "incipient" and r1["truth"]["faults"][0]["level"] == 1.0
        assert run["robots"]["robot_0"]["truth"]["fault"] is None
        assert set(r1["layer2"]) == {"sonar", "compass"} and "isolated" in r1["layer1"]
    assert result["summary"]["kinematic"]["robot_0"]["runs"] == 2
    assert "| robot_2 | compass_offset (incipient from 3.0 s" in (tmp_path / "scenario.md").read_text()


def test_a_bad_scenario_is_named(tmp_path, capsys):
    bad = tmp_path / "bad.yml"
    bad.write_text("faults:\n  - {agent: robot_1, fault: sonar_stuck, onset_s: 1.0}\n")
    assert cli.main(["reproduce", "--scenario", str(bad), "--runs", "1", "--out", str(tmp_path), "--quiet"]) == 2
    assert "sonar_stuck needs a magnitude" in capsys.readouterr().err
