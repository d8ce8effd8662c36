"""The unit of work: one seeded run of one campaign, as a JSON-able record.

A task is ``(campaign, plant, variant, index)``; :func:`run_chunk` runs a list of them for one
:class:`~coopfdi_env.runner.config.ReproduceConfig` (sent as its dict) and returns their records.
Everything a run draws comes from ``numpy.random.default_rng([seed, campaign code, index])``,
so a record depends on the config and the task alone, never on the worker, the backend or the
order. The same index gives the same scenario on both plants (paired comparison).

Campaign codes and draws:

* ``layer1`` (code 1): the mode uniformly among M0..M7, then the run's seed; the rollout
  (:func:`coopfdi_env.runner.layer1.layer1_rollout`) draws the onset from that seed.
* ``layer2`` (code 2; variant = the sample count): the mode uniformly among none and the 4
  sensor faults, then the run's seed (:func:`coopfdi_env.runner.layer2.layer2_run` draws the robot,
  the magnitude and the meetings from it). The two sample counts share the seeds.
* ``bumper`` (code 3, pymunk only): a collision with probability ``bumper_collision_fraction``,
  else one of ``bumper_faults`` uniformly, then the seed (:func:`coopfdi_env.runner.layer1.bumper_run`).
* ``layer2_closed`` (code 5, pymunk): the mode as for ``layer2``, then the seed
  (:func:`coopfdi_env.runner.layer2.layer2_closed_run`: robots that drive to meet).
* ``pairwise`` (code 4; variant = the sample count, one task): ``pairwise_draws`` synthetic
  healthy pairwise tests of each sensor (:func:`pairwise_false_alarms`).
* ``sweep`` (code 6; variant = the noise scale): ``coopfdi sweep``'s rollouts
  (:func:`coopfdi_env.runner.layer1.sweep_record`).

Beside the campaigns, :func:`draw_unseen_scenario` (stream code :data:`UNSEEN_CODE`, 7, no
campaign) draws a layer-1 run's faults beyond the paper from a ``FaultDistribution`` (the dataset's
unseen split, docs/dataset.md); the layer-1 campaign calls it instead of the paper's draw when the
config's ``faults`` is ``"unseen"`` (``coopfdi reproduce --faults unseen``, :func:`layer1_draw`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from coopfdi_env.sim.config import RobotParams
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, SENSOR_FAULTS, FaultDistribution, FaultSpec, sample_faults

__all__ = [
    "CODES",
    "LAYER1_MODES",
    "LAYER2_MODES",
    "Task",
    "task_key",
    "draw_scenario",
    "UNSEEN_CODE",
    "draw_unseen_scenario",
    "layer1_draw",
    "layer1_fault_fields",
    "detector_specs",
    "learned_bundle",
    "run_task",
    "run_chunk",
    "pairwise_false_alarms",
    "pairwise_setup",
]

CODES = {"layer1": 1, "layer2": 2, "bumper": 3, "pairwise": 4, "layer2_closed": 5, "sweep": 6}
UNSEEN_CODE = 7  # draw_unseen_scenario's stream (taken: a new campaign needs another code)
LAYER1_MODES: tuple[str | None, ...] = (None, *ACTUATOR_FAULTS)  # M0..M7
LAYER2_MODES: tuple[str | None, ...] = (None, *SENSOR_FAULTS)

Task = tuple[str, str, str, int]  # (campaign, plant, variant, index)


def task_key(task: Sequence) -> str:
    campaign, plant, variant, index = task
    return f"{campaign}/{plant}/{variant or '-'}/{index}"


def draw_scenario(config: dict, campaign: str, index: int) -> tuple[str | None, int]:
    """(true mode or fault, run seed) of run ``index`` of ``campaign``."""
    rng = np.random.default_rng([config["seed"], CODES[campaign], index])
    if campaign == "layer1":
        mode = LAYER1_MODES[int(rng.integers(len(LAYER1_MODES)))]
    elif campaign in ("layer2", "layer2_closed"):
        mode = LAYER2_MODES[int(rng.integers(len(LAYER2_MODES)))]
    elif campaign == "bumper":
        faults = config["bumper_faults"]
        mode = None if rng.random() < config["bumper_collision_fraction"] else faults[int(rng.integers(len(faults)))]
    else:
        mode = None
    return mode, int(rng.integers(2**31 - 1))


def draw_unseen_scenario(config: dict, index: int, dist: FaultDistribution) -> tuple[tuple[FaultSpec, ...], int]:
    """(robot 0's faults, run seed) of layer-1 run ``index`` beyond the paper: from
    ``default_rng([config["seed"], UNSEEN_CODE, index])``, one robot's faults by
    :func:`~coopfdi_env.sim.faults.sample_faults` (``dist``, which must draw actuator faults only:
    ``p_sensor`` 0 and ``second_faults`` among the actuator faults when ``p_second_fault`` > 0), each
    onset rounded to 0.1 s (as :func:`coopfdi_env.runner.layer1.layer1_scenario` rounds the
    campaign's) and the faults ordered by onset (stable: the first slot acts first), then the run's seed. The specs go to ``layer1_rollouts`` as the scenario's fault."""
    if not isinstance(dist, FaultDistribution):
        raise TypeError(f"dist: expected a FaultDistribution, got {type(dist).__name__}")
    second = dist.actuator_faults + dist.sensor_faults if dist.second_faults is None else dist.second_faults
    if dist.p_sensor > 0 or (dist.p_second_fault > 0 and any(f not in ACTUATOR_FAULTS for f in second)):
        raise ValueError(
            "dist: expected actuator faults only (p_sensor 0, and second_faults among the actuator faults when "
            f"p_second_fault > 0), got p_sensor {dist.p_sensor!r}, second faults {second!r}"
        )
    rng = np.random.default_rng([config["seed"], UNSEEN_CODE, index])
    specs = sample_faults(rng, 1, dist, RobotParams().sonar_range_m)
    specs = [dataclasses.replace(s, onset_s=float(np.round(s.onset_s, 1))) for s in specs]
    return tuple(sorted(specs, key=lambda s: s.onset_s)), int(rng.integers(2**31 - 1))


def layer1_draw(config: dict, index: int) -> tuple[int, str | None | tuple[FaultSpec, ...]]:
    """(run seed, fault) of layer-1 run ``index`` as ``layer1_rollouts`` takes a scenario: the paper's
    draw (:func:`draw_scenario`, the mode among M0..M7) when the config has no ``faults`` key or
    ``"paper"``; with ``faults`` ``"unseen"``, robot 0's fault specs by :func:`draw_unseen_scenario`
    with the dataset's :data:`~coopfdi_env.runner.dataset_schema.LAYER1_UNSEEN_FAULTS` (so run i of
    ``--seed S`` is episode i of a layer-1 unseen split of block seed S: the same function, the same
    stream). Any other ``faults`` is a ``ValueError``."""
    faults = config.get("faults", "paper")
    if faults == "unseen":
        from .dataset_schema import LAYER1_UNSEEN_FAULTS

        specs, seed = draw_unseen_scenario(config, index, LAYER1_UNSEEN_FAULTS)
        return seed, specs
    if faults != "paper":
        raise ValueError(f"faults: expected 'paper' or 'unseen', got {faults!r}")
    mode, seed = draw_scenario(config, "layer1", index)
    return seed, mode


def layer1_fault_fields(fault: str | None | tuple[FaultSpec, ...]) -> dict:
    """A layer-1 record's truth fields: ``{"fault": mode}`` for the paper's draw (the record of before
    ``--faults``); for a tuple of specs (``--faults unseen``), ``"fault"`` the first spec's fault (the
    earliest onset; None for a healthy run: the confusion row, as the dataset's ``fault`` column) and
    ``"faults"`` every spec as its reset option (:meth:`FaultSpec.option`; [] when healthy), which
    :func:`coopfdi_env.runner.metrics.layer1_summary` scores as ``coopfdi score`` does."""
    if not isinstance(fault, tuple):
        return {"fault": fault}
    return {"fault": fault[0].fault if fault else None, "faults": [s.option(("robot_0",)) for s in fault]}


# ---- per-process caches (a worker builds its detectors once) ------------------------------

_DETECTORS: dict[tuple, dict[str, Any]] = {}


def detector_specs(config: dict) -> tuple[str, ...]:
    """The layer-1 campaign's detectors of the config's dict, in order: ``detector``, ``compare``, then
    ``"learned"`` when the config names a model (``learned``; :attr:`ReproduceConfig.detectors`)."""
    from .learned_model import LEARNED_SPEC

    extra = [LEARNED_SPEC] if config.get("learned") is not None else []
    return tuple(dict.fromkeys([config["detector"], *config["compare"], *extra]))


_MODELS: dict[tuple[str, str], dict] = {}


def learned_bundle(config: dict) -> dict:
    """This process's copy of the config's learned model (read once per path and sha256); a
    ``ValueError`` if the file's bytes are no longer those the config recorded (``learned_sha256``)."""
    from .learned_model import load_model, model_sha256

    key = (config["learned"], config["learned_sha256"])
    bundle = _MODELS.get(key)
    if bundle is None:
        found = model_sha256(config["learned"])
        if found != config["learned_sha256"]:
            raise ValueError(
                f"learned: the model {config['learned']!r} changed since the run began: expected sha256 "
                f"{config['learned_sha256']}, got {found}"
            )
        bundle = _MODELS[key] = load_model(config["learned"])
    return bundle


def layer1_detectors(config: dict, plant: str) -> dict[str, Any]:
    """This process's detectors for the layer-1 campaign on ``plant`` (built once, keyed by spec and,
    with a learned model, by its path and sha256), one robot each."""
    from coopfdi_env.fdi.detectors import make_detector
    from coopfdi_env.fdi.models import BankParams

    from .layer1 import layer1_env
    from .learned_model import LEARNED_SPEC, learned_detector

    specs = detector_specs(config)
    bank = BankParams(**config["layer1_bank"])
    model = (config["learned"], config["learned_sha256"]) if LEARNED_SPEC in specs else None
    key = (plant, config["layer1_noise"], specs, bank, model)
    dets = _DETECTORS.get(key)
    if dets is None:
        sim = layer1_env(plant, config["layer1_noise"]).sim
        dets = {}
        for spec in specs:
            if spec == LEARNED_SPEC and model is not None:
                dets[spec] = learned_detector(
                    learned_bundle(config), robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise, n_robots=1
                )
                continue
            options = {"params": bank} if spec in ("bank", "bank_posterior") else {}
            dets[spec] = make_detector(spec, robot=sim.robot, dt_s=sim.dt_s, noise=sim.noise, n_robots=1, **options)
        _DETECTORS[key] = dets
    return dets


# ---- the runs ------------------------------------------------------------------------------


def _layer1(config: dict, plant: str, index: int) -> dict:
    from .layer1 import layer1_rollout

    seed, fault = layer1_draw(config, index)
    run = layer1_rollout(
        seed,
        fault,
        layer1_detectors(config, plant),
        plant=plant,
        noise=config["layer1_noise"],
        onset_range_s=tuple(config["layer1_onset_range_s"]),
        after_onset_s=config["layer1_after_onset_s"],
        healthy_s=config["layer1_healthy_s"],
    )
    return {
        "seed": seed,
        **layer1_fault_fields(fault),
        "onset_s": run.onset_s,
        "steps": run.steps,
        "planned_steps": run.planned_steps,
        "detectors": {name: o.as_dict() for name, o in run.outcomes.items()},
    }


def _layer2(config: dict, plant: str, sample_count: str, index: int) -> dict:
    from coopfdi_env.fdi.cooperative import CoopParams

    from .layer2 import layer2_run

    mode, seed = draw_scenario(config, "layer2", index)
    params = CoopParams(**{**config["layer2_params"], "sample_count": sample_count})
    rec = layer2_run(
        seed,
        mode,
        plant=plant,
        noise=config["layer2_noise"],
        sample_count=sample_count,
        rounds=config["layer2_rounds"],
        params=params,
    )
    out = rec.as_dict()
    out["reports"] = [dict(r) for r in out["reports"]]
    return out


def _layer2_closed(config: dict, plant: str, index: int) -> dict:
    from coopfdi_env.fdi.cooperative import CoopParams

    from .layer2 import layer2_closed_run

    mode, seed = draw_scenario(config, "layer2_closed", index)
    rec = layer2_closed_run(
        seed,
        mode,
        plant=plant,
        noise=config["layer2_noise"],
        rounds=config["closed_rounds"],
        max_s=config["closed_max_s"],
        params=CoopParams(**config["closed_params"]),
    )
    out = rec.as_dict()
    out["reports"] = [dict(r) for r in out["reports"]]
    out["approach_to_test_s"] = list(out["approach_to_test_s"])
    return out


def _bumper(config: dict, index: int) -> dict:
    from coopfdi_env.fdi.models import BankParams

    from .layer1 import bumper_run

    mode, seed = draw_scenario(config, "bumper", index)
    rec = bumper_run(seed, mode, max_steps=config["bumper_max_steps"], params=BankParams(**config["layer1_bank"]))
    return rec.as_dict()


def pairwise_setup(config: dict, sample_count: str):
    """The diagnoser the layer-2 campaign uses with ``sample_count`` (its n, thresholds, predicted rates)."""
    from coopfdi_env.fdi.cooperative import CooperativeDiagnoser, CoopParams
    from coopfdi_env.sim.config import RobotParams, noise_preset

    params = CoopParams(**{**config["layer2_params"], "sample_count": sample_count})
    noise = noise_preset(config["layer2_noise"], RobotParams())
    return CooperativeDiagnoser(3, noise, params), noise


def pairwise_false_alarms(
    config: dict, sample_count: str, draws: int, rng: np.random.Generator, block: int = 200_000
) -> dict:
    """``draws`` synthetic pairwise tests of two healthy robots, per sensor: measured vs predicted.

    Each test is built as the diagnoser builds it: each robot takes n readings (n from eqs.
    14-16 for ``sample_count``) of its sonar (the gap plus its noise) and of its compass and its
    camera bearing to the peer (plus their noise), averages them (``sonar_mean_m``,
    ``angle_mean_deg``), and the pair fails when the difference (``sonar_difference``,
    ``compass_difference``) exceeds the threshold (``pair_test``). The prediction is
    ``false_alarm_rate`` (sigma_d of eq. 14 and the test's n).
    """
    from coopfdi_env.fdi.pairwise import angle_mean_deg, compass_difference, pair_test, sonar_difference, sonar_mean_m

    diag, noise = pairwise_setup(config, sample_count)
    out = {}
    for sensor in ("sonar", "compass"):
        n = diag.n_sonar if sensor == "sonar" else diag.n_compass
        threshold = diag.threshold_sonar_m if sensor == "sonar" else diag.threshold_compass_deg
        predicted = diag.false_alarm_sonar if sensor == "sonar" else diag.false_alarm_compass
        failures, done = 0, 0
        while done < draws:
            m = min(block, draws - done)
            if sensor == "sonar":
                gap = rng.uniform(0.3, 1.2, size=(m, 1))
                a = sonar_mean_m(gap + noise.sonar_m * rng.standard_normal((m, n)))
                b = sonar_mean_m(gap + noise.sonar_m * rng.standard_normal((m, n)))
                d = sonar_difference(a, b)
            else:
                heading = rng.uniform(0.0, 360.0, size=(m, 1))
                bi, bj = rng.uniform(-1.0, 1.0, size=(m, 1)), rng.uniform(-1.0, 1.0, size=(m, 1))
                # i sees j at bearing bi, j sees i at bj: direction i->j = h_i + bi = h_j + bj - 180
                hj = heading + 180.0 + bi - bj
                h_i = angle_mean_deg((heading + noise.compass_deg * rng.standard_normal((m, n))) % 360.0)
                h_j = angle_mean_deg((hj + noise.compass_deg * rng.standard_normal((m, n))) % 360.0)
                b_i = np.mean(bi + noise.camera_bearing_deg * rng.standard_normal((m, n)), axis=1)
                b_j = np.mean(bj + noise.camera_bearing_deg * rng.standard_normal((m, n)), axis=1)
                d = compass_difference(h_i, b_i, h_j, b_j)
            failures += int(np.count_nonzero(~pair_test(d, threshold)))
            done += m
        rate = failures / draws
        out[sensor] = {
            "n": int(n),
            "threshold": float(threshold),
            "draws": int(draws),
            "failures": failures,
            "measured_rate": rate,
            "predicted_rate": float(predicted),
            "measured_rate_ci95": list(_poisson_ci(failures, draws)),
        }
    return out


def _poisson_ci(k: int, n: int) -> tuple[float, float]:
    """An approximate 95 % interval for a rate k / n (Wilson score)."""
    z = 1.959964
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _pairwise(config: dict, sample_count: str) -> dict:
    rng = np.random.default_rng([config["seed"], CODES["pairwise"], 0 if sample_count == "eq14" else 1])
    return {"sensors": pairwise_false_alarms(config, sample_count, config["pairwise_draws"], rng)}


def _sweep(config: dict, plant: str, scale: float, index: int) -> dict:
    from .layer1 import sweep_record

    rng = np.random.default_rng([config["seed"], CODES["sweep"], index])
    modes = (None, *ACTUATOR_FAULTS)
    mode = modes[int(rng.integers(len(modes)))]
    seed = int(rng.integers(2**31 - 1))
    return sweep_record(config, plant, scale, mode, seed)


def run_task(config: dict, task: Sequence) -> dict:
    """One task's record: ``{"key", "campaign", "plant", "variant", "index", ...the run's fields}``."""
    campaign, plant, variant, index = task
    if campaign == "layer1":
        body = _layer1(config, plant, index)
    elif campaign == "layer2":
        body = _layer2(config, plant, variant, index)
    elif campaign == "bumper":
        body = _bumper(config, index)
    elif campaign == "layer2_closed":
        body = _layer2_closed(config, plant, index)
    elif campaign == "pairwise":
        body = _pairwise(config, variant)
    elif campaign == "sweep":
        body = _sweep(config, plant, float(variant), index)
    else:
        raise ValueError(f"campaign: expected one of {', '.join(CODES)}, got {campaign!r}")
    return {"key": task_key(task), "campaign": campaign, "plant": plant, "variant": variant, "index": index, **body}


def run_chunk(config: dict, tasks: Sequence[Sequence]) -> list[dict]:
    """The records of ``tasks``, in order (what a worker process or a Ray task runs)."""
    return [run_task(config, t) for t in tasks]
