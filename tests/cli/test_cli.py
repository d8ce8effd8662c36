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
    """The default scenario (seed 7), cut at 27 s: layer 1 isolates robot_1's stuck wheel after a
    probe, layer 2 robot_2's compass offset after meetings; the video has one frame per step and the reset."""
    summary = _demo(tmp_path, "--steps", "270")
    robots = summary["robots"]
    assert robots["robot_1"]["truth"] == {"fault": "right_wheel_stuck", "onset_s": 5.0, "magnitude": None}
    assert robots["robot_2"]["truth"] == {"fault": "compass_offset", "onset_s": 2.0, "magnitude": 5.0}
    l1 = robots["robot_1"]["layer1"]
    assert l1["isolated"] == "right_wheel_stuck" and l1["probe"] == "confirmed"
    assert 5.0 < l1["detected_s"] <= l1["isolated_s"] == pytest.approx(10.0)  # as --help says
    compass = robots["robot_2"]["layer2"]["compass"]
    assert compass["status"] == "faulty" and compass["kind"] == "offset"
    assert compass["faulty_s"] == pytest.approx(26.2)
    assert robots["robot_1"]["verdicts"]["layer 1"] == {"named": "right_wheel_stuck", "judged": "right"}
    assert robots["robot_2"]["verdicts"]["layer 2"] == {"named": "compass_offset", "judged": "right"}
    assert robots["robot_0"]["verdicts"] == {
        "layer 1": {"named": None, "judged": "none"},
        "layer 2": {"named": None, "judged": "none"},
    }
    assert len(summary["meetings"]) >= 2 and all(len(m["robots"]) == 2 for m in summary["meetings"])
    assert any("layer 2: compass faulty" in what for _, agent, what in summary["timeline"] if agent == "robot_2")
    # the frame is taken once both faults stand diagnosed
    assert summary["frame_time_s"] >= 26.2

    video = tmp_path / "demo.mp4"
    assert summary["files"]["video"] == str(video) and summary["video"]["frames"] == 271
    reader = iio2.get_reader(video)
    assert reader.count_frames() == 271
    first = reader.get_data(0)
    reader.close()
    assert first.shape == (600, 1080, 3) and summary["video"]["size_px"] == [1080, 600]
    frame = iio.imread(tmp_path / "frame.png")
    assert frame.shape == (600, 1080, 3)
    plot = iio.imread(tmp_path / "probabilities.png")
    assert plot.ndim == 3 and plot.shape[0] > 400
    out = capsys.readouterr().out
    assert "right_wheel_stuck @10.0s" in out and "compass faulty (offset)" in out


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


# ---------------------------------------------------------------- bench: the MPE2 reference, found by name

_FAKE_SPREAD = """
import numpy as np
from gymnasium import spaces


class _Spread:  # the ParallelEnv surface the bench uses, ending after max_cycles steps
    def __init__(self, N=3, max_cycles=25, continuous_actions=True):
        self.possible_agents = [f"agent_{i}" for i in range(N)]
        self.agents, self.max_cycles, self.t = [], max_cycles, 0

    def action_space(self, agent):
        return spaces.Box(0.0, 1.0, (5,), np.float32)

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return {a: np.zeros(4) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        assert set(actions) == set(self.agents)
        self.t += 1
        done = self.t >= self.max_cycles
        out = ({a: np.zeros(4) for a in self.agents}, {a: 0.0 for a in self.agents},
               {a: False for a in self.agents}, {a: done for a in self.agents}, {a: {} for a in self.agents})
        if done:
            self.agents = []
        return out

    def close(self):
        pass


def parallel_env(**kwargs):
    return _Spread(**kwargs)
"""


def _forget_mpe2(monkeypatch):
    """Drop any mpe2 imported already (a real one, where make bench installed it) for this test."""
    for name in [m for m in sys.modules if m == "mpe2" or m.startswith("mpe2.")]:
        monkeypatch.delitem(sys.modules, name)


@pytest.fixture
def fake_mpe2(tmp_path, monkeypatch):
    """Install a fake ``mpe2`` package with the given simple_spread versions (a source line for a broken one)."""
    import importlib

    _forget_mpe2(monkeypatch)
    monkeypatch.syspath_prepend(str(tmp_path))

    def install(versions: dict[str, str]):
        pkg = tmp_path / "mpe2"
        pkg.mkdir()
        (pkg / "__init__.py").write_text("")
        for version, source in versions.items():
            (pkg / f"{version}.py").write_text(source)
        importlib.invalidate_caches()

    yield install
    for name in [m for m in sys.modules if m == "mpe2" or m.startswith("mpe2.")]:
        del sys.modules[name]


@pytest.mark.parametrize(
    "versions,expected",
    [
        (("simple_spread_v4", "simple_spread_v3"), "simple_spread_v4"),  # the newest of those present
        (("simple_spread_v4",), "simple_spread_v4"),  # mpe2 1.2
        (("simple_spread_v3",), "simple_spread_v3"),  # mpe2 1.1
    ],
)
def test_bench_finds_the_newest_simple_spread(fake_mpe2, versions, expected):
    from coopfdi_env.cli import bench

    fake_mpe2(dict.fromkeys(versions, _FAKE_SPREAD))
    name, module = bench.mpe2_spread()
    assert name == expected and module.__name__ == f"mpe2.{expected}"
    assert bench.candidates()[-1][0] == f"MPE2 {expected}, N=3"


def test_bench_without_mpe2(monkeypatch):
    from coopfdi_env.cli import bench

    _forget_mpe2(monkeypatch)
    monkeypatch.setitem(sys.modules, "mpe2", None)  # any import of mpe2 fails as if not installed
    assert bench.mpe2_spread() is None
    assert not any(name.startswith("MPE2") for name, _, _ in bench.candidates())
    assert bench.MPE2_MISSING in bench.report({"coopfdi parallel, pymunk plant": 1000.0})


def test_bench_a_broken_mpe2_is_not_a_missing_one(fake_mpe2):
    from coopfdi_env.cli import bench

    fake_mpe2({"simple_spread_v4": "import a_dependency_that_is_not_there\n"})
    with pytest.raises(ModuleNotFoundError, match="a_dependency_that_is_not_there"):
        bench.mpe2_spread()


def test_bench_rows_beside_the_reference(fake_mpe2, tmp_path, capsys):
    from coopfdi_env.cli import bench

    fake_mpe2({"simple_spread_v4": _FAKE_SPREAD})
    assert bench.main(["--steps", "60", "--repeats", "1", "--json", str(tmp_path / "b.json")]) == 0
    rows = {line[:44].strip(): line[44:].split() for line in capsys.readouterr().out.splitlines()[1:]}
    assert rows["MPE2 simple_spread_v4, N=3"][1] == "1.00"
    ours = rows["coopfdi parallel, pymunk plant"]
    ratio = float(ours[0]) / float(rows["MPE2 simple_spread_v4, N=3"][0])
    assert float(ours[1]) == pytest.approx(ratio, rel=0.01, abs=0.0051)  # printed to 2 decimals
    record = json.loads((tmp_path / "b.json").read_text())
    assert record["reference"] == "MPE2 simple_spread_v4, N=3" and set(record["steps_per_s"]) == set(rows)
