"""``report.md``: every table of ``results.json`` beside the paper's (made from the results dict only)."""

from __future__ import annotations

from coopfdi_env.fdi.models import HYPOTHESES
from coopfdi_env.sim.faults import ACTUATOR_FAULTS

from .metrics import BUMPER_COLUMNS, BUMPER_ROWS, LAYER2_CLASSES

__all__ = ["render"]


def _f(x, nd: int = 2, unit: str = "") -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.{nd}f}{unit}"
    return f"{x}{unit}"


def _rate(x) -> str:
    return "–" if x is None else f"{x:.2e}"


def _table(header: list[str], rows: list[list]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def _confusion(matrix, row_labels, col_labels, counts=None, extra=None) -> list[str]:
    header = ["true \\ diagnosed", *col_labels] + (["runs"] if counts else []) + ([extra[0]] if extra else [])
    rows = []
    for i, row in enumerate(matrix):
        cells = [row_labels[i]] + ["·" if v == 0 else _f(v, 1) if v is not None else "–" for v in row]
        if counts:
            cells.append(counts[i])
        if extra:
            cells.append(_f(extra[1][i], 1))
        rows.append(cells)
    return _table(header, rows)


_L1_LABELS = [f"M{k} {name}" for k, name in enumerate(HYPOTHESES)]
_L1_COLS = [f"H{k}" for k in range(8)]


def _layer1(plant: str, s: dict, paper: dict) -> list[str]:
    l1 = s["layer1"]
    out = [f"### Layer 1, {plant} plant, detector `{l1['detector']}`", ""]
    out += _table(
        ["", "ours", "paper"],
        [
            ["runs", l1["runs"], paper["runs"]],
            [
                "false alarms",
                f"{l1['false_alarms']} ({l1['false_alarms_healthy_runs']} in healthy runs, "
                f"{l1['false_alarms_before_onset']} before an onset)",
                paper["false_alarms"],
            ],
            ["final diagnosis correct", _f(l1["correct_percent"], 1, " %"), f"{paper['correct_percent']} %"],
            ["missed detections (faulty runs never detected)", l1["missed_detections"], "–"],
            ["detected but not isolated by the end", l1["detected_not_isolated"], "–"],
        ],
    )
    out += [
        "",
        "Table I, mean times after the onset, s (ours: detection over detected runs, isolation over "
        "correctly isolated runs; n = runs):",
        "",
    ]
    header = ["", *[f"{k} {f}" for k, f in enumerate(ACTUATOR_FAULTS, 1)]]
    det, iso = l1["detection_time_stats"], l1["isolation_time_stats"]
    out += _table(
        header,
        [
            ["detection, paper", *[_f(paper["detection_time_s"][f], 1) for f in ACTUATOR_FAULTS]],
            ["detection, ours", *[_f(det[f]["mean"], 2) for f in ACTUATOR_FAULTS]],
            [
                "detection, ours median / p90",
                *[f"{_f(det[f]['median'], 1)} / {_f(det[f]['p90'], 1)}" for f in ACTUATOR_FAULTS],
            ],
            ["isolation, paper", *[_f(paper["isolation_time_s"][f], 1) for f in ACTUATOR_FAULTS]],
            ["isolation, ours", *[_f(iso[f]["mean"], 2) for f in ACTUATOR_FAULTS]],
            ["n detected / isolated", *[f"{det[f]['n']} / {iso[f]['n']}" for f in ACTUATOR_FAULTS]],
        ],
    )
    out += ["", "Confusion matrix, % of each true mode (H0: nothing isolated):", ""]
    out += _confusion(l1["confusion_percent"], _L1_LABELS, _L1_COLS, counts=l1["runs_per_mode"])
    comp = s.get("layer1_comparison", {})
    if len(comp) > 1:
        out += ["", "Detectors on the same rollouts:", ""]
        rows = []
        for spec, c in comp.items():
            d = [v["mean"] for v in c["detection_time_stats"].values() if v["mean"] is not None]
            i = [v["mean"] for v in c["isolation_time_stats"].values() if v["mean"] is not None]
            rows.append(
                [
                    f"`{spec}`",
                    c["false_alarms"],
                    _f(c["correct_percent"], 1, " %"),
                    _f(c["faulty_correct_percent"], 1, " %"),
                    c["missed_detections"],
                    c["detected_not_isolated"],
                    _f(sum(d) / len(d) if d else None, 2),
                    _f(sum(i) / len(i) if i else None, 2),
                ]
            )
        rows.append(
            [
                "paper (bank)",
                0,
                "99.6 %",
                "–",
                "–",
                "–",
                _f(sum(paper["detection_time_s"].values()) / 7, 2),
                _f(sum(paper["isolation_time_s"].values()) / 7, 2),
            ]
        )
        out += _table(
            [
                "detector",
                "false alarms",
                "correct (all runs)",
                "correct (faulty runs)",
                "missed",
                "detected, not isolated",
                "mean detection s (over faults)",
                "mean isolation s",
            ],
            rows,
        )
    return out + [""]


def _layer2(plant: str, s: dict, paper: dict) -> list[str]:
    by = s["layer2_by_sample_count"]
    out = [f"### Layer 2, {plant} plant", ""]
    if s["layer2"].get("measured_on", plant) != plant:
        return out + [
            f"The tables of the {s['layer2']['measured_on']} plant hold: layer 2 was {s['layer2']['note']}.",
            "",
        ]
    names = {sc: f"ours, n {sc} (sonar {v['n_sonar']}, compass {v['n_compass']})" for sc, v in by.items()}
    rows = [
        ["runs", *[v["runs"] for v in by.values()], paper["runs"]],
        ["runs with a false alarm", *[v["false_alarms"] for v in by.values()], paper["false_alarms"]],
        ["final statuses correct", *[_f(v["correct_percent"], 1, " %") for v in by.values()], "100 %"],
        [
            "offsets identified / offset runs",
            *[f"{v['offsets_identified']} / {v['offsets']}" for v in by.values()],
            "–",
        ],
        [
            "offset size error, mean / max",
            *[
                f"{_f(v['magnitude_error_percent']['mean'], 2)} / {_f(v['magnitude_error_percent']['max'], 2)} %"
                for v in by.values()
            ],
            f"within {paper['magnitude_error_percent_simulation']:.0f} % (sim.), "
            f"{paper['magnitude_error_percent_experiment']:.0f} % (exp.)",
        ],
        [
            "offsets within 4 %",
            *[f"{v['offsets_within_4_percent']} / {v['offsets_identified']}" for v in by.values()],
            "all",
        ],
        ["meetings", *[v["meetings"] for v in by.values()], "–"],
        ["pair tests between healthy sensors", *[v["healthy_pair_tests"] for v in by.values()], "–"],
        [
            "failed: measured / expected",
            *[f"{v['healthy_pair_test_failures']} / {_f(v['pair_test_failures_expected'], 1)}" for v in by.values()],
            "–",
        ],
        [
            "per-test false-alarm rate, measured",
            *[_rate(v["pair_false_alarm_rate"]) for v in by.values()],
            _rate(paper["pair_false_alarm_rate"]) + " (design)",
        ],
        [
            "per-test false-alarm rate, predicted",
            *[_rate(v["pair_false_alarm_rate_predicted"]) for v in by.values()],
            "–",
        ],
    ]
    out += _table(["", *names.values(), "paper (n sonar 3, compass 2)"], rows)
    main = s["layer2"]
    out += [
        "",
        f"Confusion matrix, n {main['sample_count']}, % of each true mode (a run's class: the one sensor "
        "that ended `faulty`, with its kind; 'none' when none did):",
        "",
    ]
    out += _confusion(
        main["confusion_percent"],
        list(LAYER2_CLASSES),
        list(LAYER2_CLASSES),
        counts=main["runs_per_mode"],
        extra=("unclassified", main["unclassified_percent"]),
    )
    if main["unclassified_reasons"]:
        out += ["", "Unclassified runs: " + ", ".join(f"{k} {v}" for k, v in main["unclassified_reasons"].items())]
    out += ["", "The paper's layer-2 confusion matrix is perfectly diagonal (100 % on the diagonal)."]
    return out + [""]


def _layer2_closed(c: dict, cfg: dict) -> list[str]:
    """The closed-loop campaign's table, the same rows as the open loop's, and what a meeting costs."""
    err = c["magnitude_error_percent"]
    a, t = c["approach_to_test_s"], c["run_time_s"]
    rows = [
        ["runs (unfinished: not every pair met in time)", f"{c['runs']} ({c['runs_unfinished']})"],
        ["runs with a false alarm", c["false_alarms"]],
        ["healthy runs with a healthy sensor marked faulty", c["healthy_runs_with_a_faulty_sensor"]],
        ["final statuses correct", _f(c["correct_percent"], 1, " %")],
        ["offsets identified / offset runs", f"{c['offsets_identified']} / {c['offsets']}"],
        ["offset size error, mean / max", f"{_f(err['mean'], 2)} / {_f(err['max'], 2)} %"],
        ["meetings (sonar tests void: both sonars obstructed)", f"{c['meetings']} ({c['void_sonar_tests']})"],
        ["pair tests between healthy sensors", c["healthy_pair_tests"]],
        [
            "failed: measured / expected",
            f"{c['healthy_pair_test_failures']} / {_f(c['pair_test_failures_expected'], 2)}",
        ],
        ["per-test false-alarm rate, measured", _rate(c["pair_false_alarm_rate"])],
        ["per-test false-alarm rate, predicted", _rate(c["pair_false_alarm_rate_predicted"])],
        [
            "approach to completed test, s: median / p90 / max",
            f"{_f(a['median'], 1)} / {_f(a['p90'], 1)} / {_f(a['max'], 1)}",
        ],
        ["run length, s: median / max", f"{_f(t['median'], 1)} / {_f(t['max'], 1)}"],
    ]
    out = _table(["", "ours, closed loop"], rows)
    out += ["", "Confusion matrix, % of each true mode:", ""]
    out += _confusion(
        c["confusion_percent"],
        list(LAYER2_CLASSES),
        list(LAYER2_CLASSES),
        counts=c["runs_per_mode"],
        extra=("unclassified", c["unclassified_percent"]),
    )
    if c["unclassified_reasons"]:
        out += ["", "Unclassified runs: " + ", ".join(f"{k} {v}" for k, v in c["unclassified_reasons"].items())]
    return out + [""]


def _bumper(plant: str, s: dict) -> list[str]:
    b = s["bumper"]
    if "skipped" in b:
        return [f"### Virtual bumper, {plant} plant", "", f"Not run: {b['skipped']}.", ""]
    out = [
        f"### Virtual bumper, {plant} plant",
        "",
        "Rows: the scenario (a wall collision, or a real stuck wheel in the open); columns: the first "
        "probe's outcome, % of the row: collision (the virtual bumper dismissed it), fault (confirmed), "
        "inconclusive (the probe ended without a verdict), no verdict (no probe ended within "
        f"{b.get('max_steps', '–')} steps).",
        "",
    ]
    out += _confusion(b["confusion_percent"], list(BUMPER_ROWS), list(BUMPER_COLUMNS), counts=b["runs_per_row"])
    out += ["", "By scenario (counts):", ""]
    out += _table(["scenario", *BUMPER_COLUMNS], [[k, *v.values()] for k, v in b["by_scenario"].items()])
    out += [
        "",
        f"Confirmed faults isolated as the right fault: {_f(b['confirmed_right_fault_percent'], 1, ' %')}. "
        "The paper reports no campaign for the virtual bumper, only one experiment (Fig. 6).",
        "",
    ]
    return out


def _pairwise(results: dict) -> list[str]:
    rows = []
    for sc, sensors in results["pairwise"].items():
        for sensor, v in sensors.items():
            lo, hi = v["measured_rate_ci95"]
            rows.append(
                [
                    sc,
                    sensor,
                    v["n"],
                    _f(v["threshold"], 3),
                    v["draws"],
                    v["failures"],
                    f"{_rate(v['measured_rate'])} [{_rate(lo)}, {_rate(hi)}]",
                    _rate(v["predicted_rate"]),
                ]
            )
    out = [
        "### Synthetic pairwise tests (two healthy sensors)",
        "",
        "Readings drawn with the layer-2 noise, averaged and compared exactly as the diagnoser does; "
        "the prediction is 2 (1 - Phi(D_TH sqrt(n) / sigma_d)), sigma_d of eq. 14. The paper designs for "
        "1 - P_n = 1e-4.",
        "",
    ]
    out += _table(
        ["sample count", "sensor", "n", "threshold", "draws", "failures", "measured rate [95 %]", "predicted"], rows
    )
    return out + [""]


def _unseen_note(cfg: dict, plants: dict) -> list[str]:
    """The layer-1 section's first paragraph for ``--faults unseen``."""
    two = {p: s["layer1"].get("runs_with_two_faults") for p, s in plants.items() if "layer1" in s}
    return [
        "**The runs' faults are not the paper's** (`--faults unseen`): each run's faults are drawn as the "
        "dataset's layer-1 unseen split draws them (`draw_unseen_scenario` with `LAYER1_UNSEEN_FAULTS`, "
        "docs/dataset.md), not the paper's mode among M0..M7: a healthy robot, or actuator faults that are "
        "incipient (a ramp), intermittent or abrupt, slips milder than the paper's, and runs with two faults "
        "(" + ", ".join(f"{n} on {p}" for p, n in two.items()) + "). "
        f"Each run: one robot, the wander policy, noise `{cfg['layer1_noise']}`, dt 0.1 s, probe off; the "
        f"onset is the earliest fault's, and a run lasts {cfg['layer1_after_onset_s']} s after the last fault "
        f"reaches its full level ({cfg['layer1_healthy_s']} s healthy) or ends once every detector has latched "
        "its diagnosis. A false alarm is a detection before the onset or in a healthy run. A final diagnosis "
        "is correct if it names one of the run's faults (as `coopfdi score` scores the unseen split); the "
        "confusion rows and the per-fault times are the earliest fault's. The paper's columns are its own "
        "campaign's, not the same faults.",
        "",
    ]


def render(results: dict) -> str:
    cfg, paper = results["config"], results["paper"]
    ex = results.get("execution", {})
    lines = [
        "# coopfdi reproduce: our numbers beside the paper's",
        "",
        f"Runs per campaign: {cfg['runs']}; plants: {', '.join(cfg['plants'])}; seed {cfg['seed']}; layer-1 "
        f"detector `{cfg['detector']}` (compared: {', '.join(f'`{d}`' for d in cfg['compare']) or 'none'}).",
        "",
    ]
    if cfg.get("learned") is not None:  # reproduce --learned MODEL (absent: the report of before)
        lines += [
            f"Layer-1 detector `learned` beside them: the coopfdi learned model `{cfg['learned']}` (sha256 "
            f"`{cfg['learned_sha256'][:16]}...`), on the same rollouts (docs/learned_detector.md). Its runs are "
            f"this campaign's (seed {cfg['seed']}), not the dataset's train or val splits (block seeds "
            "1,000,000 and 2,000,000) unless --seed is one of those.",
            "",
        ]
    if ex:
        lines += [
            f"Executed with {ex['workers']} worker(s), backend {ex['backend']}, in {ex['wall_s']:.1f} s "
            f"({ex['resumed_runs']} runs resumed from runs.jsonl).",
            "",
        ]
    plants = results["plants"]
    if any("layer1" in s for s in plants.values()):
        lines += ["## Layer 1: continuous FDI (paper section 3.3)", ""]
        if cfg.get("faults", "paper") == "unseen":  # reproduce --faults unseen (absent: the report of before)
            lines += _unseen_note(cfg, plants)
        else:
            lines += [
                f"Each run: one robot, the wander policy, noise `{cfg['layer1_noise']}`, dt 0.1 s, probe off; the "
                f"mode drawn uniformly among M0..M7, the onset uniformly in {cfg['layer1_onset_range_s']} s "
                f"(0.1 s grid); a run lasts {cfg['layer1_after_onset_s']} s after the onset "
                f"({cfg['layer1_healthy_s']} s healthy) or ends once every detector has latched its diagnosis. "
                "A false alarm is a detection before the onset or in a healthy run.",
                "",
            ]
        lines += [
            "The paper's confusion matrix (eq. 13), % of each true mode:",
            "",
        ]
        lines += _confusion(paper["layer1"]["confusion_percent"], _L1_LABELS, _L1_COLS) + [""]
        for plant, s in plants.items():
            if "layer1" in s:
                lines += _layer1(plant, s, paper["layer1"])
        lines += [
            "Reading the layer-1 tables: times are counted from the onset on the 0.1 s grid. A wheel fault acts "
            "from the first step that starts at the onset, so its first faulty reading comes 0.1 s after it; an "
            "encoder fault already zeroes the reading taken at the onset. With P(H0) < P_DT for 3 consecutive "
            "steps, the earliest possible detection is therefore 0.3 s for a wheel fault and 0.2 s for an "
            "encoder fault (the paper's 0.3 s for faults 6 and 7 is 3 steps in its own convention). `bank` uses "
            "the innovation Y - C X^-, `bank_posterior` eq. 10 as printed (Y - C X); both weigh it with S.",
            "",
        ]
    if any("layer2" in s for s in plants.values()):
        lines += [
            "## Layer 2: cooperative FDI (paper section 4.2)",
            "",
            f"Each run: three robots, noise `{cfg['layer2_noise']}`, none or one of the four sensor faults "
            f"(uniformly) on a random robot from the start, {cfg['layer2_rounds']} rounds of meetings of every "
            "pair (coopfdi_env.runner.layer2.layer2_run), the same seeds under both sample counts.",
            "",
        ]
        for plant, s in plants.items():
            if "layer2" in s:
                lines += _layer2(plant, s, paper["layer2"])
        if "pairwise" in results:
            lines += _pairwise(results)
    closed = [
        s["layer2_closed"] for s in plants.values() if "layer2_closed" in s and "skipped" not in s["layer2_closed"]
    ]
    if closed:
        lines += [
            "## Layer 2 in closed loop (not in the paper)",
            "",
            f"Each run: three robots that drive to meet (coopfdi_env.control.MeetingPolicy, told by the diagnoser "
            f"when a check completes) in the pymunk plant's default arena with its pillars, no teleporting; noise "
            f"`{cfg['layer2_noise']}`; none or one of the four sensor faults (uniformly) on a random robot from the "
            'start, offsets 2-4 thresholds with a random sign; the close-range meeting (CoopParams(meeting="close")); '
            f"until every pair has met {cfg['closed_rounds']} times or {cfg['closed_max_s']:g} s have passed "
            "(coopfdi_env.runner.layer2.layer2_closed_run). The approach starts when either robot of the pair first "
            "targets the other after their last meeting.",
            "",
        ]
        lines += _layer2_closed(closed[0], cfg)
    if any("bumper" in s for s in plants.values()):
        lines += [
            "## Virtual bumper (paper section 3.4)",
            "",
            "bumper_run: a robot pressed into a wall (collision) or the same commands in the open with a real "
            'stuck wheel, probe="auto"; scored on the first probe.',
            "",
        ]
        for plant, s in plants.items():
            if "bumper" in s:
                lines += _bumper(plant, s)
    figs = results.get("figures") or {}
    if figs:
        lines += ["## Figures", ""]
        lines += [f"![{name}]({fname})" for name, fname in figs.items()] + [""]
    return "\n".join(lines)
