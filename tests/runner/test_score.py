"""coopfdi score: the bank's own columns score as the layer-1 campaign's table; the truth scores
perfectly, the truth one second late one second late; bad prediction files are named."""

import json

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
import pyarrow.csv as pcsv  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402

from coopfdi_env import cli  # noqa: E402
from coopfdi_env.runner import dataset  # noqa: E402
from coopfdi_env.runner.batched import layer1_batch  # noqa: E402
from coopfdi_env.runner.metrics import layer1_summary  # noqa: E402
from coopfdi_env.runner.score import load_truth, score  # noqa: E402
from coopfdi_env.sim.faults import FAULTS  # noqa: E402

from helpers.scoring import assert_per_class_equal  # noqa: E402

N = 40


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    dataset.write_split("layer1", "test", out, episodes=N, workers=1)
    return out


def _truth_predictions(truth, delay_s=0.0, names=True):
    active = (truth["fault"] >= 0) & (truth["t"] >= truth["onset_s"] + delay_s - 1e-9)
    iso = np.where(active, truth["fault"], -1)
    return {
        "episode": truth["episode"],
        "robot": truth["robot"],
        "t": truth["t"],
        "detected": active,
        "isolated": [FAULTS[c] if c >= 0 else None for c in iso] if names else iso,
    }


def test_bank_columns_score_as_the_layer1_campaign(data):
    """The test split's bank columns, scored, give the layer-1 table of `coopfdi reproduce` for the same
    runs (the split's block seed, runs 0..N-1, the pymunk plant), figure by figure."""
    truth = load_truth(data, "test", reference=True)
    result = score(truth, truth["predictions"])
    config = dataset._layer1_config(dataset.SPLITS["test"][0])
    summary = layer1_summary(layer1_batch(config, [("layer1", "pymunk", "", i) for i in range(N)]), "bank")
    o = result["overall"]
    assert result["runs"] == summary["runs"] == N
    assert o["false_alarm_runs"] == summary["false_alarms"]
    assert o["false_alarms_healthy_runs"] == summary["false_alarms_healthy_runs"]
    assert o["false_alarms_before_onset"] == summary["false_alarms_before_onset"]
    assert o["missed_detections"] == summary["missed_detections"]
    assert o["detected_not_isolated"] == summary["detected_not_isolated"]
    assert o["correct_percent"] == summary["correct_percent"]
    m = np.array(result["confusion_counts"])
    np.testing.assert_array_equal(m[:8, :8], summary["confusion_counts"])  # none + the actuator faults
    assert m[8:].sum() == 0 and m[:, 8:].sum() == 0
    assert_per_class_equal(result, summary)
    assert summary["detection_time_stats"]["right_wheel_stuck"]["n"] > 0  # the comparison is not empty


def test_truth_scores_perfectly_and_one_second_late(data):
    truth = load_truth(data, "test")
    perfect = score(truth, _truth_predictions(truth))
    o = perfect["overall"]
    assert o["false_alarm_runs"] == o["false_alarm_events"] == o["missed_detections"] == 0
    assert o["detection_delay_s"]["n"] == perfect["faulty_runs"] > 0
    assert o["detection_delay_s"]["max"] == 0.0 and o["isolation_accuracy"] == 1.0 and o["correct_percent"] == 100.0
    late = score(truth, _truth_predictions(truth, delay_s=1.0, names=False))  # codes instead of names
    d = late["overall"]["detection_delay_s"]
    assert d["mean"] == d["median"] == d["p90"] == d["max"] == pytest.approx(1.0)
    assert late["overall"]["false_alarm_runs"] == 0 and late["overall"]["missed_detections"] == 0
    # a detector that fires at once everywhere: every healthy hour counts one false alarm per run
    eager = {**_truth_predictions(truth), "detected": np.ones(len(truth["t"]), bool)}
    e = score(truth, eager)["overall"]
    assert e["false_alarm_runs"] == e["false_alarm_events"] == N
    assert e["false_alarms_per_hour"] == pytest.approx(N / e["healthy_hours"], rel=1e-3)


def test_bad_predictions_are_named(data):
    truth = load_truth(data, "test")
    good = _truth_predictions(truth)
    missing = {k: v for k, v in good.items() if k != "detected"}
    with pytest.raises(
        ValueError, match="expected columns episode, robot, t \\(or step\\), detected, isolated; missing detected"
    ):
        score(truth, missing)
    names = list(good["isolated"])
    names[5] = "left_wheel_wobble"
    with pytest.raises(ValueError, match="row 5: expected a fault name .* got 'left_wheel_wobble'"):
        score(truth, {**good, "isolated": names})
    wrong = good["episode"].copy()
    wrong[wrong == 3] = N + 7
    with pytest.raises(ValueError, match=f"expected the split's episodes 0..{N - 1}, got episode {N + 7}"):
        score(truth, {**good, "episode": wrong})
    short = {k: (v[:-1] if not isinstance(v, list) else v[:-1]) for k, v in good.items()}
    with pytest.raises(ValueError, match="one row per \\(episode, robot, step\\)"):
        score(truth, short)
    with pytest.raises(ValueError, match="expected a multiple of 0.1 s, got 0.15"):
        score(truth, {**good, "t": np.r_[0.15, good["t"][1:]]})


def test_cli_score_csv_and_parquet(data, tmp_path, capsys):
    truth = load_truth(data, "test")
    pred = _truth_predictions(truth, delay_s=1.0)
    table = pa.table({"episode": pred["episode"], "robot": pred["robot"], "t": pred["t"],
                      "detected": pred["detected"], "isolated": pa.array(pred["isolated"], pa.string())})  # fmt: skip
    pcsv.write_csv(table, tmp_path / "p.csv")
    pq.write_table(table, tmp_path / "p.parquet")
    for name in ("p.csv", "p.parquet"):
        out = tmp_path / f"{name}.json"
        assert (
            cli.main(["score", str(tmp_path / name), "--split", "test", "--data", str(data), "--json", str(out)]) == 0
        )
        result = json.loads(out.read_text())
        assert result["setting"] == "layer1" and result["overall"]["detection_delay_s"]["mean"] == pytest.approx(1.0)
        assert "detection delay" in capsys.readouterr().out
    bad = table.drop_columns(["isolated"])
    pcsv.write_csv(bad, tmp_path / "bad.csv")
    assert cli.main(["score", str(tmp_path / "bad.csv"), "--split", "test", "--data", str(data)]) == 2
    assert "missing isolated" in capsys.readouterr().err
    assert cli.main(["score", str(tmp_path / "p.csv"), "--split", "val", "--data", str(data)]) == 2
    assert "expected one dataset file for split 'val'" in capsys.readouterr().err
