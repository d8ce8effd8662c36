"""coopfdi learned: the learned layer-1 detector trains deterministically on a tiny train split, runs
the same online as offline, writes predictions the scorer takes, beats never detecting and the same
pipeline on shuffled labels on held-out runs, and names bad inputs; CUSUM replayed over the logged
rows scores as the layer-1 campaign's CUSUM on the same runs."""

import json

import numpy as np
import pytest

pytest.importorskip("pyarrow")
pytest.importorskip("sklearn")

from coopfdi_env import cli  # noqa: E402
from coopfdi_env.fdi.learned import LearnedDetector, RuleParams, episode_features  # noqa: E402
from coopfdi_env.runner import dataset, learned  # noqa: E402
from coopfdi_env.runner.batched import layer1_batch  # noqa: E402
from coopfdi_env.runner.metrics import layer1_summary  # noqa: E402
from coopfdi_env.runner.score import load_predictions, load_truth, score  # noqa: E402
from coopfdi_env.sim.config import RobotParams, noise_preset  # noqa: E402

N_TRAIN, N_VAL, N_TEST = 60, 30, 56  # the test split's first 56 hold 3 both_wheels_stuck runs
SMALL = {"max_iter": 30}  # a small classifier: the tests need seconds, not the docs' figures


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    for split, n in (("train", N_TRAIN), ("val", N_VAL), ("test", N_TEST)):
        dataset.write_split("layer1", split, out, episodes=n, workers=1)
    return out


@pytest.fixture(scope="module")
def bundle(data):
    return learned.train(data, window=10, hgb=SMALL)


def test_training_is_deterministic(data, bundle, tmp_path):
    """Two fits on the same rows give the same predictions, byte for byte, and the same rule."""
    again = learned.train(data, window=10, hgb=SMALL)
    assert again["settings"]["rule"] == bundle["settings"]["rule"]
    a = learned.write_predictions(learned.predict(bundle, data, "test"), tmp_path / "a.parquet")
    b = learned.write_predictions(learned.predict(again, data, "test"), tmp_path / "b.parquet")
    assert a.read_bytes() == b.read_bytes()


def test_online_detector_matches_offline_predictions(data, bundle):
    """LearnedDetector fed the rows step by step (as layer1_rollouts would) gives predict's outputs."""
    s = bundle["settings"]
    runs = learned.load_runs(data, "layer1", "test")
    R, K = runs["valid"].shape
    det = LearnedDetector(
        robot=RobotParams(), dt_s=0.1, noise=noise_preset("paper_layer1"), n_robots=R,
        model=bundle["classifier"], classes=s["classes"], window=s["window"], rule=RuleParams(**s["rule"]),
    )  # fmt: skip
    det.reset()
    index = {name: j for j, name in enumerate(s["classes"][1:])}
    detected = np.zeros((R, K), bool)
    isolated = np.full((R, K), -1)
    for k in range(K):
        d = det.update(runs["y"][:, k].astype(np.float64), runs["u"][:, k].astype(np.float64))
        detected[:, k] = d.detected
        isolated[:, k] = [-1 if x is None else index[x] for x in d.isolated]
    online = learned.predictions_table(runs, detected, isolated, tuple(s["classes"]))
    offline = learned.predict(bundle, data, "test")
    np.testing.assert_array_equal(online["detected"], offline["detected"])
    assert online["isolated"] == offline["isolated"]


def test_window_features_do_not_see_the_future():
    """Row k's features depend on steps 1..k only: changing step k + 1 leaves rows 0..k as they were."""
    rng = np.random.default_rng(0)
    y, u = rng.normal(size=(2, 30, 3)), rng.normal(size=(2, 30, 2))
    a = episode_features(y, u, RobotParams(), 7)
    y[:, 20:] += 5.0
    b = episode_features(y, u, RobotParams(), 7)
    np.testing.assert_array_equal(a[:, :20], b[:, :20])
    assert not np.array_equal(a[:, 20], b[:, 20])


def test_predictions_score_through_the_cli(data, bundle, tmp_path, capsys):
    """`coopfdi learned predict` writes the scorer's format; `coopfdi score` takes it."""
    model = tmp_path / "m.joblib"
    learned.save_model(bundle, model)
    settings = json.loads((tmp_path / "m.joblib.json").read_text())
    assert settings["setting"] == "layer1" and settings["rule_chosen_on"]["split"] == "val"
    pred = tmp_path / "p.parquet"
    assert cli.main(["learned", "predict", str(model), "--data", str(data), "--split", "test", "--out", str(pred)]) == 0
    cols = load_predictions(pred)
    assert {"episode", "robot", "t", "detected", "isolated"} <= set(cols)
    js = tmp_path / "s.json"
    assert cli.main(["score", str(pred), "--split", "test", "--data", str(data), "--json", str(js)]) == 0
    result = json.loads(js.read_text())
    assert result["runs"] == N_TEST
    capsys.readouterr()


def test_beats_never_detecting_and_shuffled_labels(data, bundle):
    """On the held-out test runs, the learned detector is right (final isolation right, no false alarm)
    on more runs than never detecting and than the same pipeline fitted on shuffled labels, each by an
    exact McNemar test at p < 0.01 (so at least 8 discordant runs, all or nearly all its way)."""
    truth = load_truth(data, "test")
    pred = learned.predict(bundle, data, "test")
    never = learned._never(pred)
    d = learned.paired_difference(truth, pred, never)
    assert d["only_a_right"] > d["only_b_right"] and d["mcnemar_p"] < 0.01, d
    shuffled = learned.train(data, window=10, hgb=SMALL, shuffle_labels=True)
    d = learned.paired_difference(truth, pred, learned.predict(shuffled, data, "test"))
    assert d["only_a_right"] > d["only_b_right"] and d["mcnemar_p"] < 0.01, d
    assert d["ci95"][0] > 0, d


def test_detects_both_wheels_stuck(data, bundle):
    """Every held-out both_wheels_stuck run is detected after its onset and isolated as such."""
    truth = load_truth(data, "test")
    result = score(truth, learned.predict(bundle, data, "test"))
    cell = result["per_class"].get("both_wheels_stuck")
    assert cell is not None and cell["runs"] >= 2, "the tiny test split has no both_wheels_stuck runs to check"
    assert cell["missed_detections"] == 0 and cell["false_alarm_runs"] == 0
    assert cell["isolation_accuracy"] == 1.0


def test_cusum_replayed_on_the_rows_scores_as_the_campaign(data):
    """CUSUM fed the file's float32 readings gives the layer-1 campaign's CUSUM table on the same runs
    (false alarms, misses, the confusion matrix), for the test split's first episodes."""
    truth = load_truth(data, "test")
    result = score(truth, learned.replay("cusum", data, "test"))
    config = {**dataset._layer1_config(dataset.SPLITS["test"][0]), "detector": "cusum", "compare": ()}
    summary = layer1_summary(layer1_batch(config, [("layer1", "pymunk", "", i) for i in range(N_TEST)]), "cusum")
    o = result["overall"]
    assert o["false_alarm_runs"] == summary["false_alarms"]
    assert o["missed_detections"] == summary["missed_detections"]
    np.testing.assert_array_equal(np.array(result["confusion_counts"])[:8, :8], summary["confusion_counts"])


def test_bad_inputs_are_named(data, bundle, tmp_path):
    pred = learned.write_predictions(learned.predict(bundle, data, "test"), tmp_path / "p.parquet")
    with pytest.raises(ValueError, match="episode"):  # test predictions against the val split
        score(load_truth(data, "val"), load_predictions(pred))
    with pytest.raises(ValueError, match="trained on the 'layer1' setting"):
        learned.predict(bundle, data, "test", setting="team")
    with pytest.raises(ValueError, match="setting: expected 'layer1'"):
        learned.train(data, "team", hgb=SMALL)
    (tmp_path / "junk.joblib").write_text("not a model")
    with pytest.raises(ValueError, match="MODEL: expected"):
        learned.load_model(tmp_path / "junk.joblib")
    with pytest.raises(ValueError, match="unseen"):
        learned.predict(bundle, data, "unseen")
    with pytest.raises(ValueError, match="RuleParams.k"):
        RuleParams(k=0)
