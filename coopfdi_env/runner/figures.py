"""The report's figures (matplotlib, Agg), made from ``results.json`` data only.

* ``probabilities_fault3.png``, ``probabilities_fault7.png``, ``probabilities_bumper.png``: the
  eight hypothesis probabilities over one seeded run each (the paper's Figs. 4-6), recorded by
  :func:`record_traces` into ``results["traces"]``;
* ``confusion_layer1.png``, ``confusion_layer2.png``, ``confusion_bumper.png``: heatmaps, ours
  per plant beside the paper's;
* ``detection_times.png``: histograms of the layer-1 detection times per fault and plant.

:func:`plot_probabilities` draws the first kind for any traces; ``coopfdi demo`` uses it too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from coopfdi_env.fdi.models import HYPOTHESES
from coopfdi_env.sim.faults import ACTUATOR_FAULTS
from coopfdi_env.sim.scene import BAR_COLOURS

from .common import pyplot
from .config import ReproduceConfig
from .metrics import BUMPER_COLUMNS, BUMPER_ROWS, LAYER1_COLUMNS, LAYER1_ROWS, LAYER2_CLASSES

__all__ = ["record_traces", "write_figures", "plot_probabilities", "TRACE_FAULTS"]

TRACE_FAULTS = {"fault3": "right_wheel_stuck", "fault7": "left_encoder_zero"}
TRACE_ONSET_S = 5.0
TRACE_AFTER_S = 5.0


def _seed(config: ReproduceConfig, k: int) -> int:
    return int(np.random.default_rng([config.seed, 5, k]).integers(2**31 - 1))


def record_traces(config: ReproduceConfig) -> dict:
    """One seeded run each through fault 3, fault 7 (per plant) and a virtual-bumper collision."""
    from coopfdi_env.fdi.detectors import BankDetector

    from .layer1 import bumper_run, layer1_env, layer1_rollout

    traces: dict[str, dict] = {}
    for k, (name, fault) in enumerate(TRACE_FAULTS.items()):
        for plant in config.plants:
            sim = layer1_env(plant, config.layer1_noise).sim
            det = BankDetector(robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise, params=config.layer1_bank)
            trace: list = []
            seed = _seed(config, k)
            run = layer1_rollout(
                seed,
                fault,
                {"bank": det},
                plant=plant,
                noise=config.layer1_noise,
                onset_range_s=(TRACE_ONSET_S, TRACE_ONSET_S),
                after_onset_s=TRACE_AFTER_S,
                trace=trace,
            )
            o = run.outcomes["bank"]
            traces[f"{name}_{plant}"] = {
                "fault": fault,
                "plant": plant,
                "seed": seed,
                "onset_s": run.onset_s,
                "detection_s": o.detection_s,
                "isolation_s": o.isolation_s,
                "isolated": o.isolated,
                "t_s": [t for t, _ in trace],
                "probabilities": [[round(float(p), 6) for p in d["bank"].probabilities[0]] for _, d in trace],
            }
    if "pymunk" in config.plants:
        for j in range(50):  # the first seeded wall scenario the bumper dismisses
            seed = _seed(config, 100 + j)
            trace = []
            rec = bumper_run(seed, None, max_steps=config.bumper_max_steps, params=config.layer1_bank, trace=trace)
            if rec.outcome == "collision":
                break
        traces["bumper_pymunk"] = {
            "fault": None,
            "plant": "pymunk",
            "seed": seed,
            "outcome": rec.outcome,
            "virtual_bumper": rec.virtual_bumper,
            "t_s": [t for t, _ in trace],
            "probabilities": [[round(p, 6) for p in r["probabilities"]] for _, r in trace],
            "probe": [r["probe"] for _, r in trace],
        }
    return traces


# One colour per hypothesis, the same as the bars of the rendered frames.
_COLOURS = ["#{:02x}{:02x}{:02x}".format(*rgb) for rgb in BAR_COLOURS]


def plot_probabilities(
    plt, traces: list[dict], title: str, path: Path, window_s: tuple[float, float] | None = (2.0, 3.0)
) -> None:
    """One panel per trace: P(H0)..P(H7) over time, with its marks; written to ``path`` (PNG).

    A trace holds ``t_s`` and ``probabilities`` (one row of 8 per time), and optionally:
    ``onset_s`` (a dashed line), ``detection_s`` and ``isolation_s`` (seconds after the onset:
    dotted and dash-dotted lines), ``probe`` (the probe state per time; shaded while
    ``"running"``), ``events`` (``[t_s, label]`` pairs: a thin line each, labelled), ``title``
    (the panel's title; by default the plant, seed and outcome). ``window_s``: the seconds shown
    before and after the onset, or ``None`` for the whole trace.
    """
    fig, axes = plt.subplots(len(traces), 1, figsize=(8, 2.6 * len(traces) + 1.2), squeeze=False, sharex=False)
    for ax, tr in zip(axes[:, 0], traces):
        t = np.array(tr["t_s"])
        p = np.array(tr["probabilities"])
        for k in range(p.shape[1]):
            ax.plot(t, p[:, k], color=_COLOURS[k], lw=1.6 if k in (0,) else 1.2, label=f"H{k} {HYPOTHESES[k]}")
        if tr.get("onset_s") is not None:
            ax.axvline(tr["onset_s"], color="grey", ls="--", lw=1)
            ax.text(tr["onset_s"], 1.02, " onset", color="grey", fontsize=8, va="bottom")
            for key, style in (("detection_s", ":"), ("isolation_s", "-.")):
                if tr.get(key) is not None:
                    ax.axvline(tr["onset_s"] + tr[key], color="k", ls=style, lw=0.8)
        for k, (t_event, label) in enumerate(tr.get("events", ())):
            ax.axvline(t_event, color="#555555", ls=":", lw=0.9)
            ax.text(
                t_event,
                0.93 - 0.13 * (k % 4),
                " " + label,
                fontsize=7,
                va="top",
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1},
            )
        if "probe" in tr:
            running = np.array([s == "running" for s in tr["probe"]])
            if running.any():
                ax.fill_between(
                    t, 0, 1, where=running, color="orange", alpha=0.15, step="pre", label="probe: wheel reversed"
                )
        sub = f"{tr['plant']} plant, seed {tr['seed']}" if "title" not in tr else tr["title"]
        if "title" not in tr and tr.get("isolated") is not None:
            sub += f": isolated {tr['isolated']}"
        if "title" not in tr and tr.get("outcome") is not None:
            sub += f": probe outcome {tr['outcome']}"
        ax.set_title(sub, fontsize=9, pad=10)  # clear of the onset label
        ax.set_ylim(-0.02, 1.05)
        if tr.get("onset_s") is not None and window_s is not None:  # the seconds around the onset
            ax.set_xlim(max(0.0, tr["onset_s"] - window_s[0]), min(float(t[-1]), tr["onset_s"] + window_s[1]))
        elif len(t):
            ax.set_xlim(0.0, float(t[-1]))
        ax.set_ylabel("P(H_i)")
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time, s")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    for ax in axes[1:, 0]:  # a probe shaded in a later panel only still gets its legend entry
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.11 if len(traces) == 1 else 0.07, 1, 1))
    fig.legend(handles, labels, fontsize=7, ncol=5, loc="lower center", frameon=False)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _heatmaps(plt, panels: list[tuple[str, list[list]]], rows, cols, title: str, path: Path) -> None:
    n = len(panels)
    fig, axes = plt.subplots(1, n, figsize=(0.55 * len(cols) * n + 1.5, 0.5 * len(rows) + 1.6), squeeze=False)
    for ax, (name, matrix) in zip(axes[0], panels):
        m = np.array([[np.nan if v is None else v for v in row] for row in matrix], dtype=float)
        ax.imshow(m, vmin=0, vmax=100, cmap="Blues")
        for i in range(m.shape[0]):
            for j in range(m.shape[1]):
                if not np.isnan(m[i, j]) and m[i, j] > 0:
                    ax.text(
                        j,
                        i,
                        f"{m[i, j]:.3g}",
                        ha="center",
                        va="center",
                        fontsize=7,
                        color="white" if m[i, j] > 60 else "black",
                    )
        ax.set_xticks(
            range(len(cols)),
            cols,
            fontsize=7,
            rotation=45 if max(map(len, cols)) > 3 else 0,
            ha="right" if max(map(len, cols)) > 3 else "center",
        )
        ax.set_yticks(range(len(rows)), rows, fontsize=7)
        ax.set_title(name, fontsize=9)
    fig.suptitle(title + " (rows: truth, columns: diagnosis, % of row)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _histograms(plt, results: dict, path: Path) -> None:
    plants = [p for p, s in results["plants"].items() if "layer1" in s]
    fig, axes = plt.subplots(len(plants), len(ACTUATOR_FAULTS), figsize=(14, 2.2 * len(plants) + 0.8), squeeze=False)
    paper = results["paper"]["layer1"]["detection_time_s"]
    for r, plant in enumerate(plants):
        times = results["plants"][plant]["layer1"]["detection_times_s"]
        for c, fault in enumerate(ACTUATOR_FAULTS):
            ax = axes[r, c]
            xs = times[fault]
            if xs:
                ax.hist(xs, bins=np.arange(0.0, max(xs) + 0.2, 0.1) - 0.05, color="#1f77b4", alpha=0.8)
                ax.axvline(float(np.mean(xs)), color="k", lw=1, label="our mean")
            ax.axvline(paper[fault], color="#d62728", ls="--", lw=1, label="paper")
            ax.set_title(f"M{c + 1} {fault}" if r == 0 else "", fontsize=7)
            ax.tick_params(labelsize=7)
            if c == 0:
                ax.set_ylabel(f"{plant}\nruns", fontsize=8)
            if r == len(plants) - 1:
                ax.set_xlabel("detection time, s", fontsize=7)
    axes[0, 0].legend(fontsize=6)
    fig.suptitle("Layer 1: detection time after the onset (histogram per fault)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_figures(results: dict, out: Path) -> dict[str, str]:
    """Write every figure the data allows into ``out``; returns {name: file name}."""
    plt = pyplot()
    out = Path(out)
    files: dict[str, str] = {}
    traces = results.get("traces", {})
    for name, fault in TRACE_FAULTS.items():
        group = [tr for key, tr in traces.items() if key.startswith(name + "_")]
        if group:
            fname = f"probabilities_{name}.png"
            plot_probabilities(
                plt, group, f"Hypothesis probabilities through fault {name[-1]} ({fault}), probe off", out / fname
            )
            files[f"probabilities_{name}"] = fname
    if "bumper_pymunk" in traces:
        plot_probabilities(
            plt,
            [traces["bumper_pymunk"]],
            'Virtual bumper: a wall collision, probe="auto"',
            out / "probabilities_bumper.png",
        )
        files["probabilities_bumper"] = "probabilities_bumper.png"
    plants = results["plants"]
    paper = results["paper"]
    l1 = [
        (f"ours, {p} ({s['layer1']['detector']})", s["layer1"]["confusion_percent"])
        for p, s in plants.items()
        if "layer1" in s
    ]
    if l1:
        _heatmaps(
            plt,
            l1 + [("paper, eq. 13", paper["layer1"]["confusion_percent"])],
            LAYER1_ROWS,
            LAYER1_COLUMNS,
            "Layer 1 confusion",
            out / "confusion_layer1.png",
        )
        files["confusion_layer1"] = "confusion_layer1.png"
        _histograms(plt, results, out / "detection_times.png")
        files["detection_times"] = "detection_times.png"
    l2 = [
        (f"ours, {p} (n: {s['layer2']['sample_count']})", s["layer2"]["confusion_percent"])
        for p, s in plants.items()
        if "layer2" in s and s["layer2"].get("measured_on", p) == p
    ]
    if l2:
        _heatmaps(
            plt,
            l2 + [("paper, section 4.2", paper["layer2"]["confusion_percent"])],
            LAYER2_CLASSES,
            LAYER2_CLASSES,
            "Layer 2 confusion",
            out / "confusion_layer2.png",
        )
        files["confusion_layer2"] = "confusion_layer2.png"
    bumper = [
        (f"ours, {p}", s["bumper"]["confusion_percent"])
        for p, s in plants.items()
        if "bumper" in s and "confusion_percent" in s["bumper"]
    ]
    if bumper:
        _heatmaps(plt, bumper, BUMPER_ROWS, BUMPER_COLUMNS, "Virtual bumper: first probe", out / "confusion_bumper.png")
        files["confusion_bumper"] = "confusion_bumper.png"
    return files
