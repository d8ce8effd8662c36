"""``coopfdi dataset``: per-step logs of every robot, for data-driven FDI (docs/dataset.md); the definitions
(splits, columns, schema) are in :mod:`coopfdi_env.runner.dataset_schema`.

Two settings, each a frozen table of seed blocks (:data:`SPLITS`) at :data:`DATASET_VERSION`:

* ``layer1``: one robot alone, the layer-1 campaign of ``coopfdi reproduce`` (pymunk plant):
  episode i of a split whose block seed is S is run i of ``coopfdi reproduce --seed S`` (its
  mode uniform among M0..M7 and its seed from :func:`coopfdi_env.runner.tasks.draw_scenario`, the
  onset from :func:`coopfdi_env.runner.layer1.layer1_scenario`), run by the campaign's own loop
  (:func:`coopfdi_env.runner.layer1.layer1_rollouts`, exact seed mode, to the planned end) with the
  paper's bank watching it.
* ``team``: three robots with both FDI layers on the batched env (:func:`team_rollouts`): faults
  drawn per robot from :data:`TEAM_FAULTS` (onsets on the 0.1 s grid), the robots driven by the
  scripted :class:`~coopfdi_env.control.meeting.MeetingPolicy` (the closed-loop layer-2
  campaign's behaviour), episode i's seed ``S + i``.

The unseen split holds faults beyond the paper (docs/faults.md: incipient and intermittent
profiles, two faults per robot, milder magnitudes): the team setting draws them from
:data:`UNSEEN_FAULTS`, the layer-1 setting its robot's actuator faults from
:data:`LAYER1_UNSEEN_FAULTS` (:func:`coopfdi_env.runner.tasks.draw_unseen_scenario`), run by the
same loops; its files carry more truth columns (:func:`_columns`).

With a scenario file (``write_split(..., scenario=path)``, ``coopfdi dataset --scenario``;
:func:`dataset_scenario`), every episode has the file's faults, poses and length, given to the same
loops, and the split's seeds; its file is ``{setting}-{split}-{stem}.parquet``, with the extended truth.

:func:`write_split` writes one Parquet file per setting and split (one row group per chunk of
:data:`CHUNK_EPISODES` episodes, rows ordered by episode, step, robot), ``card.json`` and
``card.md``; the bytes depend on the version, the setting, the split and the episode count only
(not on the workers).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from coopfdi_env._checks import integer
from coopfdi_env.control.meeting import MeetingParams, MeetingPolicy
from coopfdi_env.fdi.cooperative import SENSORS, STATUSES, CoopParams
from coopfdi_env.fdi.detectors import make_detector
from coopfdi_env.fdi.models import BankParams
from coopfdi_env.sim.config import RobotParams, noise_preset
from coopfdi_env.sim.faults import ACTUATOR_FAULTS, FAULTS, PROFILES, FaultDistribution, parse_faults, sample_faults
from coopfdi_env.wrappers.batched import batched_env

from .config import ReproduceConfig
from .dataset_schema import (
    CHUNK_EPISODES,
    COMPRESSION,
    DATASET_VERSION,
    DT_S,
    LAYER1_PLANT,
    LAYER1_UNSEEN_FAULTS,
    SETTINGS,
    SPLITS,
    TEAM_FAULT_KEY,
    TEAM_FAULTS,
    TEAM_NOISE,
    TEAM_PLANT,
    TEAM_STEPS,
    UNSEEN_FAULTS,
    _check,
    _columns,
    _extended,
    _pyarrow,
    _Rows,
    _schema,
    _truth,
    dataset_path,
    dataset_scenario,
    split_faults,
)
from .execute import map_chunks
from .layer1 import layer1_env, layer1_rollouts
from .tasks import UNSEEN_CODE, draw_scenario, draw_unseen_scenario

__all__ = [
    "DATASET_VERSION",
    "SETTINGS",
    "SPLITS",
    "CHUNK_EPISODES",
    "LAYER1_PLANT",
    "TEAM_PLANT",
    "TEAM_NOISE",
    "TEAM_STEPS",
    "TEAM_FAULTS",
    "UNSEEN_FAULTS",
    "LAYER1_UNSEEN_FAULTS",
    "split_faults",
    "dataset_path",
    "dataset_scenario",
    "team_rollouts",
    "episode_columns",
    "write_split",
]

# --------------------------------------------------------------------------------------------
# The layer-1 setting: the layer-1 campaign's runs
# --------------------------------------------------------------------------------------------


def _layer1_config(block_seed: int) -> dict:
    return ReproduceConfig(seed=block_seed, plants=(LAYER1_PLANT,), campaigns=("layer1",), compare=()).as_dict()


def _layer1_chunk(payload: dict, episodes: Sequence[int]) -> dict[str, np.ndarray]:
    config = _layer1_config(payload["block_seed"])
    sc = payload.get("scenario")
    if sc is not None:  # (run i's seed of the block, the file's faults of robot 0), the drawn mode unused
        specs = tuple(parse_faults(sc["faults"], ("robot_0",), RobotParams().sonar_range_m, sc["duration_s"]))
        scenarios = [(draw_scenario(config, "layer1", i)[1], specs) for i in episodes]
    elif payload["split"] == "unseen":  # (seed, robot 0's fault specs)
        dist = split_faults("layer1", "unseen")
        scenarios = [tuple(reversed(draw_unseen_scenario(config, i, dist))) for i in episodes]
    else:  # (seed, mode): the campaign's runs
        scenarios = [tuple(reversed(draw_scenario(config, "layer1", i))) for i in episodes]
    E = len(scenarios)
    sim1 = layer1_env(LAYER1_PLANT, config["layer1_noise"]).sim
    bank = make_detector(
        "bank", robot=sim1.robot, dt_s=sim1.dt_s, noise=sim1.noise, n_robots=E,
        params=BankParams(**config["layer1_bank"]),
    )  # fmt: skip
    extended = _extended(payload["split"]) or sc is not None
    rows = _Rows("layer1", payload["split"], extended)
    ep = np.asarray(episodes, dtype=np.int32)
    code_of = {name: FAULTS.index(name) for name in ACTUATOR_FAULTS}

    def hook(k, live, env, decisions):
        idx = np.flatnonzero(live)
        m, sim, (dec,) = env.sim.last, env.sim, decisions
        t = round(k * DT_S, 6)
        iso = np.array([-1 if dec.isolated[e] is None else code_of[dec.isolated[e]] for e in idx], np.int8)
        p = np.asarray(dec.probabilities)[idx]
        rows.add(
            episode=ep[idx], robot=np.zeros(idx.size), step=np.full(idx.size, k), t=np.full(idx.size, t),
            cmd_right=sim.commands_rad_s[idx, 0, 0], cmd_left=sim.commands_rad_s[idx, 0, 1],
            enc_right=m.encoders_rad_s[idx, 0, 0], enc_left=m.encoders_rad_s[idx, 0, 1], rate=m.rate_rad_s[idx, 0],
            compass=m.compass_deg[idx, 0], sonar=m.sonar_m[idx, 0],
            **{k_: v[:, 0] for k_, v in _truth(sim, idx, t, sim.faults.levels(sim.time_s) if extended else None).items()},
            **{f"l1_p{h}": p[:, h] for h in range(8)},
            l1_detected=np.asarray(dec.detected, bool)[idx], l1_isolated=iso,
        )  # fmt: skip

    with _poses_error(sc, episodes):
        layer1_rollouts(
            scenarios, [("bank", bank, True)], plant=LAYER1_PLANT, noise=config["layer1_noise"],
            onset_range_s=tuple(config["layer1_onset_range_s"]), after_onset_s=config["layer1_after_onset_s"],
            healthy_s=config["layer1_healthy_s"], stop_early=False, step_hook=hook,
            steps=None if sc is None else int(round(sc["duration_s"] / DT_S)),
            poses=None if sc is None else sc.get("poses"),
        )  # fmt: skip
    return rows.arrays()


@contextlib.contextmanager
def _poses_error(sc: dict | None, episodes: Sequence[int]):
    """A scenario's poses that overlap the pillars of an episode's layout (drawn from its seed): the
    env's ``ValueError``, naming the file and the chunk of episodes."""
    try:
        yield
    except ValueError as err:
        if sc is None or not sc.get("poses") or "options['poses']" not in str(err):
            raise
        raise ValueError(
            f"scenario {sc['name']}: its poses do not fit the arena of an episode among {episodes[0]}..{episodes[-1]} "
            f"(each episode's pillars come from its seed; remove the poses to let the env place the robots): {err}"
        ) from None


# --------------------------------------------------------------------------------------------
# The team setting: three robots, both layers, the meeting behaviour
# --------------------------------------------------------------------------------------------


def _team_faults(seed: int, dist: FaultDistribution, robot: RobotParams) -> list[dict]:
    """A team episode's reset ``faults`` option: :func:`~coopfdi_env.sim.faults.sample_faults` from
    ``default_rng([seed, TEAM_FAULT_KEY])``, each spec whole (:meth:`FaultSpec.option`: profile, its
    times, a robot's second fault) with its onset rounded to the 0.1 s grid (at least 0.1 s); a robot's
    faults ordered by onset (stable), so its first slot is the first to act."""
    rng = np.random.default_rng([seed, TEAM_FAULT_KEY])
    agents = [f"robot_{i}" for i in range(3)]
    specs = [
        dataclasses.replace(spec, onset_s=max(0.1, round(spec.onset_s, 1)))
        for spec in sample_faults(rng, 3, dist, robot.sonar_range_m)
    ]
    return [spec.option(agents) for spec in sorted(specs, key=lambda s: (s.robot, s.onset_s))]


def team_rollouts(
    seeds: Sequence[int], dist: FaultDistribution, *, steps: int = TEAM_STEPS, step_hook=None,
    faults: list[dict] | None = None, poses: dict | None = None,
) -> None:  # fmt: skip
    """Team episodes, one per seed, as the teams of one batched env with both layers (pymunk,
    :data:`TEAM_NOISE`, layer 2's close-range meeting, the probe off), ``steps`` steps each.

    Team k: reset with seed ``seeds[k]`` and the faults of :func:`_team_faults`; its robots driven
    by a :class:`~coopfdi_env.control.meeting.MeetingPolicy` seeded with ``seeds[k]`` and told when
    a meeting of theirs completed (the closed-loop layer-2 campaign's behaviour). After every step,
    ``step_hook(k, env, infos)`` (``k`` = 1, 2, ...). With ``faults`` (the reset option's entries, a
    scenario file's), every team gets those instead of the drawn ones (``dist`` unused), and with
    ``poses`` the reset option ``poses``. A pure function of its arguments."""
    E = len(seeds)
    robot = RobotParams()
    params = CoopParams(meeting="close")
    env = batched_env(
        E, plant=TEAM_PLANT, layers="both", noise=TEAM_NOISE, coop_params=params, meeting=params.meeting,
        max_cycles=steps, autoreset=False, robot=robot,
    )  # fmt: skip
    extra = {"poses": dict(poses)} if poses else {}
    options = [{"faults": _team_faults(s, dist, robot) if faults is None else list(faults), **extra} for s in seeds]
    obs, _ = env.reset(seed=list(seeds), options=options)
    met: set[tuple[int, int, int]] = set()
    behaviour = MeetingParams(body_radius_m=robot.body_radius_m)
    policies = [
        MeetingPolicy(3, params=behaviour, seed=int(s), done=lambda i, j, e=e: (e, i, j) in met or (e, j, i) in met)
        for e, s in enumerate(seeds)
    ]
    for p in policies:
        p.reset(None)
    actions = np.zeros((E, 3, 2), np.float32)
    for k in range(1, steps + 1):
        for e, pol in enumerate(policies):
            pol.observe_team(obs[e], commands=pol.commands)
            acts = [pol.act(i, obs[e, i]) for i in range(3)]
            pol.commands = acts
            actions[e] = acts
        obs, _, _, _, infos = env.step(actions)
        met = {tuple(m) for m in env.last_meetings}
        if step_hook is not None:
            step_hook(k, env, infos)


def _team_chunk(payload: dict, episodes: Sequence[int]) -> dict[str, np.ndarray]:
    dist = split_faults("team", payload["split"])
    seeds = [payload["block_seed"] + int(i) for i in episodes]
    E = len(seeds)
    sc = payload.get("scenario")
    extended = _extended(payload["split"]) or sc is not None
    rows = _Rows("team", payload["split"], extended)
    ep = np.repeat(np.asarray(episodes, dtype=np.int32), 3)
    robot = np.tile(np.arange(3), E)
    everyone = np.arange(E)

    def hook(k, env, infos):
        sim, m = env.sim, env.sim.last
        t = round(k * DT_S, 6)
        obs = sim.observations().reshape(E * 3, -1)
        iso = infos["isolated"].reshape(-1)
        peers = {}
        for j in range(2):
            peers[f"peer{j}_visible"] = obs[:, 5 + 3 * j] > 0.5
            peers[f"peer{j}_bearing"] = obs[:, 6 + 3 * j]
            peers[f"peer{j}_range"] = obs[:, 7 + 3 * j]
        layer2 = {}
        for s, sensor in enumerate(SENSORS):
            layer2[f"l2_{sensor}_status"] = infos["status"][:, :, s]
            layer2[f"l2_{sensor}_kind"] = infos["kind"][:, :, s]
            layer2[f"l2_{sensor}_magnitude"] = infos["sensor_magnitude"][:, :, s]
        p = infos["probabilities"].reshape(E * 3, 8)
        rows.add(
            episode=ep, robot=robot, step=np.full(E * 3, k), t=np.full(E * 3, t),
            cmd_right=sim.commands_rad_s[..., 0], cmd_left=sim.commands_rad_s[..., 1],
            enc_right=m.encoders_rad_s[..., 0], enc_left=m.encoders_rad_s[..., 1], rate=m.rate_rad_s,
            compass=m.compass_deg, sonar=m.sonar_m, **peers,
            **_truth(sim, everyone, t, infos["faults_level"] if extended else None),
            **{f"l1_p{h}": p[:, h] for h in range(8)},
            l1_detected=infos["detected"], l1_isolated=np.where(iso > 0, iso - 1, -1), **layer2,
        )  # fmt: skip

    if sc is None:
        team_rollouts(seeds, dist, step_hook=hook)
    else:
        steps = int(round(sc["duration_s"] / DT_S))
        with _poses_error(sc, episodes):
            team_rollouts(seeds, dist, steps=steps, step_hook=hook, faults=sc["faults"], poses=sc.get("poses"))
    return rows.arrays()


def episode_columns(setting: str, split: str, episodes: Sequence[int]) -> dict[str, np.ndarray]:
    """The columns (name -> array, in file order) of ``episodes`` (indices into ``split``) of ``setting``,
    rows ordered by episode, step, robot: what one chunk of :func:`write_split` holds."""
    split_faults(setting, split)  # the unseen split's clear error
    payload = {"setting": setting, "split": split, "block_seed": SPLITS[split][0]}
    return _chunk(payload, list(episodes))


def _chunk(payload: dict, episodes: Sequence[int]) -> dict[str, np.ndarray]:
    return (_layer1_chunk if payload["setting"] == "layer1" else _team_chunk)(payload, episodes)


# --------------------------------------------------------------------------------------------
# Writing a split
# --------------------------------------------------------------------------------------------


def write_split(
    setting: str, split: str, out: Path, *, episodes: int | None = None, workers: int = 1, scenario=None
) -> dict:
    """Write ``out/{setting}-{split}.parquet`` (the first ``episodes`` of the split, default all),
    ``card.json`` and ``card.md`` (the data card; several splits and settings share one folder, the
    card lists each file written there); returns this file's card entry. The Parquet bytes are the
    same for any ``workers``: chunks of :data:`CHUNK_EPISODES` episodes, each one row group, written
    in episode order, zstd level 9 (floats byte-stream-split, the rest dictionary-encoded), no
    timestamps.

    ``scenario`` (a scenario file's path, :func:`dataset_scenario`; docs/dataset.md): the episodes'
    faults, poses and length are the file's, every episode alike; the split still gives the episodes'
    seeds (so the layout, the unplaced robots, the noise and the behaviour differ between episodes) and
    their number; the file is ``{setting}-{split}-{the scenario's stem}.parquet``, with the extended
    truth columns, and its card names the scenario (file name, sha256 of its bytes, content)."""
    _check(setting, split)
    sc = None if scenario is None else dataset_scenario(scenario, setting)
    dist = split_faults(setting, split) if sc is None else (TEAM_FAULTS if setting == "team" else None)
    block_seed, size = SPLITS[split]
    n = size if episodes is None else integer(episodes, "episodes", 1)
    if n > size:
        raise ValueError(f"episodes: expected at most the {split} split's {size}, got {n}")
    workers = integer(workers, "workers", 1)
    pa, pq = _pyarrow()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = dataset_path(out, setting, split, sc)
    size_chunk = CHUNK_EPISODES[setting]
    chunks = [list(range(a, min(n, a + size_chunk))) for a in range(0, n, size_chunk)]
    payload = {"setting": setting, "split": split, "block_seed": block_seed, **({"scenario": sc} if sc else {})}
    schema = _schema(setting, split, n, sc)
    extended = _extended(split) or sc is not None
    counts = np.zeros(len(FAULTS) + 1, dtype=np.int64)  # robots per truth class: healthy, then FAULTS
    kinds = {"profiles": np.zeros(len(PROFILES), dtype=np.int64), "two_faults": 0}  # the extended truth's
    rows = 0
    started = time.perf_counter()
    tmp = path.with_suffix(".parquet.part")
    floats = [f.name for f in schema if pa.types.is_floating(f.type)]
    with pq.ParquetWriter(
        tmp, schema, compression=COMPRESSION[0], compression_level=COMPRESSION[1], write_statistics=True,
        use_dictionary=[f.name for f in schema if f.name not in floats], use_byte_stream_split=floats,
        store_schema=True,
    ) as writer:  # fmt: skip
        ready: dict[int, dict] = {}
        following = 0
        for i, cols in map_chunks(_chunk, payload, chunks, workers=workers):
            ready[i] = cols
            while following in ready:
                cols = ready.pop(following)
                table = pa.Table.from_arrays([pa.array(cols[f.name], type=f.type) for f in schema], schema=schema)
                writer.write_table(table, row_group_size=table.num_rows)
                first = cols["step"] == 1
                codes = cols["fault"][first].astype(np.int64)
                counts += np.bincount(codes + 1, minlength=counts.size)
                if extended:
                    for slot in ("profile", "profile2"):
                        p = cols[slot][first].astype(np.int64)
                        kinds["profiles"] += np.bincount(p[p >= 0], minlength=len(PROFILES))
                    kinds["two_faults"] += int(np.count_nonzero(cols["fault2"][first] >= 0))
                rows += table.num_rows
                following += 1
    tmp.replace(path)
    elapsed = time.perf_counter() - started
    entry = _card_entry(setting, split, n, block_seed, dist, counts, rows, path, kinds, sc)
    _write_card(out, entry, elapsed, workers)
    return entry


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _card_entry(setting, split, n, block_seed, dist, counts, rows, path, kinds=None, sc=None) -> dict:
    robots = int(counts.sum())
    if setting == "layer1":
        behaviour = (
            "WanderPolicy(n_agents=1, seed=episode seed): drive ahead at 0.6 with a varying wheel bias, "
            "spin away from what the sonar sees (the layer-1 campaign's, coopfdi_env.control.wander)"
        )
        seeds = (
            f"episode i = run i of the layer-1 campaign of `coopfdi reproduce --seed {block_seed}`: "
            "(mode, seed) = coopfdi_env.runner.tasks.draw_scenario({'seed': "
            f"{block_seed}}}, 'layer1', i)"
        )
        faults = (
            "the layer-1 campaign's: one robot, mode uniform among M0 (healthy) and the 7 actuator faults; "
            "onset uniform in [1, 6] s rounded to 0.1 s; the run lasts 6 s after the onset, 30 s healthy; "
            "slips at traction 0.4"
        )
        if dist is not None:  # the unseen split
            seeds = (
                f"episode i: (faults, seed) = coopfdi_env.runner.tasks.draw_unseen_scenario({{'seed': {block_seed}}}, "
                f"i, LAYER1_UNSEEN_FAULTS): sample_faults for one robot from default_rng([{block_seed}, "
                f"{UNSEEN_CODE}, i]), then the run's seed"
            )
            faults = {
                "one robot": {"p_healthy": dist.p_healthy, "p_actuator": dist.p_actuator, "p_sensor": dist.p_sensor},
                "actuator_faults": list(dist.actuator_faults),
                "onset_range_s": list(dist.onset_range_s),
                "onsets": "rounded to 0.1 s",
                "run length": "6 s after the last fault reaches its full level (its onset, plus ramp_s if "
                "incipient); 30 s healthy",
                **_beyond_paper(dist),
            }
        noise, plant, layers = "paper_layer1", LAYER1_PLANT, "layer 1 (the paper's bank, probe off)"
    else:
        behaviour = (
            "MeetingPolicy(3, seed=episode seed, done=the diagnoser's completed meetings): find a peer, "
            "face it close up, hold until layer 2's check completes, move on (the closed-loop layer-2 "
            "campaign's, coopfdi_env.control.meeting)"
        )
        seeds = f"episode i's seed = {block_seed} + i; its faults from default_rng([seed, {TEAM_FAULT_KEY}])"
        faults = {
            "per robot, independently": {
                "p_healthy": dist.p_healthy,
                "p_actuator": dist.p_actuator,
                "p_sensor": dist.p_sensor,
            },
            "onset_range_s": list(dist.onset_range_s),
            "onsets": "rounded to 0.1 s (at least 0.1 s)",
            "slip_traction": dist.slip_traction,
            "sonar_offset_range_m": list(dist.sonar_offset_range_m),
            "compass_offset_range_deg": list(dist.compass_offset_range_deg),
            "stuck readings": "uniform over the sensor's range",
            "episode_s": TEAM_STEPS * DT_S,
            **_beyond_paper(dist),
        }
        noise, plant = TEAM_NOISE, TEAM_PLANT
        layers = "layer 1 (the bank, probe off) and layer 2 (close-range meeting)"
    extended = _extended(split) or sc is not None
    if sc is not None:  # the file's faults, poses and length; the split's seeds
        seeds = (
            f"episode i's seed: that of run i of the layer-1 campaign of `coopfdi reproduce --seed {block_seed}` "
            f"(coopfdi_env.runner.tasks.draw_scenario({{'seed': {block_seed}}}, 'layer1', i)[1], its mode unused)"
            if setting == "layer1"
            else f"episode i's seed = {block_seed} + i"
        ) + f"; faults, poses and length from the scenario file {sc['name']}, the same in every episode"
        faults = {"scenario file": sc["name"], "faults": sc["faults"]}
    return {
        "file": path.name,
        "setting": setting,
        "split": split,
        "dataset_version": DATASET_VERSION,
        "seed_block": {"seed": block_seed, "episodes": n, "split_size": SPLITS[split][1], "derivation": seeds},
        **(
            {
                "scenario": {
                    "file": sc["name"],
                    "sha256": sc["sha256"],
                    **{k: v for k, v in sc.items() if k in ("description", "duration_s", "faults", "poses")},
                }
            }
            if sc is not None
            else {}
        ),
        "plant": plant,
        "noise_preset": noise,
        "noise": _plain(noise_preset(noise).__dict__),
        "behaviour_policy": behaviour,
        "fault_distribution": faults,
        "reference_layers": layers,
        "episodes": n,
        "robots": robots,
        "rows": rows,
        "steps_per_robot_mean": round(rows / robots, 3) if robots else None,
        "dt_s": DT_S,
        "counts_per_fault": {"healthy": int(counts[0]), **{f: int(c) for f, c in zip(FAULTS, counts[1:])}},
        "fault_names": list(FAULTS),
        "statuses": list(STATUSES),
        **(
            {
                "profiles": list(PROFILES),
                "faults_per_profile": {p: int(c) for p, c in zip(PROFILES, kinds["profiles"])},
                "robots_with_two_faults": int(kinds["two_faults"]),
            }
            if extended and kinds is not None
            else {}
        ),
        "columns": [{"name": c, "type": t, "meaning": m} for c, t, m in _columns(setting, split, extended)],
        "compression": (
            f"{COMPRESSION[0]} level {COMPRESSION[1]}, floats byte-stream-split, one row group per "
            f"{CHUNK_EPISODES[setting]} episodes"
        ),
        "bytes": path.stat().st_size,
        "sha256": _sha256(path),
    }


def _beyond_paper(dist: FaultDistribution) -> dict:
    """The card's entries for a distribution's options beyond the paper (docs/faults.md): none for a
    distribution that uses none of them (the paper splits' cards stay as they were)."""
    if dist.profiles == ("abrupt",) and dist.p_second_fault == 0 and dist.slip_traction_range is None:
        return {}
    return {
        "slip_traction_range": None if dist.slip_traction_range is None else list(dist.slip_traction_range),
        "profiles": list(dist.profiles),
        "profile draw": "uniform among the listed profiles that apply to the fault (incipient: slips and offsets)",
        "ramp_range_s": list(dist.ramp_range_s),
        "on_range_s": list(dist.on_range_s),
        "off_range_s": list(dist.off_range_s),
        "p_second_fault": dist.p_second_fault,
        "second_faults": list(
            dist.actuator_faults + dist.sensor_faults if dist.second_faults is None else dist.second_faults
        ),
        "second fault": "on a component the first leaves intact, its own onset, magnitude and profile; "
        "a robot's faults ordered by onset (fault, then fault2)",
    }


def _plain(d: dict) -> dict:
    return {k: (float(v) if isinstance(v, float) else v) for k, v in d.items() if not k.startswith("_")}


def _write_card(out: Path, entry: dict, elapsed: float, workers: int) -> None:
    path = out / "card.json"
    card = {"dataset_version": DATASET_VERSION, "files": {}}
    if path.exists():
        try:
            old = json.loads(path.read_text())
            if old.get("dataset_version") == DATASET_VERSION:
                card = old
        except (OSError, ValueError):
            pass
    card["files"][entry["file"]] = entry
    card["files"] = dict(sorted(card["files"].items()))
    path.write_text(json.dumps(card, indent=2, sort_keys=False) + "\n")
    (out / "card.md").write_text(_card_md(card))
    log = out / "build_log.json"  # how long it took: the only part that differs between builds
    times = json.loads(log.read_text()) if log.exists() else {}
    times[entry["file"]] = {"wall_s": round(elapsed, 1), "workers": workers}
    log.write_text(json.dumps(times, indent=2, sort_keys=True) + "\n")


def _card_md(card: dict) -> str:
    lines = [
        f"# coopfdi dataset, version {card['dataset_version']}",
        "",
        "Per-step logs of every robot for data-driven fault detection and isolation; the schema and the",
        "scoring rules are in the coopfdi docs (docs/dataset.md). Score predictions with",
        "`coopfdi score PREDICTIONS --split SPLIT --data THIS_FOLDER`.",
        "",
    ]
    for entry in card["files"].values():
        lines += [
            f"## {entry['file']}",
            "",
            f"* setting **{entry['setting']}**, split **{entry['split']}**, dataset version {entry['dataset_version']}",
            f"* episodes {entry['episodes']} (of the split's {entry['seed_block']['split_size']}), robots "
            f"{entry['robots']}, rows {entry['rows']:,}, dt {entry['dt_s']} s",
            f"* seed block {entry['seed_block']['seed']}: {entry['seed_block']['derivation']}",
            *(
                [
                    f"* scenario file `{entry['scenario']['file']}`, sha256 `{entry['scenario']['sha256']}`: "
                    f"{json.dumps({k: v for k, v in entry['scenario'].items() if k not in ('file', 'sha256')})}"
                ]
                if "scenario" in entry
                else []
            ),
            f"* plant {entry['plant']}, noise preset {entry['noise_preset']}",
            f"* behaviour policy: {entry['behaviour_policy']}",
            f"* fault distribution: {json.dumps(entry['fault_distribution'])}",
            f"* reference layers (columns l1_*, l2_*): {entry['reference_layers']}",
            f"* {entry['compression']}; {entry['bytes']:,} bytes, sha256 `{entry['sha256']}`",
            "",
            "| truth class | robots |",
            "|---|---|",
            *(f"| {name} | {c} |" for name, c in entry["counts_per_fault"].items() if c),
            "",
            *(
                [
                    f"* faults per profile (both slots): {json.dumps(entry['faults_per_profile'])}; robots with two "
                    f"faults: {entry['robots_with_two_faults']}; profile codes index {entry['profiles']}",
                    "",
                ]
                if "profiles" in entry
                else []
            ),
            "| column | type | meaning |",
            "|---|---|---|",
            *(f"| `{c['name']}` | {c['type']} | {c['meaning']} |" for c in entry["columns"]),
            "",
        ]
    return "\n".join(lines)
