"""The command line, end to end."""

import json

import pytest

from coopfdi_env import cli


def test_demo_writes_frame_and_summary(tmp_path, capsys):
    assert cli.main(["demo", "--seed", "3", "--steps", "60", "--onset-s", "1.0", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["robots"]["robot_1"]["fault"] == "right_wheel_stuck"
    assert (tmp_path / "frame.png").stat().st_size > 1000
    assert "robot_1" in capsys.readouterr().out


def test_demo_is_deterministic(tmp_path):
    for name in ("a", "b"):
        assert cli.main(["demo", "--seed", "4", "--steps", "40", "--onset-s", "1", "--out", str(tmp_path / name)]) == 0
    a, b = (json.loads((tmp_path / n / "summary.json").read_text()) for n in ("a", "b"))
    a.pop("frame"), b.pop("frame")
    assert a == b


@pytest.mark.parametrize(
    "argv,match",
    [
        (["demo", "--steps", "0"], "--steps"),
        (["demo", "--onset-s", "-2"], "--onset-s"),
        (["demo", "--fault", "nope"], "invalid choice"),
        (["demo", "--plant", "box2d"], "invalid choice"),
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
