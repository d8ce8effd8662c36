"""The benchmark runner: coopfdi reproduce and sweep end to end, schema, determinism, resume, errors."""

import csv
import json

import numpy as np
import pytest

from coopfdi_env import cli
from coopfdi_env.fdi.detectors import BankDetector
from coopfdi_env.fdi.models import BankParams
from coopfdi_env.runner.layer1 import layer1_env, layer1_rollout, replay_decisions
from coopfdi_env.runner.layer2 import layer2_run
from coopfdi_env.runner.metrics import layer1_summary
from coopfdi_env.runner.tasks import pairwise_false_alarms, pairwise_setup
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, SENSOR_FAULTS

from helpers.stats import binomial

SMALL = ["--runs", "6", "--pairwise-draws", "2000", "--no-figures", "--quiet"]


def _code(argv):
    """The exit code of ``coopfdi argv``, whether argparse exits or main returns."""
    try:
        return cli.main(argv)
    except SystemExit as exc:
        return exc.code


def _results(folder):
    res = json.loads((folder / "results.json").read_text())
    res.pop("execution")
    return res


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    assert cli.main(["reproduce", "--quick", "--workers", "2", "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """An uninterrupted small run in one process: the reference for the determinism tests."""
    out = tmp_path_factory.mktemp("small")
    assert cli.main(["reproduce", *SMALL, "--workers", "1", "--out", str(out)]) == 0
    return out


def test_quick_end_to_end(quick, capsys):
    for name in ("results.json", "report.md", "runs.jsonl"):
        assert (quick / name).stat().st_size > 100
    res = json.loads((quick / "results.json").read_text())
    assert set(res["figures"]) == {
        "probabilities_fault3",
        "probabilities_fault7",
        "probabilities_bumper",
        "confusion_layer1",
        "confusion_layer2",
        "confusion_bumper",
        "detection_times",
    }
    for fname in res["figures"].values():
        assert (quick / fname).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (quick / "report.md").read_text()
    assert "eq. 13" in report and "Table I" in report and "Virtual bumper" in report
    assert "`cusum`" in report  # the detector comparison row
    lines = (quick / "runs.jsonl").read_text().splitlines()
    assert json.loads(lines[0])["type"] == "header"
    # l1 (2 plants), l2 (2 counts), bumper, pairwise (2 counts), the closed loop (6, --quick)
    assert len(lines) - 1 == res["execution"]["new_runs"] == 24 * 2 + 24 * 2 + 24 + 2 + 6
    assert "Layer 2 in closed loop" in report


def test_results_schema(quick):
    res = json.loads((quick / "results.json").read_text())
    assert res["schema"] == "coopfdi.reproduce/1"
    assert res["config"]["runs"] == 24 and res["config"]["plants"] == ["pymunk", "kinematic"]
    assert res["paper"]["layer1"]["confusion_percent"][3] == [0, 0, 0, 98.1, 0, 0, 1.9, 0]
    assert res["paper"]["layer1"]["detection_time_s"]["right_wheel_slip"] == 1.1
    for plant in ("pymunk", "kinematic"):
        sec = res["plants"][plant]
        l1 = sec["layer1"]
        assert l1["runs"] == 24 and len(l1["confusion_percent"]) == 8
        for row, n in zip(l1["confusion_percent"], l1["runs_per_mode"]):
            assert len(row) == 8 and (n == 0 or abs(sum(row) - 100.0) < 0.1)
        assert isinstance(l1["false_alarms"], int)
        assert set(l1["detection_time_s"]) == set(l1["isolation_time_s"]) == set(ACTUATOR_FAULTS)
        assert set(sec["layer1_comparison"]) == {"bank", "cusum"}
        l2 = sec["layer2"]
        assert (
            l2["runs"] == 24 and len(l2["confusion_percent"]) == 5 and all(len(r) == 5 for r in l2["confusion_percent"])
        )
        assert isinstance(l2["false_alarms"], int) and "mean" in l2["magnitude_error_percent"]
        assert set(sec["layer2_by_sample_count"]) == {"eq14", "paper"}
        assert "confusion_percent" in sec["bumper"] or "skipped" in sec["bumper"]
    assert res["plants"]["kinematic"]["layer2"]["measured_on"] == "pymunk"
    assert "no contact dynamics" in res["plants"]["kinematic"]["bumper"]["skipped"]
    closed = res["plants"]["pymunk"]["layer2_closed"]
    assert closed["runs"] == res["config"]["closed_runs"] == 6 and len(closed["confusion_percent"]) == 5
    assert closed["approach_to_test_s"]["n"] >= closed["runs"] and closed["approach_to_test_s"]["median"] > 0.4
    assert closed["healthy_pair_tests"] > 0 and "skipped" in res["plants"]["kinematic"]["layer2_closed"]
    assert res["config"]["closed_params"]["meeting"] == "close" and res["config"]["layer2_params"]["meeting"] == "paper"
    assert len(res["plants"]["pymunk"]["bumper"]["confusion_percent"]) == 2
    for sc in ("eq14", "paper"):
        diag, _ = pairwise_setup(res["config"], sc)
        for sensor in ("sonar", "compass"):
            p = res["pairwise"][sc][sensor]
            predicted = diag.false_alarm_sonar if sensor == "sonar" else diag.false_alarm_compass
            assert p["draws"] == 20_000 and p["predicted_rate"] == predicted
            _assert_within_prediction(p["failures"], p["draws"], predicted, (sc, sensor))
            assert p["measured_rate"] == p["failures"] / p["draws"]
            low, high = p["measured_rate_ci95"]
            assert low <= p["measured_rate"] <= high
    tr = res["traces"]["fault3_pymunk"]
    assert len(tr["t_s"]) == len(tr["probabilities"]) and len(tr["probabilities"][0]) == 8


def test_one_and_two_workers_agree(small, tmp_path):
    assert cli.main(["reproduce", *SMALL, "--workers", "2", "--out", str(tmp_path)]) == 0
    assert _results(tmp_path) == _results(small)


def test_resume_after_an_interruption(small, tmp_path):
    assert _code(["reproduce", *SMALL, "--workers", "2", "--stop-after", "25", "--out", str(tmp_path)]) == 3
    path = tmp_path / "runs.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    assert len(lines) == 26
    path.write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # killed mid-write
    assert cli.main(["reproduce", *SMALL, "--workers", "2", "--resume", "--out", str(tmp_path)]) == 0
    assert _results(tmp_path) == _results(small)
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["execution"]["resumed_runs"] == 24
    keys = [json.loads(line)["key"] for line in path.read_text().splitlines()[1:]]
    assert len(keys) == len(set(keys))


def test_resume_refuses_another_config(small, tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["reproduce", *SMALL, "--workers", "1", "--campaigns", "bumper", "--out", str(out)]) == 0
    assert _code(["reproduce", *SMALL, "--seed", "5", "--campaigns", "bumper", "--resume", "--out", str(out)]) == 2
    assert "another configuration" in capsys.readouterr().err


@pytest.mark.slow
def test_ray_backend_agrees_with_local(small, tmp_path):
    ray = pytest.importorskip("ray", reason="the distributed extra (ray) is not installed")
    assert not ray.is_initialized()
    assert cli.main(["reproduce", *SMALL, "--backend", "ray", "--workers", "2", "--out", str(tmp_path)]) == 0
    assert not ray.is_initialized()  # the runner shut down the Ray it started
    assert _results(tmp_path) == _results(small)


@pytest.mark.parametrize(
    "argv,match",
    [
        (["--runs", "-5"], "--runs: expected an int >= 1, got -5"),
        (["--runs", "zero"], "--runs: expected an int >= 1, got 'zero'"),
        (["--workers", "0"], "--workers: expected an int >= 1"),
        (["--seed", "-1"], "--seed: expected an int >= 0"),
        (["--plant", "mars"], "--plant: invalid choice: 'mars' (choose from pymunk, kinematic, both)"),
        (["--backend", "mpi"], "--backend: invalid choice"),
        (["--detector", "kalman"], "expected 'bank' or 'bank_posterior' or 'cusum' or 'module:Class', got 'kalman'"),
        (["--detector", "no_such_pkg.mod:Det"], "cannot import module 'no_such_pkg.mod'"),
        (["--compare", "bank,nope"], "got 'nope'"),
        (["--campaigns", "layer3"], "campaigns: expected some of layer1, layer2, bumper"),
        (["--ray-address", "127.0.0.1:6379"], "--ray-address: expected together with --backend ray"),
    ],
)
def test_bad_arguments(argv, match, tmp_path, capsys):
    assert _code(["reproduce", *argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert match.replace("(choose from pymunk, kinematic, both)", "") in err


def test_bad_out_folders(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert _code(["reproduce", *SMALL, "--out", str(afile)]) == 2
    assert "--out: expected a folder" in capsys.readouterr().err
    assert _code(["reproduce", *SMALL, "--out", str(afile / "sub")]) == 2
    assert "--out: expected a folder that can be created" in capsys.readouterr().err
    unreadable = tmp_path / "u"
    (unreadable / "runs.jsonl").mkdir(parents=True)  # a folder where runs.jsonl should be
    assert _code(["reproduce", *SMALL, "--resume", "--out", str(unreadable)]) == 2
    assert "--resume: cannot read" in capsys.readouterr().err


def test_user_detector_lands_in_the_tables(tmp_path):
    argv = [
        "reproduce",
        "--runs",
        "8",
        "--campaigns",
        "layer1",
        "--plant",
        "kinematic",
        "--no-figures",
        "--quiet",
        "--workers",
        "1",
        "--detector",
        "helpers.detectors:NeverAlarms",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(argv) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    l1 = res["plants"]["kinematic"]["layer1"]
    assert l1["detector"] == "helpers.detectors:NeverAlarms"
    assert all(row[0] in (100.0, None) for row in l1["confusion_percent"])  # never isolates: column H0
    assert set(res["plants"]["kinematic"]["layer1_comparison"]) == {"helpers.detectors:NeverAlarms", "bank", "cusum"}
    assert "`helpers.detectors:NeverAlarms`" in (tmp_path / "report.md").read_text()


def test_layer2_does_not_depend_on_the_plant():
    """Why layer 2 runs on one plant by default: the robots stand still while they measure."""
    for k, fault in enumerate((None, *SENSOR_FAULTS)):
        for sc in ("eq14", "paper"):
            assert layer2_run(40 + k, fault, plant="pymunk", sample_count=sc) == layer2_run(
                40 + k, fault, plant="kinematic", sample_count=sc
            )


def test_replay_matches_the_live_detector():
    """The sweep scores thresholds offline; the rule must be ContinuousDetector's, step for step."""
    sim = layer1_env("pymunk").sim
    for k, fault in enumerate(ACTUATOR_FAULTS):
        trace = []
        base = BankDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise)
        layer1_rollout(60 + k, fault, {"b": base}, plant="pymunk", trace=trace)
        p = np.array([d["b"].probabilities[0] for _, d in trace])
        for pd, pi in ((0.01, 0.99), (0.2, 0.9), (0.001, 0.999)):
            live = BankDetector(
                robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise, params=BankParams(p_detect=pd, p_isolate=pi)
            )
            run = layer1_rollout(60 + k, fault, {"b": live}, plant="pymunk", stop_early=False)
            kd, ki, j = replay_decisions(p, pd, pi, 3)
            o = run.outcomes["b"]
            assert o.first_detection_s == pytest.approx((kd + 1) * 0.1)
            assert o.isolated == (None if j is None else ACTUATOR_FAULTS[j - 1])
            if ki is not None:
                assert o.isolation_s == pytest.approx((ki + 1) * 0.1 - run.onset_s)


def test_sweep_quick(tmp_path, capsys):
    assert cli.main(["sweep", "--quick", "--workers", "1", "--out", str(tmp_path)]) == 0
    rows = list(csv.DictReader((tmp_path / "sweep.csv").open()))
    assert len(rows) == 4  # 2 P_DT x 1 P_IS x 2 noise scales
    assert {"p_detect", "p_isolate", "noise_scale", "false_alarm_rate", "detection_time_s"} <= set(rows[0])
    assert (tmp_path / "sweep_tradeoff.png").read_bytes()[:4] == b"\x89PNG"
    # a larger P_DT detects no later, at every noise level
    for scale in ("1.0", "2.0"):
        lo, hi = (float(r["detection_time_s"]) for r in rows if r["noise_scale"] == scale)
        assert hi <= lo
    assert "false_alarm_rate" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv,match",
    [
        (["--p-detect", "0.5", "--p-isolate", "0.3"], "expected every P_IS above every P_DT"),
        (["--p-detect", "1.5"], "p_detect: expected values in"),
        (["--noise-scale", "-1"], "noise_scales: expected numbers > 0"),
        (["--noise-scale", "x,y"], "expected comma-separated numbers"),
    ],
)
def test_sweep_bad_arguments(argv, match, tmp_path, capsys):
    assert _code(["sweep", *argv, "--out", str(tmp_path)]) == 2
    assert match in capsys.readouterr().err


# The pairwise tests' failures of `draws` synthetic healthy pairs are Binomial(draws, p), p the
# diagnoser's predicted rate (false_alarm_sonar / false_alarm_compass: eq. 16 with the test's n,
# sigma_d of eq. 14); each count is asserted within that binomial's two-sided interval at
# PAIRWISE_ALPHA (each of the four checks of a run fails a correct implementation with at most
# that probability).
PAIRWISE_ALPHA = 1e-3


def _assert_within_prediction(failures: int, draws: int, predicted: float, what) -> None:
    count = binomial(draws, predicted)
    low, high = count.lower(PAIRWISE_ALPHA / 2), count.upper(PAIRWISE_ALPHA / 2)
    assert low <= failures <= high, (what, failures, (low, high), count.mean)


@pytest.mark.parametrize("sample_count", ["eq14", "paper"])
def test_pairwise_synthetic_rate_matches_the_prediction(sample_count):
    """200,000 synthetic healthy tests per sensor (1e-4 .. 2e-3 predicted: 10 .. 440 failures)."""
    from coopfdi_env.runner.config import ReproduceConfig

    config = ReproduceConfig().as_dict()
    res = pairwise_false_alarms(config, sample_count, 200_000, np.random.default_rng(1))
    diag, _ = pairwise_setup(config, sample_count)
    for sensor, predicted in (("sonar", diag.false_alarm_sonar), ("compass", diag.false_alarm_compass)):
        v = res[sensor]
        assert v["draws"] == 200_000 and v["predicted_rate"] == predicted
        _assert_within_prediction(v["failures"], v["draws"], predicted, (sample_count, sensor))


def test_layer1_summary_counts():
    recs = [
        {
            "index": 0,
            "fault": None,
            "steps": 300,
            "planned_steps": 300,
            "detectors": {"d": {"isolated": None, "false_alarm": False, "detection_s": None, "isolation_s": None}},
        },
        {
            "index": 1,
            "fault": "right_wheel_stuck",
            "steps": 30,
            "planned_steps": 90,
            "detectors": {
                "d": {"isolated": "right_encoder_zero", "false_alarm": False, "detection_s": 0.3, "isolation_s": 0.4}
            },
        },
        {
            "index": 2,
            "fault": "right_wheel_stuck",
            "steps": 30,
            "planned_steps": 90,
            "detectors": {
                "d": {"isolated": "right_wheel_stuck", "false_alarm": False, "detection_s": 0.5, "isolation_s": 0.6}
            },
        },
        {
            "index": 3,
            "fault": "left_wheel_slip",
            "steps": 90,
            "planned_steps": 90,
            "detectors": {"d": {"isolated": None, "false_alarm": True, "detection_s": None, "isolation_s": None}},
        },
    ]
    s = layer1_summary(recs, "d")
    assert s["confusion_percent"][3][3] == 50.0 and s["confusion_percent"][3][6] == 50.0
    assert s["confusion_percent"][2][0] == 100.0 and s["confusion_percent"][1] == [None] * 8
    assert s["false_alarms"] == s["false_alarms_before_onset"] == 1 and s["missed_detections"] == 0
    assert s["detection_time_s"]["right_wheel_stuck"] == 0.4
    assert s["isolation_time_s"]["right_wheel_stuck"] == 0.6  # correctly isolated runs only
