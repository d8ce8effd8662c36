"""coopfdi dataset: the splits' rows, truth and reference columns, the card, bytes independent of the workers."""

import hashlib
import json

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
import pyarrow.parquet as pq  # noqa: E402

from coopfdi_env import cli  # noqa: E402
from coopfdi_env.runner import dataset  # noqa: E402
from coopfdi_env.runner.batched import layer1_batch  # noqa: E402
from coopfdi_env.runner.tasks import draw_scenario  # noqa: E402
from coopfdi_env.sim.faults import FAULTS, FaultDistribution  # noqa: E402


def test_workers_give_the_same_bytes(tmp_path):
    """Two chunks of the layer-1 setting and two of the team setting, with 1 and 2 workers: the same
    file, byte for byte, and the card's hash is the file's."""
    digests = {}
    for setting, n in (("layer1", 2 * dataset.CHUNK_EPISODES["layer1"] // 10), ("team", 3)):
        old = dataset.CHUNK_EPISODES[setting]
        dataset.CHUNK_EPISODES[setting] = max(1, n // 2)  # two chunks or more: the pool's order is exercised
        try:
            for w in (1, 2):
                out = tmp_path / f"{setting}{w}"
                entry = dataset.write_split(setting, "val", out, episodes=n, workers=w)
                data = (out / entry["file"]).read_bytes()
                assert hashlib.sha256(data).hexdigest() == entry["sha256"]
                digests[(setting, w)] = data
        finally:
            dataset.CHUNK_EPISODES[setting] = old
        assert digests[(setting, 1)] == digests[(setting, 2)]
        assert pq.ParquetFile(tmp_path / f"{setting}1" / f"{setting}-val.parquet").metadata.num_row_groups >= 2


def test_layer1_rows_are_the_campaigns_runs(tmp_path):
    """Episode i of a layer-1 split is run i of the layer-1 campaign with the split's block seed: its
    fault and onset, one row per planned step, and the bank's first detection and final isolation
    are the campaign record's."""
    n = 16
    entry = dataset.write_split("layer1", "test", tmp_path, episodes=n, workers=1)
    table = pq.read_table(tmp_path / entry["file"])
    cols = {c: table.column(c).to_numpy() for c in table.column_names}
    config = dataset._layer1_config(dataset.SPLITS["test"][0])
    records = layer1_batch(config, [("layer1", "pymunk", "", i) for i in range(n)])
    assert entry["rows"] == len(cols["t"]) == sum(r["planned_steps"] for r in records)
    for i, rec in enumerate(records):
        rows = cols["episode"] == i
        assert (rec["fault"], rec["seed"]) == draw_scenario(config, "layer1", i)
        code = -1 if rec["fault"] is None else FAULTS.index(rec["fault"])
        assert set(cols["fault"][rows].tolist()) == {code}
        np.testing.assert_array_equal(cols["step"][rows], np.arange(1, rec["planned_steps"] + 1))
        if rec["onset_s"] is None:
            assert np.isnan(cols["onset_s"][rows]).all() and not cols["fault_active"][rows].any()
        else:
            assert set(cols["onset_s"][rows].tolist()) == {rec["onset_s"]}
            np.testing.assert_array_equal(cols["fault_active"][rows], cols["t"][rows] >= rec["onset_s"])
        bank = rec["detectors"]["bank"]
        det = np.flatnonzero(cols["l1_detected"][rows])
        first = None if det.size == 0 else cols["t"][rows][det[0]]
        assert first == (None if bank["first_detection_s"] is None else pytest.approx(bank["first_detection_s"]))
        final = cols["l1_isolated"][rows][-1]
        assert final == (-1 if bank["isolated"] is None else FAULTS.index(bank["isolated"]))
        p = np.stack([cols[f"l1_p{h}"][rows] for h in range(8)], axis=1)
        np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-4)
    counts = entry["counts_per_fault"]
    assert sum(counts.values()) == n
    assert counts["healthy"] == sum(r["fault"] is None for r in records)


def test_team_rows_and_card(tmp_path):
    """The team setting: three robots a step, 600 steps, the camera's peers, both layers' columns; the
    truth as the batched env's; the card counts the robots per class and documents the behaviour."""
    entry = dataset.write_split("team", "val", tmp_path, episodes=2, workers=1)
    table = pq.read_table(tmp_path / entry["file"])
    assert table.num_rows == entry["rows"] == 2 * 3 * dataset.TEAM_STEPS
    names = table.column_names
    for c in ("peer0_visible", "peer1_range", "l2_sonar_status", "l2_compass_kind", "l1_p7", "in_collision"):
        assert c in names
    cols = {c: table.column(c).to_numpy() for c in ("episode", "robot", "step", "fault", "onset_s", "l1_p0")}
    np.testing.assert_array_equal(cols["robot"][:6], [0, 1, 2, 0, 1, 2])
    np.testing.assert_array_equal(cols["step"][:6], [1, 1, 1, 2, 2, 2])
    card = json.loads((tmp_path / "card.json").read_text())
    e = card["files"]["team-val.parquet"]
    assert e["episodes"] == 2 and e["robots"] == 6 and sum(e["counts_per_fault"].values()) == 6
    assert "MeetingPolicy" in e["behaviour_policy"] and e["fault_names"] == list(FAULTS)
    faulty = cols["fault"] >= 0
    assert e["counts_per_fault"]["healthy"] == int((~faulty[cols["step"] == 1]).sum())
    onsets = cols["onset_s"][faulty]
    np.testing.assert_allclose(onsets, np.round(onsets, 1))  # on the step grid
    assert "team-val.parquet" in (tmp_path / "card.md").read_text()


def test_splits_are_disjoint_and_unseen_is_defined(tmp_path):
    """The frozen blocks give different runs (the layer-1 run seeds of every split's full size are
    distinct); the team setting's unseen split draws from FaultDistribution.unseen()."""
    seeds = {}
    for split in ("train", "val", "test"):
        block, size = dataset.SPLITS[split]
        seeds[split] = {draw_scenario({"seed": block}, "layer1", i)[1] for i in range(size)}
    assert (
        not (seeds["train"] & seeds["val"])
        and not (seeds["train"] & seeds["test"])
        and not (seeds["val"] & seeds["test"])
    )
    assert dataset.split_faults("team", "unseen") == FaultDistribution.unseen()
    with pytest.raises(ValueError, match="split: expected one of train, val, test, unseen, got 'dev'"):
        dataset.write_split("team", "dev", tmp_path)
    with pytest.raises(ValueError, match="at most the val split's 200, got 201"):
        dataset.write_split("team", "val", tmp_path, episodes=201)


def test_cli_dataset(tmp_path, capsys):
    assert cli.main(["dataset", "--setting", "layer1", "--split", "val", "--episodes", "3", "--workers", "1",
                     "--out", str(tmp_path)]) == 0  # fmt: skip
    assert (tmp_path / "layer1-val.parquet").exists() and (tmp_path / "card.md").exists()
    assert "3 episodes" in capsys.readouterr().out
    assert (
        cli.main(["dataset", "--setting", "team", "--split", "val", "--episodes", "201", "--out", str(tmp_path)]) == 2
    )
    assert "at most the val split's 200" in capsys.readouterr().err
