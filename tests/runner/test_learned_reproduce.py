"""coopfdi reproduce --learned MODEL: a tiny trained model runs in the layer-1 campaign beside the bank
and CUSUM; its records are the same on one or two workers and on the batched backend, it leaves the
other detectors' outcomes as they were, its row lands in results.json and report.md, and the default
config has no trace of the option."""

import json

import pytest

pytest.importorskip("pyarrow")
pytest.importorskip("sklearn")

from coopfdi_env import cli  # noqa: E402
from coopfdi_env.runner import dataset, learned  # noqa: E402
from coopfdi_env.runner.batched import layer1_batch  # noqa: E402
from coopfdi_env.runner.config import ReproduceConfig  # noqa: E402
from coopfdi_env.runner.tasks import run_task  # noqa: E402

RUNS = 16
ARGS = ["--runs", str(RUNS), "--plant", "pymunk", "--campaigns", "layer1", "--no-figures", "--quiet"]


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """A 20-iteration model fitted on the train split's first 40 episodes, its rule chosen on val's 20."""
    data = tmp_path_factory.mktemp("ds")
    dataset.write_split("layer1", "train", data, episodes=40, workers=1)
    dataset.write_split("layer1", "val", data, episodes=20, workers=1)
    path = data / "model.joblib"
    learned.save_model(learned.train(data, window=5, hgb={"max_iter": 20}), path)
    return path


def _records(folder):
    lines = (folder / "runs.jsonl").read_text().splitlines()
    recs = [{k: v for k, v in json.loads(x).items() if k != "type"} for x in lines[1:]]  # "type": "run"
    return json.loads(lines[0]), sorted(recs, key=lambda r: r["index"])


@pytest.fixture(scope="module")
def one_worker(model, tmp_path_factory):
    out = tmp_path_factory.mktemp("one")
    assert cli.main(["reproduce", *ARGS, "--learned", str(model), "--workers", "1", "--out", str(out)]) == 0
    return out


def test_learned_row_in_results_and_report(one_worker, model):
    res = json.loads((one_worker / "results.json").read_text())
    assert res["config"]["learned"] == str(model) and len(res["config"]["learned_sha256"]) == 64
    comp = res["plants"]["pymunk"]["layer1_comparison"]
    assert list(comp) == ["bank", "cusum", "learned"]
    header, recs = _records(one_worker)
    assert header["fingerprint"]["learned_sha256"] == res["config"]["learned_sha256"]
    assert all(set(r["detectors"]) == {"bank", "cusum", "learned"} for r in recs)
    # it ran: it detected something in some faulty run (a detector that never answers would not)
    assert any(r["detectors"]["learned"]["first_detection_s"] is not None for r in recs if r["fault"])
    report = (one_worker / "report.md").read_text()
    assert "| `learned` |" in report and "Layer-1 detector `learned` beside them" in report


def test_two_workers_give_the_same_records(one_worker, model, tmp_path):
    assert cli.main(["reproduce", *ARGS, "--learned", str(model), "--workers", "2", "--out", str(tmp_path)]) == 0
    assert _records(tmp_path) == _records(one_worker)


def test_batched_backend_gives_the_scalar_records(one_worker, model):
    """The learned detector as one detector over a batch of runs gives each run's scalar record."""
    config = ReproduceConfig(plants=("pymunk",), campaigns=("layer1",), learned=str(model)).as_dict()
    tasks = [("layer1", "pymunk", "", k) for k in range(RUNS)]
    assert layer1_batch(config, tasks) == [run_task(config, t) for t in tasks] == _records(one_worker)[1]


def test_the_other_detectors_are_untouched(one_worker, tmp_path):
    """Without --learned, the bank's and CUSUM's outcomes are the same, run for run (the learned
    detector's tracking isolation only lets the runs go on to their planned end)."""
    assert cli.main(["reproduce", *ARGS, "--workers", "1", "--out", str(tmp_path)]) == 0
    header, plain = _records(tmp_path)
    _, with_learned = _records(one_worker)
    assert "learned" not in header["fingerprint"] and "learned_sha256" not in header["fingerprint"]
    for a, b in zip(plain, with_learned):
        assert a["key"] == b["key"] and a["seed"] == b["seed"] and a["fault"] == b["fault"]
        assert a["detectors"] == {k: v for k, v in b["detectors"].items() if k != "learned"}


def test_default_config_has_no_learned_key():
    d = ReproduceConfig().as_dict()
    assert "learned" not in d and "learned_sha256" not in d
    assert "learned" not in ReproduceConfig().detectors


def test_bad_models(model, tmp_path):
    junk = tmp_path / "junk.joblib"
    junk.write_text("not a model")
    with pytest.raises(ValueError, match="MODEL: expected a model file"):
        ReproduceConfig(learned=str(junk))
    with pytest.raises(ValueError, match="no such file"):
        ReproduceConfig(learned=str(tmp_path / "missing.joblib"))
    with pytest.raises(TypeError, match="learned: expected the path"):
        ReproduceConfig(learned=5)
    with pytest.raises(ValueError, match="got 'learned'"):  # the name is no spec: only --learned MODEL adds it
        ReproduceConfig(learned=str(model), compare=("bank", "learned"))
    config = ReproduceConfig(plants=("pymunk",), campaigns=("layer1",), learned=str(model)).as_dict()
    config["learned_sha256"] = "0" * 64
    with pytest.raises(ValueError, match="changed since the run began"):
        run_task(config, ("layer1", "pymunk", "", 0))


def test_learned_on_the_unseen_faults(model):
    """--faults unseen --learned: the batched backend gives the scalar records, the learned detector's
    outcomes among them, on runs drawn as the unseen split's (two-fault runs scored by the specs)."""
    config = ReproduceConfig(plants=("pymunk",), campaigns=("layer1",), learned=str(model), faults="unseen").as_dict()
    tasks = [("layer1", "pymunk", "", k) for k in range(8)]
    recs = layer1_batch(config, tasks)
    assert recs == [run_task(config, t) for t in tasks]
    assert all("learned" in r["detectors"] and "faults" in r for r in recs) and any(r["faults"] for r in recs)
