"""coopfdi dataset --scenario FILE.yml: the episodes' faults, poses and length are the file's, the seeds
the split's; the truth columns carry the file's faults; 1 and 2 workers write the same bytes; a file the
setting cannot take is a clear ValueError."""

import json

import numpy as np
import pytest

pq = pytest.importorskip("pyarrow.parquet")

from coopfdi_env import cli  # noqa: E402
from coopfdi_env.runner import dataset  # noqa: E402
from coopfdi_env.sim.faults import FAULTS, PROFILES  # noqa: E402

LAYER1 = """\
description: an incipient right slip, then the left encoder reads zero
duration_s: 9.0
faults:
  - {agent: robot_0, fault: left_encoder_zero, onset_s: 6.0}
  - {agent: robot_0, fault: right_wheel_slip, onset_s: 2.0, magnitude: 0.6, profile: incipient, ramp_s: 3.0}
poses:
  robot_0: [1.0, 1.0, 90.0]
"""
TEAM = """\
duration_s: 4.0
faults:
  - {agent: robot_1, fault: sonar_stuck, onset_s: 1.0, magnitude: 1.2, profile: intermittent, on_s: 0.5, off_s: 0.5}
  - {agent: robot_2, fault: left_wheel_stuck, onset_s: 2.5}
"""


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def _table(path):
    return {k: np.asarray(v) for k, v in pq.read_table(path).to_pydict().items()}


def test_layer1_rows_carry_the_files_faults(tmp_path):
    sc = _write(tmp_path, "slip_then_encoder.yml", LAYER1)
    entry = dataset.write_split("layer1", "test", tmp_path / "out", episodes=4, scenario=sc)
    path = tmp_path / "out" / "layer1-test-slip_then_encoder.parquet"
    assert entry["file"] == path.name
    t = _table(path)
    first = t["step"] == 1
    # the file's faults, ordered by onset: the slip is the first slot, the encoder the second
    assert (t["fault"][first] == FAULTS.index("right_wheel_slip")).all()
    assert (t["onset_s"][first] == 2.0).all() and (t["magnitude"][first] == 0.6).all()
    assert (t["profile"][first] == PROFILES.index("incipient")).all() and (t["ramp_s"][first] == 3.0).all()
    assert (t["fault2"][first] == FAULTS.index("left_encoder_zero")).all() and (t["onset2_s"][first] == 6.0).all()
    for e in range(4):  # the file's length: 9 s in every episode, the slip's level ramping over 3 s
        mine = t["episode"] == e
        assert t["step"][mine].max() == 90
        level = t["level"][mine & np.isin(t["t"], [2.0, 3.5, 5.0])]
        np.testing.assert_allclose(level, [0.0, 0.5, 1.0])
    # the seeds are the split's: the episodes differ (noise, behaviour)
    assert not np.array_equal(t["enc_right"][t["episode"] == 0], t["enc_right"][t["episode"] == 1])
    card = json.loads((tmp_path / "out" / "card.json").read_text())["files"][path.name]
    assert card["scenario"]["file"] == sc.name and card["scenario"]["duration_s"] == 9.0
    assert card["scenario"]["sha256"] == json.loads(pq.read_schema(path).metadata[b"coopfdi.scenario"])["sha256"]
    assert card["counts_per_fault"]["right_wheel_slip"] == 4


def test_team_rows_and_workers(tmp_path):
    """21 team episodes (two chunks) with 1 and with 2 workers: the same bytes, the file's faults per robot."""
    sc = _write(tmp_path, "two_faults.yml", TEAM)
    for w in (1, 2):
        assert cli.main(["dataset", "--setting", "team", "--split", "val", "--episodes", "21", "--scenario",
                         str(sc), "--workers", str(w), "--out", str(tmp_path / f"w{w}")]) == 0  # fmt: skip
    a, b = (tmp_path / f"w{w}" / "team-val-two_faults.parquet" for w in (1, 2))
    assert a.read_bytes() == b.read_bytes()
    t = _table(a)
    first = t["step"] == 1
    assert (t["step"].max(), len(np.unique(t["episode"]))) == (40, 21)
    expected = {0: (-1, np.nan), 1: (FAULTS.index("sonar_stuck"), 1.0), 2: (FAULTS.index("left_wheel_stuck"), 2.5)}
    for robot, (code, onset) in expected.items():
        mine = first & (t["robot"] == robot)
        assert (t["fault"][mine] == code).all()
        np.testing.assert_array_equal(t["onset_s"][mine], np.full(21, onset))
    stuck = (t["robot"] == 1) & (t["episode"] == 0)
    on = t["level"][stuck & np.isin(t["t"], [1.0, 1.2, 1.5, 1.7, 2.0])]
    np.testing.assert_array_equal(on, [1.0, 1.0, 0.0, 0.0, 1.0])  # intermittent: on 0.5 s, off 0.5 s


@pytest.mark.parametrize(
    "setting,text,match",
    [
        ("layer1", TEAM, "the layer1 setting has one robot, robot_0"),
        ("layer1", "faults:\n  - {agent: robot_0, fault: compass_stuck, onset_s: 1.0, magnitude: 5.0}\n",
         "actuator faults only"),
        ("team", "duration_s: 5.0\n", "expected a faults key"),
        ("team", "faults:\n  - {agent: robot_0, fault: wheel_fell_off, onset_s: 1.0}\n", "unknown fault"),
        ("team", "faults: [\n", "not valid YAML"),
        ("team", "faults: []\nposes:\n  robot_0: [0.0, 0.0, 0.0]\n", "its poses do not fit the arena of an episode among 0..0"),
        ("layer1", "faults: []\nposes:\n  robot_0: [0.0, 0.0, 0.0]\n", "overlaps a wall"),
    ],
)  # fmt: skip
def test_bad_files(tmp_path, setting, text, match):
    sc = _write(tmp_path, "bad.yml", text)
    with pytest.raises(ValueError, match=match):
        dataset.write_split(setting, "test", tmp_path / "out", episodes=1, scenario=sc)
    assert not (tmp_path / "out" / f"{setting}-test-bad.parquet").exists()
    with pytest.raises(ValueError, match="cannot read it"):
        dataset.write_split(setting, "test", tmp_path / "out", episodes=1, scenario=tmp_path / "missing.yml")
