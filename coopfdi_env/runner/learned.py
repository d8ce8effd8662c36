"""``coopfdi learned``: a data-driven layer-1 baseline trained on the dataset (docs/learned_detector.md).

A scikit-learn ``HistGradientBoostingClassifier`` over the windowed residual features of
:mod:`coopfdi_env.fdi.learned` (from what every layer-1 detector is fed: the rate, the encoders and
the commands), classes ``none`` and the setting's actuator faults, fitted on the train split's
per-step rows (label: the robot's fault where it is active, else ``none``), with the decision rule
(:class:`~coopfdi_env.fdi.learned.RuleParams`) chosen on the val split only (:data:`RULE_GRID`,
:func:`rule_objective`).

* :func:`load_runs`: a split's rows as padded runs (one per episode and robot).
* :func:`train`: fit on ``train``, choose the rule on ``val``; a model bundle (:func:`save_model`,
  :func:`load_model`: joblib plus a JSON of its settings beside it).
* :func:`predict`: a split's per-step predictions in the scorer's format
  (:mod:`coopfdi_env.runner.score`).
* :func:`replay`: any layer-1 detector (``"cusum"``, ``"bank"``, ``module:Class``) fed the logged
  rows, as predictions in the same format.
* :func:`compare`: bank (its own reference columns), CUSUM (replayed), learned, and the same
  pipeline trained on shuffled labels, scored on one split, with the paired difference of the
  learned and the shuffled detector per run.

Everything is a pure function of the files and the arguments (``random_state`` fixed, no time
written into a prediction): the same bytes of predictions on a re-run.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from coopfdi_env.fdi.detectors import make_detector
from coopfdi_env.fdi.learned import RuleParams, apply_rule, episode_features, feature_names
from coopfdi_env.fdi.models import BankParams
from coopfdi_env.sim.config import RobotParams, noise_preset
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, FAULTS

from .dataset_schema import DATASET_VERSION, DT_S, SPLITS, _pyarrow, dataset_path
from .learned_model import MODEL_FORMAT, load_model
from .score import load_truth, score

__all__ = [
    "MODEL_FORMAT",
    "WINDOW",
    "RULE_GRID",
    "HGB_PARAMS",
    "load_runs",
    "train",
    "save_model",
    "load_model",
    "predict",
    "predictions_table",
    "write_predictions",
    "replay",
    "rule_objective",
    "compare",
    "format_compare",
]

WINDOW = 5  # steps; chosen on the val split among 5 and 10 (docs/learned_detector.md)
LAYER1_NOISE = "paper_layer1"  # the layer-1 setting's noise preset (docs/dataset.md)
HGB_PARAMS = {  # fixed, not tuned: scikit-learn's defaults but early stopping off (no random split of the rows)
    "max_iter": 100,
    "learning_rate": 0.1,
    "max_leaf_nodes": 31,
    "min_samples_leaf": 20,
    "l2_regularization": 0.0,
    "early_stopping": False,
}
RULE_GRID = {
    "threshold": (0.02, 0.05, 0.1, 0.2, 0.3, 0.5),
    "k": (1, 2, 3, 5, 8, 12),
    "isolation": ("track", "latch"),
}
_READ = ("episode", "robot", "step", "t", "cmd_right", "cmd_left", "enc_right", "enc_left", "rate", "fault")
_READ += ("onset_s", "fault_active")


def _sklearn():
    try:
        import joblib
        from sklearn.ensemble import HistGradientBoostingClassifier
    except ImportError:
        raise ValueError("coopfdi learned needs scikit-learn: pip install 'coopfdi-env[dataset]'") from None
    return HistGradientBoostingClassifier, joblib


def _check_setting(setting: str) -> None:
    if setting != "layer1":
        raise ValueError(
            f"setting: expected 'layer1' (the learned detector sees layer 1's inputs and isolates actuator "
            f"faults only; the team setting is not done yet), got {setting!r}"
        )


def load_runs(data: Path, setting: str, split: str, classes: tuple[str, ...] = ("none", *ACTUATOR_FAULTS)) -> dict:
    """The rows of ``data/{setting}-{split}.parquet`` as padded runs (one per episode and robot, in
    episode, robot order): ``y`` (R, K, 3) = [rate, enc_right, enc_left], ``u`` (R, K, 2), ``valid``
    (R, K) (rows past a run's end are padding), ``label`` (R, K): the index in ``classes`` of the
    robot's fault where ``fault_active``, else 0 (``none``), and per run ``episode``, ``robot``,
    ``fault`` (code, -1 none), and ``setting``, ``split``,
    ``episodes``)."""
    _check_setting(setting)
    if split not in SPLITS:
        raise ValueError(f"split: expected one of {', '.join(SPLITS)}, got {split!r}")
    path = dataset_path(Path(data), setting, split)
    if not path.exists():
        raise ValueError(
            f"--data: expected {path.name} in {str(data)!r} (coopfdi dataset --setting {setting} --split {split} "
            "--out DIR), got no such file"
        )
    _, pq = _pyarrow()
    table = pq.read_table(path, columns=list(_READ))
    meta = table.schema.metadata or {}
    if meta.get(b"coopfdi.setting", b"").decode() != setting or meta.get(b"coopfdi.split", b"").decode() != split:
        raise ValueError(f"{path.name}: expected setting {setting!r} split {split!r} in its metadata, got {meta}")
    if int(meta.get(b"coopfdi.dataset_version", b"0")) != DATASET_VERSION:
        raise ValueError(f"{path.name}: expected dataset version {DATASET_VERSION}, got {meta}")
    c = {name: table.column(name).to_numpy() for name in _READ}
    order = np.lexsort((c["step"], c["robot"], c["episode"]))
    c = {k: v[order] for k, v in c.items()}
    key = c["episode"].astype(np.int64) * 64 + c["robot"].astype(np.int64)
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    lengths = np.diff(np.r_[starts, len(key)])
    R, K = len(starts), int(lengths.max())
    run = np.repeat(np.arange(R), lengths)
    pos = np.arange(len(key)) - starts[run]
    if not np.array_equal(c["step"], pos + 1):
        raise ValueError(f"{path.name}: expected steps 1, 2, ... without gaps in every run")
    y = np.zeros((R, K, 3), np.float32)
    u = np.zeros((R, K, 2), np.float32)
    y[run, pos] = np.stack([c["rate"], c["enc_right"], c["enc_left"]], axis=1)
    u[run, pos] = np.stack([c["cmd_right"], c["cmd_left"]], axis=1)
    valid = np.zeros((R, K), bool)
    valid[run, pos] = True
    code_to_class = np.zeros(len(FAULTS) + 1, np.int64)  # index code + 1
    for j, name in enumerate(classes[1:], start=1):
        code_to_class[FAULTS.index(name) + 1] = j
    label = np.zeros((R, K), np.int64)
    label[run, pos] = np.where(c["fault_active"], code_to_class[c["fault"].astype(np.int64) + 1], 0)
    return {
        "setting": setting,
        "split": split,
        "episodes": int(meta.get(b"coopfdi.episodes", b"0")),
        "y": y,
        "u": u,
        "valid": valid,
        "label": label,
        "episode": c["episode"][starts].astype(np.int64),
        "robot": c["robot"][starts].astype(np.int64),
        "fault": c["fault"][starts].astype(np.int64),
        "t": np.round((np.arange(K) + 1) * DT_S, 6),
    }


def _features(runs: dict, window: int) -> np.ndarray:
    return episode_features(runs["y"], runs["u"], RobotParams(), window)


def _proba(classifier, runs: dict, window: int) -> np.ndarray:
    """(R, K, C) class probabilities of every row (padding rows too, ignored downstream)."""
    X = _features(runs, window)
    R, K, F = X.shape
    p = np.zeros((R * K, len(classifier.classes_)))
    flat = runs["valid"].reshape(-1)
    p[flat] = classifier.predict_proba(X.reshape(R * K, F)[flat])
    return p.reshape(R, K, -1)


def predictions_table(runs: dict, detected: np.ndarray, isolated: np.ndarray, classes: tuple[str, ...]) -> dict:
    """The scorer's columns (episode, robot, step, t, detected, isolated as a fault name or None) of
    the valid rows of padded ``detected`` (R, K) and ``isolated`` (R, K) (class index - 1, -1 none)."""
    v = runs["valid"]
    R, K = v.shape
    names = np.array([None, *classes[1:]], dtype=object)
    return {
        "episode": np.broadcast_to(runs["episode"][:, None], (R, K))[v],
        "robot": np.broadcast_to(runs["robot"][:, None], (R, K))[v],
        "step": np.broadcast_to(np.arange(1, K + 1)[None, :], (R, K))[v],
        "t": np.broadcast_to(runs["t"][None, :], (R, K))[v],
        "detected": detected[v],
        "isolated": names[isolated[v] + 1].tolist(),
    }


def rule_objective(runs: dict, detected: np.ndarray, isolated: np.ndarray, classes: tuple[str, ...]) -> tuple:
    """What the rule is chosen for on val, larger is better, from padded runs (:func:`load_runs`) and
    the rule's padded outputs: first the runs right (the final isolation right, and no detection
    while the robot is healthy: before the onset, or all along), then the smaller mean detection
    delay of the faulty runs detected at or after the onset (``-inf`` if none is)."""
    valid, lab = runs["valid"], runs["label"]
    R = valid.shape[0]
    healthy = valid & (lab == 0)
    false_alarm = (detected & healthy).any(axis=1)
    last = valid.sum(axis=1) - 1
    final = isolated[np.arange(R), last] + 1
    truth = np.array([_truth_class(int(c), classes) for c in runs["fault"]], np.int64)
    right = int(((final == truth) & ~false_alarm).sum())
    hit = (truth > 0) & ~false_alarm & (detected & valid).any(axis=1)
    delays = (np.argmax(detected, axis=1) - np.argmax(lab != 0, axis=1))[hit] * DT_S
    return (right, -float(delays.mean()) if delays.size else -math.inf)


def _truth_class(code: int, classes) -> int:
    return 0 if code < 0 else classes.index(FAULTS[code])


def _grid():
    for iso in RULE_GRID["isolation"]:
        for k in RULE_GRID["k"]:
            for th in RULE_GRID["threshold"]:
                yield RuleParams(threshold=th, k=k, isolation=iso)


def train(
    data: Path,
    setting: str = "layer1",
    *,
    window: int = WINDOW,
    seed: int = 0,
    episodes: int | None = None,
    val_episodes: int | None = None,
    shuffle_labels: bool = False,
    hgb: dict | None = None,
) -> dict:
    """A model bundle: the classifier fitted on ``data``'s train split (its first ``episodes``
    runs' rows, default all) and the rule of :data:`RULE_GRID` with the best :func:`rule_objective`
    on the val split (its first ``val_episodes``, default all; the first in grid order on a tie).
    ``shuffle_labels``: the labels permuted over the rows (a seeded permutation) before the fit, the
    baseline that shows what the features and labels are worth. ``{"classifier", "settings",
    "val_grid"}``; the settings (a plain dict, what :func:`save_model` writes as JSON) hold the
    setting, the classes, the window, the rule, the classifier's parameters, the train and val
    files' episode counts and the wall times."""
    HGB, _ = _sklearn()
    import sklearn

    _check_setting(setting)
    classes = ("none", *ACTUATOR_FAULTS)
    params = {**HGB_PARAMS, **(hgb or {}), "random_state": int(seed)}
    started = time.perf_counter()
    runs = load_runs(data, setting, "train", classes)
    if episodes is not None:
        runs = _first_episodes(runs, episodes)
    X = _features(runs, window)[runs["valid"]]
    labels = runs["label"][runs["valid"]]
    if shuffle_labels:
        labels = np.random.default_rng([int(seed), 0x5EED]).permutation(labels)
    missing = sorted(set(range(len(classes))) - set(np.unique(labels).tolist()))
    if missing:
        raise ValueError(f"train split: expected rows of every class, got none of {[classes[m] for m in missing]}")
    classifier = HGB(**params).fit(X, labels)
    fit_s = time.perf_counter() - started
    started = time.perf_counter()
    val = load_runs(data, setting, "val", classes)
    if val_episodes is not None:
        val = _first_episodes(val, val_episodes)
    proba = _proba(classifier, val, window)
    grid = []
    best, best_key = None, None
    for rule in _grid():
        key = rule_objective(val, *apply_rule(rule, proba), classes)
        grid.append(
            {**asdict(rule), "runs_right": key[0], "mean_delay_s": round(-key[1], 4) if key[1] > -math.inf else None}
        )
        if best_key is None or key > best_key:
            best, best_key = rule, key
    tune_s = time.perf_counter() - started
    settings = {
        "format": MODEL_FORMAT,
        "detector": "HistGradientBoostingClassifier + coopfdi_env.fdi.learned.DecisionRule",
        "setting": setting,
        "classes": list(classes),
        "window": int(window),
        "features": feature_names(),
        "rule": asdict(best),
        "rule_chosen_on": {
            "split": "val",
            "episodes": int(np.unique(val["episode"]).size),
            "objective": list(best_key),
        },
        "classifier_params": params,
        "shuffle_labels": bool(shuffle_labels),
        "train": {"split": "train", "episodes": int(np.unique(runs["episode"]).size), "rows": int(labels.size)},
        "dataset_version": DATASET_VERSION,
        "sklearn_version": sklearn.__version__,
        "fit_s": round(fit_s, 1),
        "tune_s": round(tune_s, 1),
    }
    return {"classifier": classifier, "settings": settings, "val_grid": grid}


def _first_episodes(runs: dict, n: int) -> dict:
    keep = runs["episode"] < int(n)
    out = dict(runs)
    for k in ("y", "u", "valid", "label", "episode", "robot", "fault"):
        out[k] = runs[k][keep]
    out["episodes"] = int(n)
    return out


def save_model(bundle: dict, path: Path) -> Path:
    """The bundle with joblib at ``path``, its settings as JSON at ``path`` + ``.json``; returns the
    JSON's path."""
    _, joblib = _sklearn()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    joblib.dump({"classifier": bundle["classifier"], "settings": bundle["settings"]}, path)
    meta = path.with_name(path.name + ".json")
    meta.write_text(json.dumps({**bundle["settings"], "val_grid": bundle.get("val_grid")}, indent=2) + "\n")
    return meta


def predict(bundle: dict, data: Path, split: str, setting: str | None = None) -> dict:
    """The bundle's per-step predictions for every row of ``data``'s ``split`` (the scorer's columns,
    :func:`predictions_table`). ``setting`` (default: the model's) must be the model's setting."""
    s = bundle["settings"]
    setting = s["setting"] if setting is None else setting
    if setting != s["setting"]:
        raise ValueError(f"--setting: the model was trained on the {s['setting']!r} setting, got {setting!r}")
    classes = tuple(s["classes"])
    runs = load_runs(data, setting, split, classes)
    proba = _proba(bundle["classifier"], runs, s["window"])
    det, iso = apply_rule(RuleParams(**s["rule"]), proba)
    return predictions_table(runs, det, iso, classes)


def write_predictions(pred: dict, path: Path) -> Path:
    """``pred`` (scorer's columns) as Parquet (``.parquet``/``.pq``) or CSV, rows in the given order."""
    pa, pq = _pyarrow()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = pa.table(
        {
            "episode": pa.array(pred["episode"], pa.int32()),
            "robot": pa.array(pred["robot"], pa.int8()),
            "t": pa.array(pred["t"], pa.float64()),
            "detected": pa.array(pred["detected"], pa.bool_()),
            "isolated": pa.array(pred["isolated"], pa.string()),
        }
    )
    if path.suffix.lower() in (".parquet", ".pq"):
        pq.write_table(table, path, compression="zstd")
    else:
        from pyarrow import csv

        csv.write_csv(table, path)
    return path


def replay(spec: str, data: Path, split: str, setting: str = "layer1") -> dict:
    """Detector ``spec`` (``"cusum"``, ``"bank"``, ``module:Class``; built as the layer-1 campaign
    builds it: the setting's noise preset, the bank with the campaign's default ``BankParams``) fed
    every run's logged readings and commands step by step, one detector over all the runs (its rows
    must not depend on each other), as predictions. The readings are the file's float32 values, not
    the campaign's float64 ones (docs/learned_detector.md says how much that changes)."""
    _check_setting(setting)
    classes = ("none", *ACTUATOR_FAULTS)
    runs = load_runs(data, setting, split, classes)
    R, K = runs["valid"].shape
    options = {"params": BankParams()} if spec in ("bank", "bank_posterior") else {}
    det = make_detector(spec, robot=RobotParams(), dt_s=DT_S, noise=noise_preset(LAYER1_NOISE), n_robots=R, **options)
    det.reset()
    detected = np.zeros((R, K), bool)
    isolated = np.full((R, K), -1, np.int64)
    index = {name: j for j, name in enumerate(classes[1:])}
    y64, u64 = runs["y"].astype(np.float64), runs["u"].astype(np.float64)
    for k in range(K):
        d = det.update(y64[:, k].copy(), u64[:, k].copy())
        detected[:, k] = np.asarray(d.detected, bool)
        isolated[:, k] = [-1 if x is None else index[x] for x in d.isolated]
    return predictions_table(runs, detected, isolated, classes)


# --------------------------------------------------------------------------------------------
# The comparison table
# --------------------------------------------------------------------------------------------


def _per_run_right(truth: dict, pred: dict) -> dict[tuple[int, int], bool]:
    """(episode, robot) -> the run is right: final isolation right (by the scorer's rule) and no false alarm."""
    from .score import score

    return {(e, r): right and not fa for e, r, right, fa in score(truth, pred, per_run=True)["per_run"]}


def paired_difference(truth: dict, a: dict, b: dict) -> dict:
    """Runs right (final isolation right, no false alarm) of predictions ``a`` minus ``b`` on the same
    runs: the difference of the proportions, its 95 % interval (normal approximation of the paired
    differences), the discordant pairs and McNemar's exact two-sided binomial p-value."""
    ra, rb = _per_run_right(truth, a), _per_run_right(truth, b)
    keys = sorted(ra)
    d = np.array([int(ra[k]) - int(rb[k]) for k in keys], float)
    n = d.size
    mean = float(d.mean())
    half = 1.96 * float(d.std(ddof=1)) / math.sqrt(n) if n > 1 else float("nan")
    only_a, only_b = int((d > 0).sum()), int((d < 0).sum())
    m = only_a + only_b
    tail = sum(math.comb(m, i) for i in range(0, min(only_a, only_b) + 1)) / 2.0**m if m else 1.0
    return {
        "runs": n,
        "right_a": int(sum(ra.values())),
        "right_b": int(sum(rb.values())),
        "difference": round(mean, 4),
        "ci95": [round(mean - half, 4), round(mean + half, 4)],
        "only_a_right": only_a,
        "only_b_right": only_b,
        "mcnemar_p": min(1.0, 2.0 * tail),
    }


def compare(data: Path, split: str, model: Path, shuffled: Path | None = None, setting: str = "layer1") -> dict:
    """The scores on ``split`` of the bank (its reference columns), CUSUM (:func:`replay`), the learned
    model and, if given, the shuffled-label model; with the paired difference of learned minus
    shuffled (and learned minus bank)."""
    truth = load_truth(Path(data), split, setting, reference=True)
    rows: dict[str, Any] = {}
    preds = {"bank": truth["predictions"], "cusum": replay("cusum", data, split, setting)}
    bundle = load_model(model)
    preds["learned"] = predict(bundle, data, split, setting)
    if shuffled is not None:
        preds["learned, shuffled labels"] = predict(load_model(shuffled), data, split, setting)
    for name, pred in preds.items():
        rows[name] = score(truth, pred)
    out = {"setting": setting, "split": split, "scores": rows, "model": bundle["settings"]}
    out["paired"] = {"learned - bank": paired_difference(truth, preds["learned"], preds["bank"])}
    if shuffled is not None:
        out["paired"]["learned - shuffled"] = paired_difference(
            truth, preds["learned"], preds["learned, shuffled labels"]
        )
    out["paired"]["learned - never detect"] = paired_difference(truth, preds["learned"], _never(preds["learned"]))
    return out


def _never(pred: dict) -> dict:
    return {**pred, "detected": np.zeros_like(pred["detected"]), "isolated": [None] * len(pred["isolated"])}


def format_compare(result: dict) -> str:
    """The comparison as a Markdown table, then the paired differences."""

    def f(x, nd=2):
        return "-" if x is None else f"{x:.{nd}f}"

    lines = [
        f"{result['setting']} setting, {result['split']} split",
        "",
        "| detector | runs | all runs right | isolation accuracy (faulty) | delay mean / median / p90 s "
        "| false-alarm runs | false alarms per hour | missed-detection rate |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in result["scores"].items():
        o = r["overall"]
        d = o["detection_delay_s"]
        lines.append(
            f"| {name} | {r['runs']} | {f(o['correct_percent'])} % | {f(o['isolation_accuracy'], 3)} | "
            f"{f(d['mean'])} / {f(d['median'])} / {f(d['p90'])} | {o['false_alarm_runs']} | "
            f"{f(o['false_alarms_per_hour'])} | {f(o['missed_detection_rate'], 3)} |"
        )
    lines += ["", "Paired on the same runs (a run is right: final isolation right and no false alarm):", ""]
    for name, p in result["paired"].items():
        lines.append(
            f"* {name}: {p['right_a']} vs {p['right_b']} of {p['runs']} runs right, difference "
            f"{p['difference']:+.3f} (95 % CI {p['ci95'][0]:+.3f} to {p['ci95'][1]:+.3f}); only the first right "
            f"{p['only_a_right']}, only the second {p['only_b_right']}, McNemar exact p = {p['mcnemar_p']:.2g}"
        )
    return "\n".join(lines)
