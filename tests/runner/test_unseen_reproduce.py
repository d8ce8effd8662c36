"""coopfdi reproduce --faults unseen: the layer-1 campaign's run i draws its faults as episode i of the
dataset's layer-1 unseen split (the same function), the records carry the fault specs and score as
``coopfdi score`` scores that split, the local and batched backends and any workers give the same
records, the option is absent from the default config, and bad input is a ValueError."""

import json

import numpy as np
import pytest

from coopfdi_env import cli
from coopfdi_env.runner.batched import layer1_batch
from coopfdi_env.runner.config import ReproduceConfig
from coopfdi_env.runner.dataset_schema import LAYER1_UNSEEN_FAULTS, SPLITS
from coopfdi_env.runner.metrics import layer1_summary
from coopfdi_env.runner.tasks import draw_unseen_scenario, layer1_draw, run_task
from coopfdi_env.sim.config import RobotParams
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, parse_faults

from helpers.scoring import assert_per_class_equal

N = 36  # runs compared with coopfdi score (a few two-fault runs among them)
RUNS = 8
ARGS = ["--faults", "unseen", "--runs", str(RUNS), "--plant", "pymunk", "--no-figures", "--quiet"]


def _config(**kw):
    return ReproduceConfig(plants=("pymunk",), campaigns=("layer1",), faults="unseen", **kw)


def test_config_field_and_bad_input():
    assert "faults" not in ReproduceConfig().as_dict() and "faults" not in ReproduceConfig().fingerprint()
    assert ReproduceConfig(faults="paper").as_dict() == ReproduceConfig().as_dict()
    assert _config().as_dict()["faults"] == _config().fingerprint()["faults"] == "unseen"
    with pytest.raises(ValueError, match="faults: expected one of paper, unseen, got 'mild'"):
        ReproduceConfig(faults="mild")
    with pytest.raises(ValueError, match=r"layer-1 campaign only; expected campaigns \('layer1',\)"):
        ReproduceConfig(faults="unseen")  # the default campaigns: all four
    with pytest.raises(ValueError, match="faults: expected 'paper' or 'unseen'"):
        layer1_draw({"seed": 0, "faults": "mild"}, 0)


def test_run_i_is_the_unseen_split_episode_i():
    """The draw is draw_unseen_scenario's with the dataset's LAYER1_UNSEEN_FAULTS (the dataset's
    ``_layer1_chunk`` calls the same); the record's ``faults`` parse back to the same specs."""
    config = _config(seed=SPLITS["unseen"][0]).as_dict()
    kinds = set()
    for i in range(N):
        specs, seed = draw_unseen_scenario(config, i, LAYER1_UNSEEN_FAULTS)
        assert layer1_draw(config, i) == (seed, specs)
        kinds |= {s.profile for s in specs} | ({"two"} if len(specs) == 2 else set())
    assert kinds >= {"abrupt", "incipient", "intermittent", "two"}  # the draw is not the paper's
    rec = next(run_task(config, ("layer1", "pymunk", "", i)) for i in range(N) if len(layer1_draw(config, i)[1]) == 2)
    specs = layer1_draw(config, rec["index"])[1]
    back = parse_faults(rec["faults"], ("robot_0",), RobotParams().sonar_range_m)
    assert tuple(back) == specs and rec["fault"] == specs[0].fault and rec["onset_s"] == specs[0].onset_s
    paper = ReproduceConfig(plants=("pymunk",), campaigns=("layer1",)).as_dict()
    assert "faults" not in run_task(paper, ("layer1", "pymunk", "", 0))  # the paper's record, as before


def test_two_fault_scoring_rule():
    """Right if the final isolation names one of the run's faults (off the diagonal too); the isolation
    time counts where it is right; a paper record (no ``faults``) is right on the diagonal only."""

    def rec(i, fault, faults, isolated):
        o = {"isolated": isolated, "false_alarm": False, "detection_s": 0.3, "isolation_s": 0.5,
             "first_detection_s": 2.3, "probe": "idle"}  # fmt: skip
        r = {"index": i, "fault": fault, "onset_s": 2.0, "steps": 1, "planned_steps": 1, "detectors": {"d": o}}
        return r if faults is None else {**r, "faults": [{"agent": "robot_0", "fault": f} for f in faults]}

    a, b, c = ACTUATOR_FAULTS[0], ACTUATOR_FAULTS[6], ACTUATOR_FAULTS[3]
    unseen = layer1_summary([rec(0, a, [a, b], b), rec(1, a, [a, b], c), rec(2, a, [a], a)], "d")
    assert unseen["correct_percent"] == round(100 * 2 / 3, 2) and unseen["runs_with_two_faults"] == 2
    assert unseen["isolation_time_stats"][a]["n"] == 2 and unseen["confusion_counts"][1][7] == 1
    paper = layer1_summary([rec(0, a, None, b), rec(1, a, None, a)], "d")
    assert paper["correct_percent"] == 50.0 and "runs_with_two_faults" not in paper


def test_unseen_records_score_as_coopfdi_score(tmp_path):
    """The bank's columns of the dataset's unseen split, scored, give the layer-1 table of the campaign
    at the split's block seed with --faults unseen, figure for figure (as tests/runner/test_score.py
    checks for the paper's test split)."""
    pytest.importorskip("pyarrow")
    from coopfdi_env.runner import dataset
    from coopfdi_env.runner.score import load_truth, score

    dataset.write_split("layer1", "unseen", tmp_path, episodes=N, workers=1)
    truth = load_truth(tmp_path, "unseen", reference=True)
    result = score(truth, truth["predictions"])
    config = _config(seed=SPLITS["unseen"][0], compare=()).as_dict()
    summary = layer1_summary(layer1_batch(config, [("layer1", "pymunk", "", i) for i in range(N)]), "bank")
    o = result["overall"]
    assert result["runs"] == summary["runs"] == N
    assert summary["runs_with_two_faults"] == result["per_kind"]["two_faults"]["runs"] > 0
    assert o["false_alarm_runs"] == summary["false_alarms"]
    assert o["false_alarms_healthy_runs"] == summary["false_alarms_healthy_runs"]
    assert o["false_alarms_before_onset"] == summary["false_alarms_before_onset"]
    assert o["missed_detections"] == summary["missed_detections"] > 0  # the unseen faults are harder
    assert o["detected_not_isolated"] == summary["detected_not_isolated"]
    assert o["correct_percent"] == summary["correct_percent"] < 100.0
    m = np.array(result["confusion_counts"])
    np.testing.assert_array_equal(m[:8, :8], summary["confusion_counts"])
    assert_per_class_equal(result, summary)


def _records(folder):
    lines = (folder / "runs.jsonl").read_text().splitlines()
    return json.loads(lines[0]), sorted((json.loads(x) for x in lines[1:]), key=lambda r: r["index"])


def test_backends_and_workers_give_the_same_records(tmp_path):
    outs = {}
    for name, extra in {"local1": ["--workers", "1"], "local2": ["--workers", "2"],
                        "batched": ["--backend", "batched", "--workers", "1"]}.items():  # fmt: skip
        outs[name] = tmp_path / name
        assert cli.main(["reproduce", *ARGS, *extra, "--out", str(outs[name])]) == 0
    header, recs = _records(outs["local1"])
    assert header["fingerprint"]["faults"] == "unseen" and len(recs) == RUNS
    assert all("faults" in r for r in recs) and any(r["faults"] for r in recs)
    assert _records(outs["local2"]) == _records(outs["batched"]) == (header, recs)
    res = json.loads((outs["local1"] / "results.json").read_text())
    assert res["config"]["campaigns"] == ["layer1"] and list(res["plants"]["pymunk"]) == ["layer1", "layer1_comparison"]
    report = (outs["local1"] / "report.md").read_text()
    assert "**The runs' faults are not the paper's** (`--faults unseen`)" in report
    assert "mode drawn uniformly among M0..M7" not in report


def test_cli_refuses_other_campaigns(tmp_path, capsys):
    code = cli.main(["reproduce", *ARGS, "--campaigns", "layer1,bumper", "--out", str(tmp_path / "x")])
    assert code == 2 and "layer-1 campaign only" in capsys.readouterr().err
