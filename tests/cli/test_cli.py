"""The command line, end to end."""

import json
import sys

import imageio.v2 as iio2
import imageio.v3 as iio
import pytest

from coopfdi_env import cli


def _demo(tmp_path, *argv):
    assert cli.main(["demo", "--out", str(tmp_path), *argv]) == 0
    return json.loads((tmp_path / "summary.json").read_text())


def test_demo_default_episode_shows_both_layers_at_work(tmp_path, capsys):
    """The default scenario (seed 7), cut at 11.5 s: layer 1 isolates robot_1's stuck wheel after a
    probe, layer 2 robot_2's compass offset after meetings; the video has one frame per step and the reset."""
    summary = _demo(tmp_path, "--steps", "115")
    robots = summary["robots"]
    assert robots["robot_1"]["truth"] == {"fault": "right_wheel_stuck", "onset_s": 5.0, "magnitude": None}
    assert robots["robot_2"]["truth"] == {"fault": "compass_offset", "onset_s": 2.0, "magnitude": 5.0}
    l1 = robots["robot_1"]["layer1"]
    assert l1["isolated"] == "right_wheel_stuck" and l1["probe"] == "confirmed"
    assert 5.0 < l1["detected_s"] <= l1["isolated_s"] == pytest.approx(8.1)  # as --help says
    compass = robots["robot_2"]["layer2"]["compass"]
    assert compass["status"] == "faulty" and compass["kind"] == "offset"
    assert compass["faulty_s"] == pytest.approx(11.0)
    assert robots["robot_1"]["verdicts"]["layer1"] == {"named": "right_wheel_stuck", "judged": "right"}
    assert robots["robot_2"]["verdicts"]["layer2"] == {"named": "compass_offset", "judged": "right"}
    assert robots["robot_0"]["verdicts"] == {
        "layer1": {"named": None, "judged": "none"},
        "layer2": {"named": None, "judged": "none"},
    }
    assert len(summary["meetings"]) >= 2 and all(len(m["robots"]) == 2 for m in summary["meetings"])
    assert any("layer 2: compass faulty" in what for _, agent, what in summary["timeline"] if agent == "robot_2")
    # the frame is taken once both faults stand diagnosed
    assert summary["frame_time_s"] >= 11.0

    video = tmp_path / "demo.mp4"
    assert summary["files"]["video"] == str(video) and summary["video"]["frames"] == 116
    reader = iio2.get_reader(video)
    assert reader.count_frames() == 116
    first = reader.get_data(0)
    reader.close()
    assert first.shape == (600, 1080, 3) and summary["video"]["size_px"] == [1080, 600]
    frame = iio.imread(tmp_path / "frame.png")
    assert frame.shape == (600, 1080, 3)
    plot = iio.imread(tmp_path / "probabilities.png")
    assert plot.ndim == 3 and plot.shape[0] > 400
    out = capsys.readouterr().out
    assert "right_wheel_stuck @8.1s" in out and "compass faulty (offset)" in out


def test_demo_gif_and_determinism(tmp_path):
    quick = ["--steps", "12", "--onset-s", "0.5", "--sensor-onset-s", "0.2"]
    a = _demo(tmp_path / "a", *quick, "--video", str(tmp_path / "a" / "clip.gif"))
    assert iio.improps(tmp_path / "a" / "clip.gif").n_images == 13 == a["video"]["frames"]
    b = _demo(tmp_path / "b", *quick, "--video", str(tmp_path / "b" / "clip.gif"))
    a.pop("files"), b.pop("files")
    assert a == b


def test_demo_without_a_sensor_fault(tmp_path):
    summary = _demo(
        tmp_path, "--steps", "5", "--onset-s", "0", "--sensor-fault", "none", "--fault", "left_encoder_zero"
    )
    assert [f["agent"] for f in summary["faults"]] == ["robot_1"]
    assert summary["robots"]["robot_2"]["truth"]["fault"] is None


@pytest.mark.parametrize(
    "video,match",
    [("demo.avi", "expected a path ending in .mp4 or .gif"), ("demo.mp4", "imageio-ffmpeg")],
)
def test_demo_video_errors_are_clear(tmp_path, capsys, monkeypatch, video, match):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # the mp4 codec missing
    assert cli.main(["demo", "--steps", "3", "--out", str(tmp_path), "--video", str(tmp_path / video)]) == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "summary.json").exists()


@pytest.mark.parametrize(
    "argv,match",
    [
        (["demo", "--steps", "0"], "--steps"),
        (["demo", "--onset-s", "-2"], "--onset-s"),
        (["demo", "--fault", "nope"], "invalid choice"),
        (["demo", "--plant", "box2d"], "invalid choice"),
        (["demo", "--sensor-onset-s", "-1"], "--sensor-onset-s"),
        (["demo", "--sensor-fault", "right_wheel_stuck"], "invalid choice"),
        (["demo", "--seed", "-1"], "--seed"),
    ],
)
def test_bad_arguments(argv, match, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    assert match in capsys.readouterr().err


def test_bad_magnitude_is_a_clear_error(tmp_path, capsys):
    code = cli.main(["demo", "--fault", "right_wheel_stuck", "--magnitude", "0.3", "--out", str(tmp_path)])
    assert code == 2
    assert "takes no magnitude" in capsys.readouterr().err


def test_bench_quick(capsys):
    assert cli.main(["bench", "--steps", "200", "--repeats", "1"]) == 0
    out = capsys.readouterr().out
    assert "coopfdi parallel, pymunk plant" in out and "steps/s" in out
