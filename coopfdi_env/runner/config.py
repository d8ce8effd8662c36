"""What a ``coopfdi reproduce`` run computes (:class:`ReproduceConfig`) and how it runs (:class:`Execution`).

Everything that can change a result is in :class:`ReproduceConfig` and goes into
``results.json["config"]``; how the work is spread (workers, backend, output folder) is in
:class:`Execution` and goes into ``results.json["execution"]`` with the wall time, the only part
of ``results.json`` that differs between equivalent runs.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field

from coopfdi_env._checks import integer
from coopfdi_env.fdi.cooperative import CoopParams
from coopfdi_env.fdi.detectors import resolve_detector
from coopfdi_env.fdi.models import BankParams

__all__ = [
    "PLANTS",
    "CAMPAIGNS",
    "BACKENDS",
    "SAMPLE_COUNTS",
    "BUMPER_FAULTS",
    "FAULT_SETS",
    "ReproduceConfig",
    "Execution",
    "QUICK_RUNS",
    "QUICK_PAIRWISE_DRAWS",
    "QUICK_CLOSED_RUNS",
    "CLOSED_RUNS",
]

PLANTS = ("pymunk", "kinematic")
CAMPAIGNS = ("layer1", "layer2", "bumper", "layer2_closed")
BACKENDS = ("local", "ray", "batched")
SAMPLE_COUNTS = ("eq14", "paper")
BUMPER_FAULTS = ("right_wheel_stuck", "left_wheel_stuck", "both_wheels_stuck")
FAULT_SETS = ("paper", "unseen")  # the layer-1 campaign's faults (ReproduceConfig.faults)
QUICK_RUNS = 24
QUICK_PAIRWISE_DRAWS = 20_000
QUICK_CLOSED_RUNS = 6
CLOSED_RUNS = 400  # the closed-loop campaign's default (--closed-runs N; what 1,000 cost: docs/layer2_closed_loop.md)


def _choices(name: str, values: object, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if isinstance(values, str) or not isinstance(values, (tuple, list)) or not values:
        raise TypeError(f"{name}: expected a non-empty tuple of {', '.join(allowed)}, got {values!r}")
    bad = [v for v in values if v not in allowed]
    if bad:
        raise ValueError(f"{name}: expected some of {', '.join(allowed)}, got {', '.join(map(repr, bad))}")
    return tuple(dict.fromkeys(values))


@dataclass(frozen=True)
class ReproduceConfig:
    """The campaigns of ``coopfdi reproduce`` (every field is recorded in ``results.json``)."""

    runs: int = 1000
    """Runs per campaign and plant (layer 2: per sample count too)."""
    plants: tuple[str, ...] = PLANTS
    """Plants to run: ``"pymunk"`` and/or ``"kinematic"``."""
    seed: int = 0
    """Base seed: run k of a campaign is seeded from (seed, campaign, k) alone."""
    campaigns: tuple[str, ...] = CAMPAIGNS
    """Campaigns to run (``layer1``, ``layer2``, ``bumper``, ``layer2_closed``)."""
    detector: str = "bank"
    """The layer-1 detector of the main tables: ``"bank"``, ``"cusum"`` or ``"module:Class"``."""
    compare: tuple[str, ...] = ("bank", "cusum")
    """More layer-1 detectors run on the same rollouts, for the comparison table. Add
    ``"bank_posterior"`` for eq. 10's posterior residual beside the default innovation (its cost:
    docs/layer1.md)."""
    pairwise_draws: int = 1_000_000
    """Synthetic healthy pairwise tests per sensor and sample count (measured vs predicted rate)."""
    figures: bool = True
    """Write the PNG figures (and run the few seeded traces they need)."""
    # layer 1 (paper section 3.3)
    layer1_noise: str = "paper_layer1"
    layer1_onset_range_s: tuple[float, float] = (1.0, 6.0)
    layer1_after_onset_s: float = 6.0
    layer1_healthy_s: float = 30.0
    layer1_bank: BankParams = field(default_factory=BankParams)
    faults: str = "paper"
    """The layer-1 campaign's faults. ``"paper"`` (the default): the mode uniformly among M0..M7 at an
    abrupt onset (the paper's campaign); ``as_dict``/``fingerprint`` then hold no ``faults`` key, so the
    default config, records and ``runs.jsonl`` header are those of before the option. ``"unseen"``: run
    k's faults are drawn as the dataset's layer-1 unseen split draws them
    (:func:`coopfdi_env.runner.tasks.draw_unseen_scenario` with ``LAYER1_UNSEEN_FAULTS``: healthy,
    abrupt, incipient or intermittent, milder slips, a second fault), each record adding ``faults``
    (the specs) and scored as ``coopfdi score`` scores that split; it runs the layer-1 campaign only
    (``campaigns`` must be ``("layer1",)``, a ``ValueError`` otherwise)."""
    # layer 2 (section 4.2)
    layer2_noise: str = "paper_layer2"
    layer2_sample_counts: tuple[str, ...] = SAMPLE_COUNTS
    layer2_rounds: int = 3
    layer2_params: CoopParams = field(default_factory=CoopParams)
    layer2_every_plant: bool = False
    """False: run layer 2 on one plant (pymunk if asked for) and report it for every plant. The
    robots stand still in their meeting poses while they measure, so the plant never enters a
    layer-2 reading: the records are identical on both plants (tests/runner/test_runner.py pins it).
    True: run it on every plant anyway."""
    # layer 2 in closed loop (this project's: robots that drive to meet among the pillars)
    closed_runs: int = CLOSED_RUNS
    """Runs of the closed-loop layer-2 campaign (pymunk, the default arena)."""
    closed_rounds: int = 2
    """A closed-loop run ends when every pair has met this many times ..."""
    closed_max_s: float = 90.0
    """... or after this long, s."""
    closed_params: CoopParams = field(default_factory=lambda: CoopParams(meeting="close"))
    """The diagnoser of the closed loop: the close-range meeting by default."""
    # virtual bumper (section 3.4)
    bumper_collision_fraction: float = 0.5
    bumper_faults: tuple[str, ...] = BUMPER_FAULTS
    bumper_max_steps: int = 80
    # a trained layer-1 detector beside the others (docs/learned_detector.md)
    learned: str | None = None
    """The path of a ``coopfdi learned train`` model: the layer-1 campaign runs it beside
    ``detector`` and ``compare`` as the detector ``"learned"`` (its records and the comparison table).
    None (the default): no learned detector, and ``as_dict``/``fingerprint`` hold no ``learned`` key,
    so the default config, records and ``runs.jsonl`` header are those of before the option. When set,
    the file must be a layer-1 model (read here, a ``ValueError`` if not) and ``as_dict`` records the
    path and the sha256 of its bytes (``learned_sha256``); a worker refuses a file whose bytes changed."""
    learned_sha256: str | None = field(default=None, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "runs", integer(self.runs, "runs", 1))
        object.__setattr__(self, "seed", integer(self.seed, "seed", 0))
        object.__setattr__(self, "pairwise_draws", integer(self.pairwise_draws, "pairwise_draws", 1))
        object.__setattr__(self, "plants", _choices("plants", self.plants, PLANTS))
        object.__setattr__(self, "campaigns", _choices("campaigns", self.campaigns, CAMPAIGNS))
        object.__setattr__(
            self, "layer2_sample_counts", _choices("layer2_sample_counts", self.layer2_sample_counts, SAMPLE_COUNTS)
        )
        object.__setattr__(self, "layer2_rounds", integer(self.layer2_rounds, "layer2_rounds", 1))
        object.__setattr__(self, "closed_runs", integer(self.closed_runs, "closed_runs", 1))
        object.__setattr__(self, "closed_rounds", integer(self.closed_rounds, "closed_rounds", 1))
        if not isinstance(self.closed_params, CoopParams):
            raise TypeError(f"closed_params: expected a CoopParams, got {self.closed_params!r}")
        if (
            isinstance(self.closed_max_s, bool)
            or not isinstance(self.closed_max_s, (int, float))
            or not (self.closed_max_s >= 1.0)
        ):
            raise ValueError(f"closed_max_s: expected a duration >= 1 s, got {self.closed_max_s!r}")
        object.__setattr__(self, "bumper_max_steps", integer(self.bumper_max_steps, "bumper_max_steps", 1))
        resolve_detector(self.detector)  # a clear ValueError for an unknown detector
        if isinstance(self.compare, str) or not isinstance(self.compare, (tuple, list)):
            raise TypeError(f"compare: expected a tuple of detector specs, got {self.compare!r}")
        for spec in self.compare:
            resolve_detector(spec)
        object.__setattr__(self, "compare", tuple(self.compare))
        if not isinstance(self.layer2_every_plant, bool):
            raise TypeError(f"layer2_every_plant: expected a bool, got {self.layer2_every_plant!r}")
        if not isinstance(self.figures, bool):
            raise TypeError(f"figures: expected a bool, got {self.figures!r}")
        if not isinstance(self.layer1_bank, BankParams):
            raise TypeError(f"layer1_bank: expected a BankParams, got {self.layer1_bank!r}")
        if not isinstance(self.layer2_params, CoopParams):
            raise TypeError(f"layer2_params: expected a CoopParams, got {self.layer2_params!r}")
        if not 0.0 <= self.bumper_collision_fraction <= 1.0:
            raise ValueError(
                f"bumper_collision_fraction: expected a value in [0, 1], got {self.bumper_collision_fraction!r}"
            )
        bad = [f for f in self.bumper_faults if f not in ("right_wheel_slip", "left_wheel_slip") + BUMPER_FAULTS]
        if bad or not self.bumper_faults:
            raise ValueError(f"bumper_faults: expected slip or stuck faults, got {self.bumper_faults!r}")
        if self.faults not in FAULT_SETS:
            raise ValueError(f"faults: expected one of {', '.join(FAULT_SETS)}, got {self.faults!r}")
        if self.faults != "paper" and self.campaigns != ("layer1",):
            raise ValueError(
                f"faults: {self.faults!r} runs the layer-1 campaign only; expected campaigns ('layer1',), "
                f"got {self.campaigns!r}"
            )
        if self.learned is not None:
            from .learned_model import load_model, model_sha256

            if not isinstance(self.learned, (str, os.PathLike)):
                raise TypeError(f"learned: expected the path of a model file or None, got {self.learned!r}")
            bundle = load_model(self.learned)
            if bundle["settings"].get("setting") != "layer1":
                raise ValueError(
                    f"learned: expected a model of the 'layer1' setting, got {bundle['settings'].get('setting')!r} "
                    f"({os.fspath(self.learned)!r})"
                )
            object.__setattr__(self, "learned", os.fspath(self.learned))
            object.__setattr__(self, "learned_sha256", model_sha256(self.learned))
        lo, hi = self.layer1_onset_range_s
        if not 0.0 <= lo <= hi:
            raise ValueError(f"layer1_onset_range_s: expected 0 <= low <= high, got {self.layer1_onset_range_s!r}")

    @property
    def layer2_plants(self) -> tuple[str, ...]:
        """The plants layer 2 actually runs on (see ``layer2_every_plant``)."""
        if self.layer2_every_plant:
            return self.plants
        return ("pymunk",) if "pymunk" in self.plants else self.plants[:1]

    @property
    def detectors(self) -> tuple[str, ...]:
        """Every layer-1 detector run: the main one first, then the comparison ones, then ``"learned"``
        with a model (:func:`coopfdi_env.runner.tasks.detector_specs`, the same on the config's dict)."""
        from .learned_model import LEARNED_SPEC

        extra = (LEARNED_SPEC,) if self.learned is not None else ()
        return tuple(dict.fromkeys((self.detector, *self.compare, *extra)))

    def as_dict(self) -> dict:
        """Plain JSON-able values (tuples become lists); without a learned model, no ``learned`` or
        ``learned_sha256`` key, and with the paper's faults no ``faults`` key (the dict of before the
        options)."""
        d = _plain(dataclasses.asdict(self))
        if self.faults == "paper":
            d.pop("faults")
        if self.learned is None:
            d.pop("learned")
            d.pop("learned_sha256")
        return d

    def fingerprint(self) -> dict:
        """What the per-run records depend on: everything but ``runs`` and ``figures``.

        ``--resume`` continues a ``runs.jsonl`` only if its fingerprint is this one.
        """
        d = self.as_dict()
        d.pop("runs")
        d.pop("figures")
        return d


def _plain(obj):
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


@dataclass(frozen=True)
class Execution:
    """How the runs are executed; none of it changes a result."""

    workers: int = field(default_factory=lambda: os.cpu_count() or 1)
    """Processes (local) or concurrent tasks (ray). 1: everything in this process."""
    backend: str = "local"
    """``"local"``: a process pool; ``"ray"``: Ray tasks (``pip install coopfdi-env[distributed]``);
    ``"batched"``: the layer-1 runs of the kinematic plant on the batched env, the rest in the pool
    (:mod:`coopfdi_env.runner.batched`)."""
    ray_address: str | None = None
    """An existing Ray cluster (``ray.init(address=...)``); None starts a local Ray."""
    resume: bool = False
    """Continue ``runs.jsonl`` in the output folder: skip the runs it already holds."""
    progress: bool = True
    """tqdm progress bars on stderr (only when stderr is a terminal)."""
    max_new_runs: int | None = None
    """Stop after this many new runs (to simulate an interruption in tests); None: no limit."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "workers", integer(self.workers, "workers", 1))
        if self.backend not in BACKENDS:
            raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {self.backend!r}")
        if self.ray_address is not None and not isinstance(self.ray_address, str):
            raise TypeError(f"ray_address: expected a str or None, got {self.ray_address!r}")
        if self.max_new_runs is not None:
            object.__setattr__(self, "max_new_runs", integer(self.max_new_runs, "max_new_runs", 0))
