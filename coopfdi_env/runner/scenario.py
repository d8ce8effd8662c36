"""``coopfdi reproduce --scenario FILE.yml``: runs of one scenario file with both FDI layers (docs/faults.md).

Instead of the paper's campaigns (whose tables need faults drawn from the paper's modes), each run
is the three-robot team of the scalar env with ``CooperativeFDI(ContinuousFDI(...))``, as the
batched env gives it (``layers="both"``, exact seed mode, so run k is the scalar env reset with
seed ``seed + k``), the file's ``faults`` and ``poses`` as reset options, driven by the scripted
meeting policy (``MeetingPolicy``) for the file's ``duration_s``. The seed varies what the file
leaves open: the pillars, the robots it does not place, the sensor noise, the policy's draws.

Outputs in ``out``: ``scenario.json`` (the file's content, and per run and robot what layer 1 and
layer 2 concluded and when) and ``scenario.md`` (per robot, how often each verdict was reached).
No score is computed: a verdict's rightness for a fault outside the paper's set is the reader's
(or a scorer's) to judge.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from coopfdi_env.control.meeting import MeetingPolicy
from coopfdi_env.fdi.cooperative import STATUSES
from coopfdi_env.sim.scenario import load_scenario
from coopfdi_env.wrappers.batched import batched_env, team_info

__all__ = ["SCENARIO_SCHEMA", "run_scenario"]

SCENARIO_SCHEMA = "coopfdi.scenario/1"
SCENARIO_RUNS, QUICK_SCENARIO_RUNS = 20, 4  # reproduce --scenario's default --runs, and with --quick
_FAULTY = STATUSES.index("faulty")


def run_scenario(
    path,
    runs: int,
    plants: Sequence[str] = ("pymunk",),
    seed: int = 0,
    out: Path | str | None = None,
    echo: Callable[[str], None] | None = None,
) -> dict:
    """``runs`` runs of the scenario file ``path`` on each plant (see the module docstring); writes
    ``scenario.json`` and ``scenario.md`` into ``out`` when given, and returns the JSON's content."""
    echo = echo or (lambda s: None)
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ValueError(f"runs: expected an int >= 1, got {runs!r}")
    sc = load_scenario(path)
    steps = int(round(sc["duration_s"] / 0.1))
    options = {k: sc[k] for k in ("faults", "poses") if k in sc}
    records = []
    for plant in plants:
        echo(f"scenario {path}: {runs} runs of {sc['duration_s']} s on {plant}")
        records += _runs(plant, runs, seed, steps, options)
    result = {
        "schema": SCENARIO_SCHEMA,
        "scenario": {"path": str(path), **sc},
        "seed": seed,
        "runs_per_plant": runs,
        "plants": list(plants),
        "runs": records,
        "summary": _summary(records),
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "scenario.json").write_text(json.dumps(result, indent=1) + "\n")
        (out / "scenario.md").write_text(report(result))
    return result


def _runs(plant: str, runs: int, seed: int, steps: int, options: dict) -> list[dict]:
    env = batched_env(runs, plant=plant, layers="both", seed_mode="exact", max_cycles=steps + 1)
    obs, infos = env.reset(seed=seed, options=options)
    agents = tuple(f"robot_{i}" for i in range(obs.shape[1]))
    policies = [MeetingPolicy(len(agents), seed=seed + k) for k in range(runs)]
    first: list[dict] = [{} for _ in range(runs)]  # (agent, what) -> first time, s
    for step in range(1, steps + 1):
        acts = [policies[k]({a: obs[k, i] for i, a in enumerate(agents)}) for k in range(runs)]
        actions = np.array([[act[a] for a in agents] for act in acts], dtype=np.float64)
        obs, _, _, _, infos = env.step(actions)
        t = round(step * 0.1, 6)
        for k in range(runs):
            for i, a in enumerate(agents):
                if infos["detected"][k, i]:
                    first[k].setdefault((a, "detected"), t)
                if infos["isolated"][k, i]:
                    first[k].setdefault((a, "isolated"), t)
                for s, sensor in enumerate(("sonar", "compass")):
                    if infos["status"][k, i, s] == _FAULTY:
                        first[k].setdefault((a, f"{sensor}_faulty"), t)
    out = []
    for k in range(runs):
        team = team_info(infos, k, agents)
        robots = {}
        for a in agents:
            l1, l2 = team[a]["fdi"]["continuous"], team[a]["fdi"]["cooperative"]
            robots[a] = {
                "truth": team[a]["truth"],
                "layer1": {
                    "isolated": l1["isolated"],
                    "first_detected_s": first[k].get((a, "detected")),
                    "first_isolated_s": first[k].get((a, "isolated")),
                },
                "layer2": {
                    sensor: {**l2[sensor], "first_faulty_s": first[k].get((a, f"{sensor}_faulty"))}
                    for sensor in ("sonar", "compass")
                },
            }
        out.append({"plant": plant, "seed": seed + k, "robots": robots})
    return out


def _summary(records: list[dict]) -> dict:
    by: dict = {}
    for rec in records:
        for a, r in rec["robots"].items():
            row = by.setdefault(rec["plant"], {}).setdefault(a, {"runs": 0, "layer1_isolated": Counter()})
            row["runs"] += 1
            row["layer1_isolated"][str(r["layer1"]["isolated"])] += 1
            for sensor, rep in r["layer2"].items():
                row.setdefault(f"layer2_{sensor}", Counter())[f"{rep['status']}/{rep['kind']}"] += 1
    return {p: {a: {k: dict(v) if isinstance(v, Counter) else v for k, v in row.items()} for a, row in rows.items()} for p, rows in by.items()}  # fmt: skip


def report(result: dict) -> str:
    """``scenario.md``: per plant and robot, the scheduled faults and how often each final verdict came."""
    sc = result["scenario"]
    lines = [f"# Scenario {sc['path']}", ""]
    if sc.get("description"):
        lines += [sc["description"], ""]
    lines += [
        f"{result['runs_per_plant']} runs of {sc['duration_s']} s per plant, seeds {result['seed']}.."
        f"{result['seed'] + result['runs_per_plant'] - 1}; both FDI layers, the scripted meeting policy. "
        "Counts of the final verdicts (layer 2: status/kind); no score.",
        "",
    ]
    faults = {}
    for f in sc.get("faults", []):
        extra = "".join(f", {k} {f[k]}" for k in ("magnitude", "ramp_s", "on_s", "off_s") if f.get(k) is not None)
        faults.setdefault(f["agent"], []).append(
            f"{f['fault']} ({f.get('profile', 'abrupt')} from {f['onset_s']} s{extra})"
        )
    for plant, rows in result["summary"].items():
        lines += [
            f"## {plant}",
            "",
            "| robot | faults | layer 1 isolated | layer 2 sonar | layer 2 compass |",
            "|---|---|---|---|---|",
        ]
        for a, row in rows.items():
            cells = [
                ", ".join(f"{k}: {v}" for k, v in sorted(row[c].items()))
                for c in ("layer1_isolated", "layer2_sonar", "layer2_compass")
            ]
            told = "; ".join(faults.get(a, [])) or ("healthy" if "faults" in sc else "drawn per run")
            lines.append(f"| {a} | {told} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)
