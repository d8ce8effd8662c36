"""The dataset's unseen split (faults beyond the paper): both settings build, the same bytes for any
workers, the truth columns are the episodes' reset options, the truth scores perfectly, and the paper
splits' bytes are those of version 1."""

import hashlib
import json

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
import pyarrow.parquet as pq  # noqa: E402

from coopfdi_env import cli  # noqa: E402
from coopfdi_env.runner import dataset  # noqa: E402
from coopfdi_env.runner.score import load_truth, score  # noqa: E402
from coopfdi_env.runner.tasks import draw_scenario, draw_unseen_scenario  # noqa: E402
from coopfdi_env.sim.config import RobotParams  # noqa: E402
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, COMPONENTS, FAULTS, PROFILES, parse_faults  # noqa: E402

N_LAYER1, N_TEAM = 20, 2
SLOT_COLUMNS = [  # (slot, fault, onset, magnitude, profile, ramp, on, off, level)
    (0, "fault", "onset_s", "magnitude", "profile", "ramp_s", "on_s", "off_s", "level"),
    (1, "fault2", "onset2_s", "magnitude2", "profile2", "ramp2_s", "on2_s", "off2_s", "level2"),
]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("unseen")
    dataset.write_split("layer1", "unseen", out, episodes=N_LAYER1, workers=1)
    dataset.write_split("team", "unseen", out, episodes=N_TEAM, workers=1)
    return out


def _read(path):
    table = pq.read_table(path)
    return {c: table.column(c).to_numpy() for c in table.column_names}


def _specs_of(setting, i):
    """Episode i's fault specs, as the split gives them at reset."""
    block = dataset.SPLITS["unseen"][0]
    if setting == "layer1":
        specs, _ = draw_unseen_scenario({"seed": block}, i, dataset.LAYER1_UNSEEN_FAULTS)
        return specs
    option = dataset._team_faults(block + i, dataset.UNSEEN_FAULTS, RobotParams())
    return parse_faults(option, [f"robot_{r}" for r in range(3)], RobotParams().sonar_range_m)


def test_workers_give_the_same_bytes(tmp_path):
    """The unseen split of each setting in two chunks or more, with 1 and 2 workers: the same bytes."""
    for setting, n in (("layer1", 8), ("team", 2)):
        old = dataset.CHUNK_EPISODES[setting]
        dataset.CHUNK_EPISODES[setting] = n // 2
        try:
            files = [
                (tmp_path / f"{setting}{w}" / dataset.write_split(setting, "unseen", tmp_path / f"{setting}{w}",
                                                                  episodes=n, workers=w)["file"]).read_bytes()
                for w in (1, 2)
            ]  # fmt: skip
        finally:
            dataset.CHUNK_EPISODES[setting] = old
        assert files[0] == files[1]


@pytest.mark.parametrize("setting", dataset.SETTINGS)
def test_truth_columns_are_the_reset_options(data, setting):
    """Every row's truth (both slots: fault, onset, magnitude, profile, its times, the level at t) is the
    episode's fault specs; fault_active is t >= the earliest onset; the card counts the kinds."""
    cols = _read(data / f"{setting}-unseen.parquet")
    n = N_LAYER1 if setting == "layer1" else N_TEAM
    robots = 1 if setting == "layer1" else 3
    seen = {"profiles": set(), "two": 0}
    for i in range(n):
        specs = _specs_of(setting, i)
        for r in range(robots):
            rows = (cols["episode"] == i) & (cols["robot"] == r)
            mine = [s for s in specs if s.robot == r]
            assert len(mine) <= 2 and [s.onset_s for s in mine] == sorted(s.onset_s for s in mine)
            seen["two"] += len(mine) == 2
            t = cols["t"][rows]
            for slot, fc, oc, mc, pc, rc, onc, offc, lc in SLOT_COLUMNS:
                if slot >= len(mine):
                    assert (cols[fc][rows] == -1).all() and (cols[pc][rows] == -1).all()
                    assert np.isnan(cols[oc][rows]).all() and (cols[lc][rows] == 0).all()
                    continue
                s = mine[slot]
                seen["profiles"].add(s.profile)
                assert set(cols[fc][rows].tolist()) == {FAULTS.index(s.fault)}
                assert set(cols[oc][rows].tolist()) == {s.onset_s}
                assert s.onset_s == round(s.onset_s, 1)
                for col, value in ((mc, s.magnitude), (rc, s.ramp_s), (onc, s.on_s), (offc, s.off_s)):
                    got = cols[col][rows]
                    assert np.isnan(got).all() if value is None else set(got.tolist()) == {value}, col
                assert set(cols[pc][rows].tolist()) == {PROFILES.index(s.profile)}
                np.testing.assert_allclose(cols[lc][rows], [s.level(x) for x in t], atol=1e-9)
            onset = min((s.onset_s for s in mine), default=np.inf)
            np.testing.assert_array_equal(cols["fault_active"][rows], t >= onset - 1e-9)
    card = json.loads((data / "card.json").read_text())["files"][f"{setting}-unseen.parquet"]
    assert card["profiles"] == list(PROFILES) and card["robots_with_two_faults"] == seen["two"]
    assert sum(card["faults_per_profile"].values()) == sum(
        ((cols["step"] == 1) & (cols[p] >= 0)).sum() for p in ("profile", "profile2")
    )
    # the new kinds reach these first episodes (nothing of a spec is dropped on the way to the env)
    assert seen["two"] >= 1 and {"incipient", "intermittent"} <= seen["profiles"]


def test_layer1_unseen_draw():
    """The layer-1 unseen draw: one robot's actuator faults only, every new kind among 500 runs (incipient
    slips, intermittent faults, slips milder than 0.4, two faults on different components), run seeds
    apart from the paper splits', and the campaign's draw of the same block untouched by it."""
    block = dataset.SPLITS["unseen"][0]
    draws = [draw_unseen_scenario({"seed": block}, i, dataset.LAYER1_UNSEEN_FAULTS) for i in range(500)]
    specs = [s for faults, _ in draws for s in faults]
    assert all(s.robot == 0 and s.fault in ACTUATOR_FAULTS for s in specs)
    assert {s.profile for s in specs if s.fault.endswith("_slip")} == set(PROFILES)
    assert all(0.5 <= s.magnitude <= 0.8 for s in specs if s.fault.endswith("_slip"))
    two = [faults for faults, _ in draws if len(faults) == 2]
    assert 30 < len(two) < 200  # 0.75 faulty x 0.3 second
    assert all(not set(COMPONENTS[a.fault]) & set(COMPONENTS[b.fault]) for a, b in two)
    healthy = sum(not faults for faults, _ in draws)
    assert 90 < healthy < 160  # p_healthy 0.25
    unseen_seeds = {seed for _, seed in draws}
    for split in ("train", "val", "test"):
        b, size = dataset.SPLITS[split]
        assert not unseen_seeds & {draw_scenario({"seed": b}, "layer1", i)[1] for i in range(size)}
    with pytest.raises(ValueError, match="actuator faults only"):
        draw_unseen_scenario({"seed": block}, 0, dataset.UNSEEN_FAULTS)


def _truth_predictions(truth, slot2=False):
    onset = np.fmin(truth["onset_s"], np.where(truth["fault2"] >= 0, truth["onset2_s"], np.nan))
    active = (truth["fault"] >= 0) & (truth["t"] >= onset - 1e-9)
    name = np.where(truth["fault2"] >= 0, truth["fault2"], truth["fault"]) if slot2 else truth["fault"]
    return {"episode": truth["episode"], "robot": truth["robot"], "t": truth["t"], "detected": active,
            "isolated": np.where(active, name, -1)}  # fmt: skip


@pytest.mark.parametrize("setting", dataset.SETTINGS)
def test_truth_scores_perfectly_on_unseen(data, setting):
    """The truth (detected from the earliest onset, the first fault isolated) scores no false alarm, no
    miss, a zero delay, every isolation right, per kind too; naming the second fault is right as well;
    naming a fault the robot does not have is wrong."""
    truth = load_truth(data, "unseen", setting)
    for slot2 in (False, True):
        result = score(truth, _truth_predictions(truth, slot2))
        o = result["overall"]
        assert o["false_alarm_runs"] == o["false_alarm_events"] == o["missed_detections"] == 0
        assert o["detection_delay_s"]["n"] == result["faulty_runs"] > 0 and o["detection_delay_s"]["max"] == 0.0
        assert o["isolation_accuracy"] == 1.0 and o["correct_percent"] == 100.0
        assert sum(v["runs"] for v in result["per_kind"].values()) == result["faulty_runs"]
        assert all(v["isolation_accuracy"] == 1.0 for v in result["per_kind"].values())
    if setting == "team":
        assert "two_faults" in result["per_kind"]
    wrong = _truth_predictions(truth)
    faulty = wrong["isolated"] >= 0
    other = (wrong["isolated"] + 1) % len(ACTUATOR_FAULTS)  # another actuator fault ...
    mine = (other == truth["fault"]) | (other == truth["fault2"])
    wrong["isolated"] = np.where(faulty & ~mine, other, -1)  # ... or none
    assert score(truth, wrong)["overall"]["isolation_accuracy"] == 0.0


def test_cli_score_unseen(data, tmp_path, capsys):
    truth = load_truth(data, "unseen", "team", reference=True)
    path = tmp_path / "bank.parquet"
    pq.write_table(pa.table(truth["predictions"]), path)
    args = ["score", str(path), "--split", "unseen", "--data", str(data), "--setting", "team"]
    assert cli.main([*args, "--json", str(tmp_path / "s.json")]) == 0
    out = capsys.readouterr().out
    assert "kind (faulty runs)" in out and "two_faults" in out
    assert json.loads((tmp_path / "s.json").read_text())["split"] == "unseen"


# The sha256 of the paper splits' first episodes at DATASET_VERSION 2 (pyarrow 26.0.1): the rows main
# wrote before the unseen split existed (the extended truth columns live in the unseen split only),
# but for version 2's layer-2 kinds (an offset of unknown size named before it is sized; docs/dataset.md).
PAPER_BYTES = {
    ("layer1", "test", 40): "d14f9092d436ab99975d69e70ad644639871200499c4be760ab6db6a64750df7",
    ("team", "val", 2): "17bf6e121c8345819dfefa6cff21a9ed7b96c3dcc2b2f15b5734591ce693f0eb",
}


@pytest.mark.skipif(pa.__version__ != "26.0.1", reason="the pinned bytes are pyarrow 26.0.1's")
def test_paper_splits_bytes_unchanged(tmp_path):
    assert dataset.DATASET_VERSION == 2
    for (setting, split, n), digest in PAPER_BYTES.items():
        entry = dataset.write_split(setting, split, tmp_path, episodes=n, workers=1)
        assert hashlib.sha256((tmp_path / entry["file"]).read_bytes()).hexdigest() == digest == entry["sha256"]
        names = pq.read_schema(tmp_path / entry["file"]).names
        assert "profile" not in names and "fault2" not in names
