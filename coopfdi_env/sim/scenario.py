"""Scenario files: an episode's reset options (``faults``, ``poses``) in YAML (docs/faults.md).

``load_scenario(path)`` reads and validates one; the envs' ``reset(options={"scenario": path})``
and ``coopfdi reproduce --scenario`` use it. A file is a mapping with these keys, all optional::

    description: two sensor faults on robot_2, one of them incipient
    duration_s: 40.0          # how long a run of it lasts (reproduce --scenario); default 60
    faults:                   # the reset option "faults", as the envs' manual has it
      - {agent: robot_2, fault: compass_offset, onset_s: 3.0, magnitude: 0.8,
         profile: incipient, ramp_s: 10.0}
      - {agent: robot_2, fault: sonar_stuck, onset_s: 6.0, magnitude: 1.2}
    poses:                    # the reset option "poses": agent -> [x_m, y_m, heading_deg]
      robot_0: [1.0, 1.0, 90.0]

``faults: []`` is a healthy team; no ``faults`` key draws them from the env's distribution, as a
reset without the option does. The arena's pillars are not a reset option (``ArenaParams``, the
env's argument), so a scenario has none. Needs PyYAML (``pip install pyyaml``; the ``rl`` and
``test`` extras have it).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence

from .faults import parse_faults

__all__ = ["SCENARIO_KEYS", "DEFAULT_DURATION_S", "load_scenario", "scenario_options"]

SCENARIO_KEYS = ("description", "duration_s", "faults", "poses")
DEFAULT_DURATION_S = 60.0
_AGENTS = ("robot_0", "robot_1", "robot_2")


def load_scenario(
    path, agents: Sequence[str] = _AGENTS, sonar_range_m: float | None = None, episode_s: float | None = None
) -> dict:
    """Read the scenario file ``path`` and validate it: returns ``{"description", "duration_s",
    "faults", "poses"}`` with the keys the file has (``duration_s`` always: 60 s when absent).

    Faults are checked as the reset option is (:func:`coopfdi_env.sim.faults.parse_faults`) for the
    team ``agents`` (three robots by default), with the sonar's range ``sonar_range_m`` (the default
    robot's when None) and onsets within ``episode_s`` (or ``duration_s``); poses for their shape
    (an overlap with a pillar is found at reset, where the layout is known). Raises ``ValueError``
    (``TypeError`` for a path that is no path) naming the file, the entry and what is valid.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"scenario: expected the path of a YAML file, got {type(path).__name__} {path!r}")
    try:
        import yaml
    except ImportError as err:  # pragma: no cover - the test extras have it
        raise ImportError("scenario files need PyYAML: pip install pyyaml") from err
    where = os.fspath(path)
    try:
        with open(where, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except OSError as err:
        raise ValueError(f"scenario {where}: cannot read it ({err.strerror or err})") from None
    except yaml.YAMLError as err:
        raise ValueError(f"scenario {where}: not valid YAML ({err})") from None
    if not isinstance(data, Mapping):
        raise ValueError(f"scenario {where}: expected a mapping with some of {list(SCENARIO_KEYS)}, got {data!r}")
    unknown = sorted(set(map(str, data)) - set(SCENARIO_KEYS))
    if unknown:
        raise ValueError(f"scenario {where}: unknown key(s) {unknown}; expected some of {list(SCENARIO_KEYS)}")
    out: dict = {}
    if "description" in data:
        if not isinstance(data["description"], str):
            raise ValueError(f"scenario {where}: description: expected a string, got {data['description']!r}")
        out["description"] = data["description"]
    duration = data.get("duration_s", DEFAULT_DURATION_S)
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not (math.isfinite(duration) and duration > 0)
    ):
        raise ValueError(f"scenario {where}: duration_s: expected a time > 0 s, got {duration!r}")
    out["duration_s"] = float(duration)
    if sonar_range_m is None:
        from .config import RobotParams

        sonar_range_m = RobotParams().sonar_range_m
    limit = out["duration_s"] if episode_s is None else min(float(episode_s), out["duration_s"])
    if "faults" in data:
        faults = [] if data["faults"] is None else data["faults"]
        try:
            parse_faults(faults, tuple(agents), sonar_range_m, limit)
        except (TypeError, ValueError) as err:
            raise ValueError(f"scenario {where}: {str(err).replace('options[', '[')}") from None
        out["faults"] = [dict(item) for item in faults]
    if "poses" in data:
        poses = data["poses"]
        if not isinstance(poses, Mapping):
            raise ValueError(
                f"scenario {where}: poses: expected a mapping agent -> [x_m, y_m, heading_deg], got {poses!r}"
            )
        out["poses"] = {}
        for agent, pose in poses.items():
            if agent not in agents:
                raise ValueError(
                    f"scenario {where}: poses: unknown agent {agent!r}; expected one of {', '.join(agents)}"
                )
            ok = isinstance(pose, Sequence) and not isinstance(pose, str) and len(pose) == 3
            if not ok or any(
                isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in pose
            ):
                raise ValueError(f"scenario {where}: poses[{agent}]: expected [x_m, y_m, heading_deg], got {pose!r}")
            out["poses"][agent] = tuple(float(v) for v in pose)
    return out


def scenario_options(
    options: Mapping, agents: Sequence[str], sonar_range_m: float, episode_s: float | None = None
) -> Mapping:
    """``options`` with its ``"scenario"`` entry (a path) replaced by the file's ``faults`` and ``poses``.

    A key both in the file and in ``options`` is a ``ValueError`` (which would win is no guess to
    make). Options without ``"scenario"`` (or with None) come back as they are.
    """
    path = options.get("scenario")
    if path is None:
        return options
    loaded = load_scenario(path, agents, sonar_range_m, episode_s)
    merged = {k: v for k, v in options.items() if k != "scenario"}
    for key in ("faults", "poses"):
        if key in loaded:
            if merged.get(key) is not None:
                raise ValueError(f"options: {key!r} is given both in the scenario {os.fspath(path)} and in options")
            merged[key] = loaded[key]
    return merged
