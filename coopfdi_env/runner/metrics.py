"""From per-run records to the tables of ``results.json`` (pure functions of the records).

Records are sorted by index before anything is summed, so the numbers do not depend on the
order in which runs finished.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence

from coopfdi_env.sim.faults import ACTUATOR_FAULTS, SENSOR_FAULTS

__all__ = [
    "LAYER1_ROWS",
    "LAYER1_COLUMNS",
    "LAYER2_CLASSES",
    "BUMPER_ROWS",
    "BUMPER_COLUMNS",
    "layer1_summary",
    "layer2_summary",
    "layer2_closed_summary",
    "bumper_summary",
    "percent_matrix",
]

LAYER1_ROWS = ("M0", *(f"M{k}" for k in range(1, 8)))
LAYER1_COLUMNS = ("H0", *(f"H{k}" for k in range(1, 8)))
_L1_MODES = (None, *ACTUATOR_FAULTS)
LAYER2_CLASSES = ("none", *SENSOR_FAULTS)
BUMPER_ROWS = ("collision", "fault")
BUMPER_COLUMNS = ("collision", "fault", "inconclusive", "no_verdict")


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


def _mean(xs: Sequence[float]) -> float | None:
    return _r(math.fsum(xs) / len(xs)) if xs else None


def _stats(xs: Sequence[float]) -> dict:
    if not xs:
        return {"n": 0, "mean": None, "median": None, "p90": None, "max": None}
    s = sorted(xs)
    return {
        "n": len(s),
        "mean": _mean(s),
        "median": _r(statistics.median(s)),
        "p90": _r(s[min(len(s) - 1, int(math.ceil(0.9 * len(s))) - 1)]),
        "max": _r(s[-1]),
    }


def percent_matrix(counts: list[list[int]]) -> list[list[float | None]]:
    """Each row in percent of its own total (None for a row without runs)."""
    out = []
    for row in counts:
        total = sum(row)
        out.append([_r(100.0 * c / total, 2) if total else None for c in row])
    return out


def _sorted(records: Sequence[dict]) -> list[dict]:
    return sorted(records, key=lambda r: r["index"])


# --------------------------------------------------------------------------------------------
# Layer 1
# --------------------------------------------------------------------------------------------


def layer1_summary(records: Sequence[dict], detector: str) -> dict:
    """The layer-1 tables of one detector on one plant (see docs/results_schema.md).

    A record with ``faults`` (``coopfdi reproduce --faults unseen``: the run's fault specs; ``fault`` the
    earliest one's, the confusion row) is scored as ``coopfdi score`` scores the dataset's unseen split:
    the final isolation is right if it names any of the run's faults (a two-fault run that named its
    second fault is right off the diagonal), the onset is the earliest (``onset_s``), isolation times
    count where the final isolation is right; the summary then adds ``runs_with_two_faults``. For the
    paper's records (no ``faults``: one fault) right is the diagonal, and the summary is that of before."""
    records = _sorted(records)
    counts = [[0] * 8 for _ in range(8)]
    correct = faulty_correct = two_faults = 0
    specs = any("faults" in rec for rec in records)
    det_times: dict[str, list[float]] = {f: [] for f in ACTUATOR_FAULTS}
    iso_times: dict[str, list[float]] = {f: [] for f in ACTUATOR_FAULTS}
    false_healthy = false_before = missed = detected_not_isolated = 0
    steps = planned = 0
    for rec in records:
        o = rec["detectors"][detector]
        row = _L1_MODES.index(rec["fault"])
        col = 0 if o["isolated"] is None else 1 + ACTUATOR_FAULTS.index(o["isolated"])
        counts[row][col] += 1
        if "faults" in rec:
            named = {f["fault"] for f in rec["faults"]}
            right = o["isolated"] in named if named else o["isolated"] is None
            two_faults += len(named) > 1
        else:
            right = o["isolated"] == rec["fault"]
        correct += right
        faulty_correct += right and rec["fault"] is not None
        steps += rec["steps"]
        planned += rec["planned_steps"]
        if o["false_alarm"]:
            if rec["fault"] is None:
                false_healthy += 1
            else:
                false_before += 1
        if rec["fault"] is None:
            continue
        if o["detection_s"] is not None:
            det_times[rec["fault"]].append(o["detection_s"])
        elif not o["false_alarm"]:
            missed += 1
        if o["isolation_s"] is not None and right:
            iso_times[rec["fault"]].append(o["isolation_s"])
        if o["detection_s"] is not None and o["isolated"] is None:
            detected_not_isolated += 1
    runs = len(records)
    faulty = sum(rec["fault"] is not None for rec in records)
    out = {
        "detector": detector,
        "runs": runs,
        "runs_per_mode": [sum(row) for row in counts],
        "false_alarms": false_healthy + false_before,
        "false_alarms_healthy_runs": false_healthy,
        "false_alarms_before_onset": false_before,
        "missed_detections": missed,
        "detected_not_isolated": detected_not_isolated,
        "correct_percent": _r(100.0 * correct / runs, 2) if runs else None,
        "faulty_correct_percent": _r(100.0 * faulty_correct / faulty, 2) if faulty else None,
        "confusion_counts": counts,
        "confusion_percent": percent_matrix(counts),
        "detection_time_s": {f: _mean(det_times[f]) for f in ACTUATOR_FAULTS},
        "isolation_time_s": {f: _mean(iso_times[f]) for f in ACTUATOR_FAULTS},
        "detection_time_stats": {f: _stats(det_times[f]) for f in ACTUATOR_FAULTS},
        "isolation_time_stats": {f: _stats(iso_times[f]) for f in ACTUATOR_FAULTS},
        "detection_times_s": {f: det_times[f] for f in ACTUATOR_FAULTS},
        "steps_simulated": steps,
        "steps_planned": planned,
    }
    if specs:
        out["runs_with_two_faults"] = two_faults
    return out


# --------------------------------------------------------------------------------------------
# Layer 2
# --------------------------------------------------------------------------------------------


def _diagnosis(rec: dict) -> tuple[str | None, str | None]:
    """(class, why unclassified) of a run's final statuses: which sensor ended faulty, as what."""
    faulty = [
        (r, s, rep[s]["kind"])
        for r, rep in enumerate(rec["reports"])
        for s in ("sonar", "compass")
        if rep[s]["status"] == "faulty"
    ]
    if not faulty:
        return "none", None
    if len(faulty) > 1:
        return None, "several_faulty"
    robot, sensor, kind = faulty[0]
    if kind is None:
        return None, "kind_unknown"
    if rec["fault"] is not None and robot != rec["robot"]:
        return None, "wrong_robot"
    return f"{sensor}_{kind}", None


def _test_counts(rec: dict) -> tuple[int, int]:
    """(healthy sonar tests, healthy compass tests) of a run, from its meetings and fault."""
    if "healthy_sonar_tests" in rec:  # a closed-loop record counts them (some sonar tests are void)
        return rec["healthy_sonar_tests"], rec["healthy_compass_tests"]
    m, h = rec["meetings"], rec["healthy_tests"]
    if rec["fault"] is None:
        return m, m
    if rec["fault"].startswith("sonar"):
        return h - m, m
    return m, h - m


def layer2_summary(records: Sequence[dict], predicted: dict) -> dict:
    """The layer-2 tables of one plant and one sample count.

    ``predicted``: ``{"sonar": rate, "compass": rate, "n_sonar": n, "n_compass": n}`` of the
    diagnoser used (eq. 14 sigma_d and its n), for the expected number of failing healthy tests.
    """
    records = _sorted(records)
    k = len(LAYER2_CLASSES)
    counts = [[0] * k for _ in range(k)]
    unclassified = [0] * k
    reasons: dict[str, int] = {}
    errors: list[float] = []
    errors_by_fault: dict[str, list[float]] = {"sonar_offset": [], "compass_offset": []}
    false_alarms = correct = meetings = tests = failures = 0
    expected = 0.0
    for rec in records:
        row = LAYER2_CLASSES.index(rec["fault"] or "none")
        cls, why = _diagnosis(rec)
        if cls is None:
            unclassified[row] += 1
            reasons[why] = reasons.get(why, 0) + 1
        else:
            counts[row][LAYER2_CLASSES.index(cls)] += 1
        false_alarms += bool(rec["false_alarm"])
        correct += bool(rec["correct"])
        meetings += rec["meetings"]
        tests += rec["healthy_tests"]
        failures += rec["healthy_test_failures"]
        s, c = _test_counts(rec)
        expected += s * predicted["sonar"] + c * predicted["compass"]
        if rec["magnitude_error_percent"] is not None:
            errors.append(rec["magnitude_error_percent"])
            errors_by_fault[rec["fault"]].append(rec["magnitude_error_percent"])
    offsets = sum(rec["fault"] in ("sonar_offset", "compass_offset") for rec in records)
    runs = len(records)
    rows = [counts[r] + [unclassified[r]] for r in range(k)]
    percent = percent_matrix(rows)
    return {
        "runs": runs,
        "runs_per_mode": [sum(row) for row in rows],
        "false_alarms": false_alarms,
        "correct_percent": _r(100.0 * correct / runs, 2) if runs else None,
        "confusion_counts": counts,
        "confusion_percent": [row[:k] for row in percent],
        "unclassified_percent": [row[k] for row in percent],
        "unclassified_reasons": dict(sorted(reasons.items())),
        "magnitude_error_percent": _stats(errors),
        "magnitude_error_by_fault": {f: _stats(v) for f, v in errors_by_fault.items()},
        "offsets_identified": len(errors),
        "offsets": offsets,
        "offsets_within_4_percent": sum(e <= 4.0 for e in errors),
        "meetings": meetings,
        "healthy_pair_tests": tests,
        "healthy_pair_test_failures": failures,
        "pair_false_alarm_rate": _r(failures / tests, 8) if tests else None,
        "pair_false_alarm_rate_predicted": _r(expected / tests, 8) if tests else None,
        "pair_test_failures_expected": _r(expected, 3),
        "n_sonar": predicted["n_sonar"],
        "n_compass": predicted["n_compass"],
    }


def layer2_closed_summary(records: Sequence[dict], predicted: dict) -> dict:
    """The closed-loop layer-2 tables: :func:`layer2_summary`'s, and what the meetings cost.

    ``approach_to_test_s``: per completed meeting, from the start of the approach to the completed
    test; ``run_time_s``: the runs' lengths; ``runs_unfinished``: runs that reached their time limit
    before every pair had met the planned number of times; ``void_sonar_tests``.
    """
    out = layer2_summary(records, predicted)
    out["approach_to_test_s"] = _stats([d for rec in records for d in rec["approach_to_test_s"]])
    out["run_time_s"] = _stats([rec["time_s"] for rec in records])
    out["runs_unfinished"] = sum(not rec["finished"] for rec in records)
    out["void_sonar_tests"] = sum(rec["void_sonar_tests"] for rec in records)
    out["healthy_runs_with_a_faulty_sensor"] = sum(
        rec["fault"] is None
        and any(rep[s]["status"] == "faulty" for rep in rec["reports"] for s in ("sonar", "compass"))
        for rec in records
    )
    return out


# --------------------------------------------------------------------------------------------
# Virtual bumper
# --------------------------------------------------------------------------------------------


def bumper_summary(records: Sequence[dict], max_steps: int) -> dict:
    """Collisions against real faults: the first probe's outcome (rows truth, columns outcome).

    Columns: ``collision`` (the virtual bumper dismissed it), ``fault`` (confirmed),
    ``inconclusive`` (the probe ended without a verdict), ``no_verdict`` (no probe ended within
    ``max_steps``: none started, or it was still running).
    """
    records = _sorted(records)
    counts = [[0, 0, 0, 0], [0, 0, 0, 0]]
    by_fault: dict[str, dict[str, int]] = {}
    right_fault = 0
    for rec in records:
        row = 0 if rec["fault"] is None else 1
        if rec["outcome"] == "collision" and rec["virtual_bumper"]:
            col = 0
        elif rec["outcome"] == "confirmed":
            col = 1
        elif rec["steps"] < max_steps:
            col = 2
        else:
            col = 3
        counts[row][col] += 1
        name = rec["fault"] or "collision"
        cell = by_fault.setdefault(name, {c: 0 for c in BUMPER_COLUMNS})
        cell[BUMPER_COLUMNS[col]] += 1
        if row == 1 and col == 1 and rec["isolated"] == rec["fault"]:
            right_fault += 1
    faults = sum(counts[1])
    return {
        "runs": len(records),
        "runs_per_row": [sum(r) for r in counts],
        "confusion_counts": counts,
        "confusion_percent": percent_matrix(counts),
        "by_scenario": dict(sorted(by_fault.items())),
        "confirmed_right_fault_percent": _r(100.0 * right_fault / faults, 2) if faults else None,
        "max_steps": max_steps,
    }
