"""The dataset's definitions (docs/dataset.md): settings, frozen splits, fault distributions, columns,
the Parquet schema; what ``coopfdi dataset`` writes (:mod:`coopfdi_env.runner.dataset`) and
``coopfdi score`` / ``coopfdi learned`` read (:mod:`~coopfdi_env.runner.score`,
:mod:`~coopfdi_env.runner.learned`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import numpy as np

from coopfdi_env.fdi.cooperative import SENSORS
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, FAULTS, PROFILES, FaultDistribution
from coopfdi_env.sim.scenario import load_scenario

DATASET_VERSION = 2
SETTINGS = ("layer1", "team")
SPLITS: dict[str, tuple[int, int]] = {  # split: (block seed, episodes)
    "train": (1_000_000, 2_000),
    "val": (2_000_000, 200),
    "test": (3_000_000, 500),
    "unseen": (4_000_000, 500),  # faults beyond the paper's: UNSEEN_FAULTS
}
CHUNK_EPISODES = {"layer1": 100, "team": 20}  # episodes per row group (and per worker task)
LAYER1_PLANT = "pymunk"
TEAM_PLANT = "pymunk"
TEAM_NOISE = "paper_layer2"  # layer 2's sensors as section 4.2, layer 1's channels as section 2.1
TEAM_STEPS = 600  # 60 s episodes
TEAM_FAULTS = FaultDistribution()  # the core env's default: per robot healthy 0.4, actuator 0.3, sensor 0.3
TEAM_FAULT_KEY = 0xDA7A  # a team episode's faults: default_rng([episode seed, this])
DT_S = 0.1

# The team setting's unseen split: faults beyond the paper (incipient, intermittent, two per robot,
# milder magnitudes), docs/faults.md.
UNSEEN_FAULTS: FaultDistribution | None = FaultDistribution.unseen()
# The layer-1 setting's unseen split: the same kinds, one robot's actuator faults only (a second one on
# another wheel or encoder), onsets in the campaign's [1, 6] s; drawn by tasks.draw_unseen_scenario.
LAYER1_UNSEEN_FAULTS: FaultDistribution | None = dataclasses.replace(
    FaultDistribution.unseen(), p_healthy=0.25, p_actuator=0.75, p_sensor=0.0, onset_range_s=(1.0, 6.0),
    second_faults=ACTUATOR_FAULTS,
)  # fmt: skip


def split_faults(setting: str, split: str) -> FaultDistribution | None:
    """The fault distribution of ``split``: :data:`TEAM_FAULTS` for the team setting's paper splits,
    None for the layer-1 setting's (the layer-1 campaign's draw, M0..M7 uniform); the unseen split's
    is :data:`UNSEEN_FAULTS` (team) or :data:`LAYER1_UNSEEN_FAULTS` (layer 1), a ``ValueError`` where
    that is None."""
    _check(setting, split)
    if split != "unseen":
        return TEAM_FAULTS if setting == "team" else None
    dist = UNSEEN_FAULTS if setting == "team" else LAYER1_UNSEEN_FAULTS
    if dist is None:
        raise ValueError(
            f"split: 'unseen' has no fault distribution for the {setting} setting "
            f"(coopfdi_env/runner/dataset.py {'UNSEEN_FAULTS' if setting == 'team' else 'LAYER1_UNSEEN_FAULTS'} "
            "is None); expected one of train, val, test"
        )
    return dist


def _check(setting: str, split: str) -> None:
    if setting not in SETTINGS:
        raise ValueError(f"setting: expected one of {', '.join(SETTINGS)}, got {setting!r}")
    if split not in SPLITS:
        raise ValueError(f"split: expected one of {', '.join(SPLITS)}, got {split!r}")


def dataset_path(out: Path, setting: str, split: str, scenario: dict | None = None) -> Path:
    """The Parquet file of ``setting`` and ``split`` in ``out``; with a scenario (:func:`dataset_scenario`),
    ``{setting}-{split}-{the file's stem}.parquet``."""
    return Path(out) / (
        f"{setting}-{split}.parquet" if scenario is None else f"{setting}-{split}-{scenario['stem']}.parquet"
    )


def dataset_scenario(path, setting: str) -> dict:
    """The scenario file ``path`` (docs/faults.md) as ``coopfdi dataset --scenario`` uses it for ``setting``:
    :func:`~coopfdi_env.sim.scenario.load_scenario`'s dict (its checks, for the three-robot team) with
    ``name`` (the file's name), ``stem`` and ``sha256`` (of the file's bytes) added, and ``faults``
    ordered by robot and onset (stable: a robot's first slot acts first). It must have a ``faults`` key
    (``[]``: healthy robots): the episodes' faults are the file's. The layer-1 setting has one robot:
    its faults and poses must be robot_0's and its faults actuator faults. ``ValueError`` otherwise."""
    _check(setting, "train")
    sc = load_scenario(path)
    where = os.fspath(path)
    if "faults" not in sc:
        raise ValueError(
            f"scenario {where}: expected a faults key (coopfdi dataset takes the episodes' faults from the file; "
            "[] for healthy robots), got none"
        )
    if setting == "layer1":
        bad = [f for f in sc["faults"] if f["agent"] != "robot_0" or f["fault"] not in ACTUATOR_FAULTS]
        others = sorted(set(sc.get("poses", {})) - {"robot_0"})
        if bad or others:
            raise ValueError(
                f"scenario {where}: the layer1 setting has one robot, robot_0, with actuator faults only "
                f"({', '.join(ACTUATOR_FAULTS)}); got faults {bad} and poses of {others}"
            )
    with open(where, "rb") as f:
        digest = hashlib.sha256(f.read()).hexdigest()
    faults = sorted(sc["faults"], key=lambda f: (f["agent"], f["onset_s"]))
    return {**sc, "faults": faults, "name": Path(where).name, "stem": Path(where).stem, "sha256": digest}


# --------------------------------------------------------------------------------------------
# The columns
# --------------------------------------------------------------------------------------------

_N_PEERS = {"layer1": 0, "team": 2}


EXTENDED_SPLITS = ("unseen",)  # splits whose files carry the truth of the faults beyond the paper


def _extended(split: str | None) -> bool:
    return split in EXTENDED_SPLITS


def _columns(setting: str, split: str | None = None, extended: bool | None = None) -> list[tuple[str, str, str]]:
    """(name, arrow type, meaning) of every column of ``setting`` in ``split``'s files, in file order:
    the paper splits' (``split`` None: theirs), and for :data:`EXTENDED_SPLITS` (or ``extended`` True:
    a scenario file's) the truth of the faults beyond the paper after ``in_collision`` (the profile,
    its times and level of each fault, a robot's second fault)."""
    cols = [
        ("episode", "int32", "episode index in the split, 0.."),
        ("robot", "int8", "robot index (robot_0 is 0)"),
        ("step", "int16", "control step, 1..; the row holds the step's command and the readings after it"),
        ("t", "float64", "time at the end of the step, s (step x 0.1)"),
        ("cmd_right", "float32", "right wheel speed command applied during the step, rad/s"),
        ("cmd_left", "float32", "left wheel speed command, rad/s"),
        ("enc_right", "float32", "right encoder (w1), rad/s"),
        ("enc_left", "float32", "left encoder (w2), rad/s"),
        ("rate", "float32", "turn rate phi_dot from successive compass readings, rad/s"),
        ("compass", "float32", "compass heading, deg"),
        ("sonar", "float32", "sonar distance ahead, m (the range limit if nothing)"),
    ]
    for k in range(_N_PEERS[setting]):
        cols += [
            (f"peer{k}_visible", "bool", f"peer {k} (robot (i + 1 + {k}) mod 3) in view of the camera"),
            (f"peer{k}_bearing", "float32", f"bearing of peer {k}, deg CCW from the heading; 0 if not in view"),
            (f"peer{k}_range", "float32", f"camera range to peer {k}'s centre, m; 0 if not in view"),
        ]
    cols += [
        ("fault", "int8", "truth: the robot's scheduled fault, index into the card's fault_names, -1 healthy"),
        ("onset_s", "float64", "truth: its onset, s (NaN if healthy)"),
        ("magnitude", "float64", "truth: its magnitude (NaN if none; see coopfdi_env.sim.faults)"),
        ("fault_active", "bool", "truth: t >= onset_s"),
        ("in_collision", "bool", "truth: the robot touches a wall, a pillar or a peer"),
    ]
    if _extended(split) if extended is None else extended:
        for n, which in (("", "its first fault"), ("2", "its second fault")):
            if n:
                cols += [
                    ("fault2", "int8", "truth: the robot's second fault (another component), index into fault_names, "
                     "-1 none; a robot's faults are ordered by onset (onset_s <= onset2_s)"),
                    ("onset2_s", "float64", "truth: its onset, s (NaN if none)"),
                    ("magnitude2", "float64", "truth: its magnitude (NaN if none or it has none)"),
                ]  # fmt: skip
            cols += [
                (f"profile{n}", "int8", f"truth: {which}'s profile, index into the card's profiles "
                 "(0 abrupt, 1 incipient, 2 intermittent), -1 none"),
                (f"ramp{n}_s", "float64", f"truth: {which}'s ramp, s, if incipient (NaN otherwise)"),
                (f"on{n}_s", "float64", f"truth: {which}'s on period, s, if intermittent (NaN otherwise)"),
                (f"off{n}_s", "float64", f"truth: {which}'s off period, s, if intermittent (NaN otherwise)"),
                (f"level{n}", "float64", f"truth: the fraction of {which}'s magnitude acting at t (the batch's "
                 "faults_level: 0 before the onset, in an off period or without the fault; 1 when acting in "
                 "full); an actuator fault acted during this row's step at the previous row's level"),
            ]  # fmt: skip
    cols += [(f"l1_p{h}", "float32", f"layer 1 (reference): P(H{h})") for h in range(8)]
    cols += [
        ("l1_detected", "bool", "layer 1 (reference): detected"),
        ("l1_isolated", "int8", "layer 1 (reference): isolated fault, index into fault_names, -1 none"),
    ]
    if setting == "team":
        for s in SENSORS:
            cols += [
                (f"l2_{s}_status", "int8", f"layer 2 (reference): {s} status, index into the card's statuses"),
                (f"l2_{s}_kind", "int8", f"layer 2 (reference): {s} fault kind, -1 unknown, 0 offset, 1 stuck"),
                (f"l2_{s}_magnitude", "float32", f"layer 2 (reference): estimated {s} offset, NaN if none"),
            ]
    return cols


class _Rows:
    """Per-step rows of a chunk of episodes, gathered as arrays and put in file order at the end."""

    def __init__(self, setting: str, split: str | None = None, extended: bool | None = None):
        self.names = [c[0] for c in _columns(setting, split, extended)]
        self.types = {c[0]: c[1] for c in _columns(setting, split, extended)}
        self.parts: dict[str, list[np.ndarray]] = {n: [] for n in self.names}

    def add(self, **cols) -> None:
        for name in self.names:
            self.parts[name].append(np.asarray(cols[name]).reshape(-1))

    def arrays(self) -> dict[str, np.ndarray]:
        out = {n: np.concatenate(p).astype(_NUMPY[self.types[n]], copy=False) for n, p in self.parts.items()}
        order = np.lexsort((out["robot"], out["step"], out["episode"]))
        return {n: a[order] for n, a in out.items()}


_NUMPY = {"int8": np.int8, "int16": np.int16, "int32": np.int32, "float32": np.float32, "float64": np.float64}
_NUMPY["bool"] = np.bool_


def _truth(sim, idx, t: float, levels: np.ndarray | None = None) -> dict:
    """The truth columns of the runs ``idx`` at time ``t``, each (len(idx), robots); with ``levels``
    (the fault table's levels at t, (E, robots, slots)) also the extended ones (:func:`_columns`)."""
    f = sim.faults
    code = f.code[idx]
    onset = np.where(code >= 0, f.onset_s[idx], np.nan)
    first = f.onsets_s[idx].min(axis=-1)  # the earliest onset (inf healthy): onset_s for one fault
    active = (code >= 0) & (t >= first - 1e-9)
    out = {
        "fault": code,
        "onset_s": onset,
        "magnitude": np.where(code >= 0, f.magnitude[idx], np.nan),
        "fault_active": active,
        "in_collision": sim.in_collision[idx],
    }
    if levels is None:
        return out
    for slot, n in ((0, ""), (1, "2")):
        has = f.codes[idx][..., slot] >= 0
        if slot:
            out["fault2"] = np.where(has, f.codes[idx][..., slot], -1)
            out["onset2_s"] = np.where(has, f.onsets_s[idx][..., slot], np.nan)
            out["magnitude2"] = np.where(has, f.magnitudes[idx][..., slot], np.nan)
        out[f"profile{n}"] = np.where(has, f.profile[idx][..., slot], -1)
        for key in ("ramp", "on", "off"):
            out[f"{key}{n}_s"] = np.where(has, getattr(f, f"{key}_s")[idx][..., slot], np.nan)
        out[f"level{n}"] = np.where(has, np.asarray(levels)[idx][..., slot], 0.0)
    return out


def _pyarrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ValueError("coopfdi dataset needs pyarrow: pip install 'coopfdi-env[dataset]'") from None
    return pa, pq


def _schema(setting: str, split: str, episodes: int, scenario: dict | None = None):
    pa, _ = _pyarrow()
    extended = _extended(split) or scenario is not None
    cols = _columns(setting, split, extended)
    fields = [pa.field(n, getattr(pa, t)() if t != "bool" else pa.bool_()) for n, t, _ in cols]
    meta = {
        "coopfdi.dataset_version": str(DATASET_VERSION),
        "coopfdi.setting": setting,
        "coopfdi.split": split,
        "coopfdi.episodes": str(episodes),
        "coopfdi.fault_names": json.dumps(list(FAULTS)),
    }
    if extended:
        meta["coopfdi.profiles"] = json.dumps(list(PROFILES))
    if scenario is not None:
        meta["coopfdi.scenario"] = json.dumps({"file": scenario["name"], "sha256": scenario["sha256"]})
    return pa.schema(fields, metadata=meta)


COMPRESSION = ("zstd", 9)
