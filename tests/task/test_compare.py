"""``coopfdi compare`` (coopfdi_env.task.compare): paired figures of two evaluations on the same seeds."""

import json

import pytest

from coopfdi_env.cli import main as coopfdi_main
from coopfdi_env.task import RobotRecord, summarise
from coopfdi_env.task.compare import compare, format_comparison

OK = {"status": "ok", "kind": None, "magnitude": None, "magnitude_max": None}


def _sensors(sonar=OK, compass=OK):
    return {"sonar": dict(sonar), "compass": dict(compass)}


def _result(policy, episodes, seeds=(100, 101)):
    """An evaluate-like result: what `coopfdi evaluate` writes, from robot records."""
    return {
        "policy": policy,
        "seeds": list(seeds),
        **summarise(episodes),
        "records": [[r.as_dict() for r in ep] for ep in episodes],
    }


def _pair():
    """Two policies on the same two episodes (3 robots each), with figures worked out by hand."""
    slip, stuck, sonar = "right_wheel_slip", "left_wheel_stuck", "sonar_offset"
    offset = {"status": "faulty", "kind": "offset", "magnitude": 0.2}
    a = [
        [
            RobotRecord(slip, 2.0, isolated=slip, correct_s=3.0, sensors=_sensors(), end_s=30.0, episode_return=4.0),
            RobotRecord(None, None, sensors=_sensors(), end_s=30.0, episode_return=0.0),
            RobotRecord(sonar, 5.0, sensors=_sensors(sonar=offset), correct_s=13.0, end_s=30.0, episode_return=3.0),
        ],
        [
            RobotRecord(stuck, 1.0, isolated="left_wheel_slip", sensors=_sensors(), end_s=30.0, episode_return=-5.0),
            RobotRecord(slip, 4.0, isolated=slip, correct_s=8.0, sensors=_sensors(), end_s=30.0, episode_return=4.0),
            RobotRecord(None, None, sensors=_sensors(), end_s=30.0, episode_return=0.0),
        ],
    ]
    b = [
        [
            RobotRecord(slip, 2.0, isolated=slip, correct_s=4.0, sensors=_sensors(), end_s=30.0, episode_return=4.0),
            RobotRecord(
                None,
                None,
                isolated="left_wheel_stuck",
                sensors=_sensors(),
                end_s=30.0,
                false_alarm=True,
                episode_return=-5.0,
            ),
            RobotRecord(sonar, 5.0, sensors=_sensors(), end_s=30.0, episode_return=-1.0),
        ],
        [
            RobotRecord(stuck, 1.0, isolated=stuck, correct_s=3.5, sensors=_sensors(), end_s=30.0, episode_return=5.0),
            RobotRecord(slip, 4.0, isolated=slip, correct_s=6.0, sensors=_sensors(), end_s=30.0, episode_return=4.0),
            RobotRecord(None, None, sensors=_sensors(), end_s=30.0, episode_return=0.0),
        ],
    ]
    return _result("A", a), _result("B", b)


def test_the_figures_by_hand():
    a, b = _pair()
    c = compare(a, b, resamples=200)
    assert (c["a"], c["b"], c["episodes"]) == ("A", "B", 2)
    acc = c["accuracy"]
    assert acc["all faulty"]["n"] == 4
    assert acc["all faulty"]["a"] == pytest.approx(3 / 4) and acc["all faulty"]["b"] == pytest.approx(3 / 4)
    assert acc["healthy"]["a"] == 1.0 and acc["healthy"]["b"] == 0.5 and acc["healthy"]["diff"] == 0.5
    assert acc["sonar"]["diff"] == 1.0 and acc["wheel_stuck"]["diff"] == -1.0
    assert acc["compass"] == {"n": 0, "a": None, "b": None, "diff": None, "ci": [None, None]}
    # time to correct: only the two slips are right under both (1.0 / 2.0 s and 4.0 / 2.0 s)
    slip = c["time_to_correct_s"]["wheel_slip"]
    assert slip["n"] == 2 and slip["a"] == pytest.approx(2.5) and slip["b"] == pytest.approx(2.0)
    assert c["time_to_correct_s"]["overall"]["n"] == 2
    assert c["time_to_correct_s"]["sonar"]["n"] == 0 and c["time_to_correct_s"]["wheel_stuck"]["n"] == 0
    # time to diagnosis: every faulty robot, the undiagnosed counting to the end (30 s)
    assert c["time_to_diagnosis_s"]["sonar"]["a"] == pytest.approx(8.0)
    assert c["time_to_diagnosis_s"]["sonar"]["b"] == pytest.approx(25.0)
    assert c["time_to_diagnosis_s"]["wheel_stuck"]["a"] == pytest.approx(29.0)
    assert c["time_to_diagnosis_s"]["wheel_stuck"]["b"] == pytest.approx(2.5)
    overall = c["time_to_diagnosis_s"]["overall"]
    assert overall["n"] == 4 and overall["a"] == pytest.approx((1 + 8 + 29 + 4) / 4)
    assert overall["b"] == pytest.approx((2 + 25 + 2.5 + 2) / 4)
    ret = c["episode_return"]
    assert ret["n"] == 2 and ret["a"] == pytest.approx((7 - 1) / 2) and ret["b"] == pytest.approx((-2 + 9) / 2)


def test_the_per_robot_times_are_the_summary_s():
    a, _ = _pair()
    c = compare(a, a, resamples=100)
    for cls in ("wheel_slip", "sonar", "overall"):
        assert c["time_to_diagnosis_s"][cls]["a"] == pytest.approx(a["time_to_diagnosis_s"][cls])
    assert c["accuracy"]["all faulty"]["a"] == pytest.approx(a["accuracy_faulty"])


def test_a_policy_against_itself_differs_by_zero():
    a, _ = _pair()
    c = compare(a, a, resamples=300)
    for group in ("accuracy", "time_to_correct_s", "time_to_diagnosis_s"):
        for fig in c[group].values():
            if fig["n"]:
                assert fig["diff"] == 0.0 and fig["ci"] == [0.0, 0.0]
    assert c["episode_return"]["diff"] == 0.0


def test_the_interval_is_a_paired_bootstrap_deterministic_by_seed():
    a, b = _pair()
    one, two = compare(a, b, resamples=500, seed=3), compare(a, b, resamples=500, seed=3)
    assert one == two
    fig = one["time_to_diagnosis_s"]["overall"]
    low, high = fig["ci"]
    # resampling the two episodes: per-episode differences are (1-2 + 8-25) / 2 = -9 and (29-2.5 + 4-2) / 2 = 14.25
    assert -9.0 - 1e-9 <= low <= fig["diff"] <= high <= 14.25 + 1e-9
    assert low == pytest.approx(-9.0) and high == pytest.approx(14.25)  # both single-episode draws occur in 500


def test_different_seeds_or_robots_are_refused():
    a, b = _pair()
    other = dict(b, seeds=[200, 201])
    with pytest.raises(ValueError, match="same seeds"):
        compare(a, other)
    swapped = json.loads(json.dumps(b))
    swapped["records"][1][0]["fault"] = "right_wheel_stuck"
    with pytest.raises(ValueError, match=r"episode 1, robot 0: expected the same fault"):
        compare(a, swapped)
    with pytest.raises(TypeError, match="expected an evaluate result"):
        compare([1, 2], b)
    with pytest.raises(ValueError, match="'records'"):
        compare({"seeds": [100, 101]}, b)
    with pytest.raises(ValueError, match="'seeds'"):
        compare({k: v for k, v in a.items() if k != "seeds"}, b)
    with pytest.raises(ValueError, match="resamples: expected an int >= 100"):
        compare(a, b, resamples=10)
    with pytest.raises(ValueError, match="seed: expected an int >= 0"):
        compare(a, b, seed=-1)
    assert compare(a, b, resamples=100)["episodes"] == 2  # nothing was changed by the refusals


def test_records_round_trip_through_json():
    a, _ = _pair()
    for ep in a["records"]:
        for d in ep:
            back = RobotRecord.from_dict(json.loads(json.dumps(d)))
            assert back.as_dict() == d
    with pytest.raises(TypeError, match="a robot record: expected a mapping"):
        RobotRecord.from_dict([1])
    with pytest.raises(ValueError, match="missing"):
        RobotRecord.from_dict({"isolated": None})


def test_the_cli_prints_and_writes_the_comparison(tmp_path, capsys):
    a, b = _pair()
    pa, pb, out = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "cmp" / "c.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    assert coopfdi_main(["compare", str(pa), str(pb), "--resamples", "200", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("coopfdi compare: A = A, B = B, 2 episodes")
    assert "accuracy, all faulty (%)" in text and "time to correct, wheel_slip (s)" in text
    assert json.loads(out.read_text()) == compare(a, b, resamples=200)
    assert format_comparison(compare(a, b, resamples=200)) in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["compare", "{tmp}/missing.json", "{tmp}/b.json"], "A: expected a JSON file written by `coopfdi evaluate`"),
        (["compare", "{tmp}/a.json", "{tmp}/other.json"], "same seeds"),
        (["compare", "{tmp}/a.json", "{tmp}/b.json", "--resamples", "5"], "--resamples: expected an int >= 100"),
    ],
)
def test_bad_cli_arguments_exit_2_with_a_message(tmp_path, capsys, argv, message):
    a, b = _pair()
    (tmp_path / "a.json").write_text(json.dumps(a))
    (tmp_path / "b.json").write_text(json.dumps(b))
    (tmp_path / "other.json").write_text(json.dumps(dict(b, seeds=[5, 6])))
    with pytest.raises(SystemExit) as exc:
        coopfdi_main([x.format(tmp=tmp_path) for x in argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
