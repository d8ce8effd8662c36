"""What the renderer draws, as plain data: the palette, the scene and FDI-overlay views, fault labels.

The envs build a :class:`SceneView` (one :class:`RobotView` per robot) and the FDI wrappers an
:class:`OverlayView` per layer; :mod:`coopfdi_env.sim.render` draws them with pygame. Nothing here
imports pygame, pymunk or an env API, so the FDI wrappers and the figures depend on this module only.

Body colours (:func:`fault_colour`): healthy blue; actuator faults (names containing
``wheel`` or ``encoder``) in the orange/red family, one shade each for slip, one stuck wheel,
both wheels stuck and encoder; sensor faults in the purple family (``sonar_*`` violet,
``compass_*`` orchid); any other fault name dark grey.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

__all__ = [
    "TONES",
    "BAR_COLOURS",
    "RobotView",
    "DiagnosisView",
    "LinkView",
    "OverlayView",
    "SceneView",
    "fault_colour",
    "fault_label",
    "magnitude_text",
    "judge",
]

Colour = tuple[int, int, int]

# Scene
FLOOR: Colour = (238, 235, 226)
GRID: Colour = (222, 218, 206)
WALL: Colour = (45, 47, 56)
PILLAR: Colour = (140, 140, 140)
PILLAR_EDGE: Colour = (90, 90, 90)
TEXT: Colour = (25, 25, 30)

# Robots
HEALTHY: Colour = (45, 110, 215)
SLIP: Colour = (250, 165, 40)  # light orange
ENCODER: Colour = (225, 95, 30)  # burnt orange
STUCK: Colour = (195, 30, 45)  # crimson
BOTH_STUCK: Colour = (120, 15, 30)  # maroon
SONAR_FAULT: Colour = (140, 80, 210)  # violet
COMPASS_FAULT: Colour = (195, 85, 195)  # orchid
OTHER_FAULT: Colour = (85, 85, 85)
BODY_EDGE: Colour = (20, 20, 25)
HEADING: Colour = (15, 15, 15)
BALL: Colour = (235, 20, 20)
BALL_EDGE: Colour = (255, 235, 235)  # light rim: the ball stays visible on red bodies
PENDING_RING: Colour = (230, 120, 20)
COLLISION_RING: Colour = (250, 210, 0)

# Sensors (RGBA, drawn translucently)
SONAR_FILL = (255, 180, 0, 85)
SONAR_EDGE = (205, 135, 0, 170)
CAMERA_FILL = (60, 80, 120, 16)
CAMERA_EDGE = (60, 80, 120, 120)
PEER_LINE = (30, 150, 70, 200)
LINK = (0, 150, 160)  # a layer-2 meeting in progress

# The diagnosis panel
PANEL_BG: Colour = (250, 249, 245)
PANEL_RULE: Colour = (205, 202, 192)
MUTED: Colour = (95, 95, 100)
RIGHT: Colour = (25, 140, 60)
WRONG: Colour = (205, 30, 40)
NONE: Colour = (135, 135, 135)
VERDICT_COLOURS: dict[str, Colour] = {"right": RIGHT, "wrong": WRONG, "none": NONE}
BAR_TRACK: Colour = (228, 226, 220)
# The eight hypotheses' colours, the same as the lines of the probability figures (runner.figures).
BAR_COLOURS: tuple[Colour, ...] = (
    (0, 0, 0),
    (31, 119, 180),
    (255, 127, 14),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (44, 160, 44),
    (227, 119, 194),
)
TONES = ("neutral", "good", "warn", "bad", "info")
"""The tones of a chip (:attr:`DiagnosisView.chips`)."""
TONE_COLOURS: dict[str, tuple[Colour, Colour]] = {  # (background, text)
    "neutral": ((226, 226, 226), (60, 60, 65)),
    "good": ((196, 234, 203), (15, 90, 35)),
    "warn": ((255, 222, 150), (110, 65, 0)),
    "bad": ((210, 40, 45), (255, 255, 255)),
    "info": ((200, 222, 250), (20, 60, 130)),
}


def fault_colour(fault: str | None) -> Colour:
    """The body colour for an active fault name (``None`` or ``"nominal"``: healthy)."""
    if fault is None or fault == "nominal":
        return HEALTHY
    name = fault.lower()
    if "wheel" in name or "encoder" in name:
        if "encoder" in name:
            return ENCODER
        if "slip" in name:
            return SLIP
        if "both" in name:
            return BOTH_STUCK
        return STUCK  # one stuck wheel, or any other wheel fault
    if name.startswith("sonar"):
        return SONAR_FAULT
    if name.startswith("compass"):
        return COMPASS_FAULT
    return OTHER_FAULT


def magnitude_text(fault: str, magnitude: float | None) -> str:
    """A fault's magnitude in words: ``"+5.0 deg"`` (offsets), ``"at 1.20 m"`` (stuck sensors), ``"traction 0.40"`` (slips).

    ``""`` when there is none (stuck wheels, encoder faults, ``None``). Units follow
    ``coopfdi_env.sim.faults``: metres for the sonar, degrees for the compass.
    """
    if magnitude is None or not math.isfinite(magnitude):
        return ""
    if fault.endswith("slip"):
        return f"traction {magnitude:.2f}"
    unit, digits = ("m", 2) if fault.startswith("sonar") else ("deg", 1) if fault.startswith("compass") else ("", 2)
    text = f"{magnitude:+.{digits}f}" if fault.endswith("offset") else f"at {magnitude:.{digits}f}"
    return f"{text} {unit}".rstrip()


def fault_label(fault: str | None, magnitude: float | None = None) -> str:
    """A fault's name with its magnitude: ``"compass_offset +5.0 deg"``; ``None``/``"nominal"``: ``"healthy"``."""
    if fault is None or fault == "nominal":
        return "healthy"
    return f"{fault} {magnitude_text(fault, magnitude)}".rstrip()


def judge(verdict: str | None, active_fault: str | None) -> str:
    """How a layer's verdict compares with the truth: ``"right"``, ``"wrong"`` or ``"none"``.

    ``"none"``: the layer names no fault. ``"right"``: it names the robot's active fault, or a
    prefix of its name up to an underscore (``"compass"`` for ``"compass_offset"``: the sensor,
    its kind not known yet). ``"wrong"``: anything else, a fault named before its onset included.
    """
    if verdict is None:
        return "none"
    if active_fault is not None and (verdict == active_fault or active_fault.startswith(verdict + "_")):
        return "right"
    return "wrong"


def _finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite real number, got {value!r}")


@dataclass(frozen=True)
class RobotView:
    """What the renderer needs to know about one robot at one instant.

    World frame: x to the right, y up, heading counter-clockwise from +x, in radians.
    """

    label: str  # "robot_0"
    x_m: float
    y_m: float
    heading_rad: float
    body_radius_m: float
    sonar_m: float  # what the sonar reads now (distance ahead), drawn as a cone of that length
    sonar_half_angle_rad: float
    camera_half_fov_rad: float
    camera_range_m: float
    fault: str | None  # active fault name, e.g. "right_wheel_stuck", "sonar_offset"; None if healthy/not yet active
    pending_fault: bool  # a fault is scheduled but not yet active
    visible_peers: tuple[int, ...]  # indices of robots it sees in its camera
    in_collision: bool
    scheduled_fault: str | None = None  # the episode's fault for this robot, active or not yet (the truth panel)
    onset_s: float | None = None  # its onset
    magnitude: float | None = None  # its magnitude (see coopfdi_env.sim.faults)

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "heading_rad", "body_radius_m"):
            _finite(f"RobotView.{name}", getattr(self, name))
        if self.body_radius_m <= 0:
            raise ValueError(f"RobotView.body_radius_m: expected > 0, got {self.body_radius_m!r}")
        object.__setattr__(self, "visible_peers", tuple(int(i) for i in self.visible_peers))


@dataclass(frozen=True)
class DiagnosisView:
    """What one FDI layer believes about one robot, as plain data for the panel.

    ``verdict``: the fault the layer names for this robot, as a fault name of
    ``coopfdi_env.sim.faults`` (``"right_wheel_stuck"``, ``"compass_offset"``) or a sensor name
    alone (``"compass"``) while the kind is unknown; ``None`` when it names none. ``chips``:
    ``(text, tone)`` pairs, tone one of :data:`TONES`. ``bars``: values in [0, 1] (e.g. the
    hypothesis probabilities), ``bar_labels`` one short label each, ``highlight`` the index of
    the bar to outline (or ``None``).
    """

    verdict: str | None
    chips: tuple[tuple[str, str], ...] = ()
    bars: tuple[float, ...] = ()
    bar_labels: tuple[str, ...] = ()
    highlight: int | None = None

    def __post_init__(self) -> None:
        if self.verdict is not None and not isinstance(self.verdict, str):
            raise TypeError(f"DiagnosisView.verdict: expected a str or None, got {self.verdict!r}")
        chips = tuple((str(text), tone) for text, tone in self.chips)
        for _, tone in chips:
            if tone not in TONES:
                raise ValueError(f"DiagnosisView.chips: expected tones among {TONES}, got {tone!r}")
        bars = tuple(float(v) for v in self.bars)
        for v in bars:
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"DiagnosisView.bars: expected values in [0, 1], got {v!r}")
        labels = tuple(str(v) for v in self.bar_labels)
        if labels and len(labels) != len(bars):
            raise ValueError(f"DiagnosisView.bar_labels: expected {len(bars)} labels (one per bar), got {len(labels)}")
        if self.highlight is not None and not 0 <= self.highlight < len(bars):
            raise ValueError(
                f"DiagnosisView.highlight: expected a bar index in 0..{len(bars) - 1}, got {self.highlight!r}"
            )
        object.__setattr__(self, "chips", chips)
        object.__setattr__(self, "bars", bars)
        object.__setattr__(self, "bar_labels", labels)


@dataclass(frozen=True)
class LinkView:
    """A line between robots ``i`` and ``j`` in the arena, with a label (e.g. a meeting in progress)."""

    i: int
    j: int
    label: str = ""


@dataclass(frozen=True)
class OverlayView:
    """What one FDI layer adds to a frame: a :class:`DiagnosisView` per robot, links, legend entries."""

    name: str  # the heading of its lines in the panel, e.g. "layer 1"
    robots: tuple[DiagnosisView, ...]
    links: tuple[LinkView, ...] = ()
    legend: tuple[str, ...] = ()  # e.g. ("H0 nominal", "H1 right_wheel_slip", ...)

    def __post_init__(self) -> None:
        robots = tuple(self.robots)
        for k, r in enumerate(robots):
            if not isinstance(r, DiagnosisView):
                raise TypeError(f"OverlayView.robots[{k}]: expected a DiagnosisView, got {type(r).__name__}")
        links = tuple(self.links)
        for k, link in enumerate(links):
            if not isinstance(link, LinkView):
                raise TypeError(f"OverlayView.links[{k}]: expected a LinkView, got {type(link).__name__}")
        object.__setattr__(self, "robots", robots)
        object.__setattr__(self, "links", links)
        object.__setattr__(self, "legend", tuple(str(e) for e in self.legend))


@dataclass(frozen=True)
class SceneView:
    """A snapshot of the arena for the renderer: its size, the pillars, the robots, the time, the overlays."""

    width_m: float
    height_m: float
    obstacles: tuple[tuple[float, float, float], ...]  # (x_m, y_m, radius_m)
    robots: tuple[RobotView, ...]
    time_s: float
    overlays: tuple[OverlayView, ...] = ()  # one per FDI layer; none: no panel

    def __post_init__(self) -> None:
        for name in ("width_m", "height_m"):
            value = getattr(self, name)
            _finite(f"SceneView.{name}", value)
            if value <= 0:
                raise ValueError(f"SceneView.{name}: expected > 0, got {value!r}")
        _finite("SceneView.time_s", self.time_s)
        obstacles = tuple(tuple(float(v) for v in o) for o in self.obstacles)
        for o in obstacles:
            if len(o) != 3:
                raise ValueError(f"SceneView.obstacles: expected (x_m, y_m, radius_m) triples, got {o!r}")
        object.__setattr__(self, "obstacles", obstacles)
        robots = tuple(self.robots)
        for i, robot in enumerate(robots):
            if not isinstance(robot, RobotView):
                raise TypeError(f"SceneView.robots[{i}]: expected a RobotView, got {type(robot).__name__}")
            for j in robot.visible_peers:
                if not 0 <= j < len(robots) or j == i:
                    raise ValueError(
                        f"SceneView.robots[{i}].visible_peers: expected indices of other robots "
                        f"(0..{len(robots) - 1}, not {i}), got {robot.visible_peers!r}"
                    )
        object.__setattr__(self, "robots", robots)
        overlays = tuple(self.overlays)
        for k, overlay in enumerate(overlays):
            if not isinstance(overlay, OverlayView):
                raise TypeError(f"SceneView.overlays[{k}]: expected an OverlayView, got {type(overlay).__name__}")
            if len(overlay.robots) != len(robots):
                raise ValueError(
                    f"SceneView.overlays[{k}] ({overlay.name!r}): expected one DiagnosisView per robot "
                    f"({len(robots)}), got {len(overlay.robots)}"
                )
            for link in overlay.links:
                if not (0 <= link.i < len(robots) and 0 <= link.j < len(robots)) or link.i == link.j:
                    raise ValueError(
                        f"SceneView.overlays[{k}].links: expected two different robot indices in "
                        f"0..{len(robots) - 1}, got ({link.i}, {link.j})"
                    )
        object.__setattr__(self, "overlays", overlays)
