"""Top-down pygame rendering of the arena, the three robots, their sensors and their faults.

The envs hand the renderer a plain snapshot of the world (:class:`SceneView`, one
:class:`RobotView` per robot) so that this module knows nothing of pymunk or of the env APIs.
The pattern follows Gymnasium's ``classic_control/cartpole.py``: the render mode is fixed at
construction, pygame is imported lazily, ``"rgb_array"`` returns an ``H x W x 3`` ``uint8``
array and ``close()`` may be called any number of times.

Render modes
============

| mode          | ``render()`` returns          | what it does                                          |
|---------------|-------------------------------|-------------------------------------------------------|
| ``None``      | ``None``                      | nothing; pygame is never imported                     |
| ``"human"``   | ``None``                      | draws into a window and ticks a clock at ``fps``      |
| ``"rgb_array"`` | ``np.ndarray`` ``(H, W, 3)`` uint8 | draws off-screen; no window, no display needed   |

``W`` is ``width_px``; ``H = round(width_px * height_m / width_m)`` (square pixels).

What is drawn
=============

* the floor (light, a faint 1 m grid), the walls as a dark border, the pillars in grey;
* per robot, bottom to top: the camera field of view (a faint wedge to ``camera_range_m``),
  the sonar cone (a translucent wedge as long as the current reading), lines with an arrow head
  to each peer it sees, the body (a filled circle whose colour shows the fault state), the
  heading line, the red ball on top, a dashed orange ring while a fault is scheduled but not
  yet active, a yellow ring while it is in collision, and its index and fault name;
* the simulated time in the top-left corner.

Body colours (:func:`fault_colour`): healthy blue; actuator faults (names containing
``wheel`` or ``encoder``) in the orange/red family, one shade each for slip, one stuck wheel,
both wheels stuck and encoder; sensor faults in the purple family (``sonar_*`` violet,
``compass_*`` orchid); any other fault name dark grey.

Text needs ``pygame.font``; when it is not available the labels are skipped, nothing else.
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "RENDER_MODES",
    "RobotView",
    "SceneView",
    "Renderer",
    "save_png",
    "fault_colour",
]

RENDER_MODES = ("human", "rgb_array")
"""The modes an env should list in ``metadata["render_modes"]``."""

_PYGAME_MISSING = "rendering needs pygame: pip install coopfdi-env[render]"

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


def _import_pygame() -> Any:
    """Import pygame on first use, with an install hint when it is missing."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as e:
        raise ImportError(_PYGAME_MISSING) from e
    return pygame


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

    def __post_init__(self) -> None:
        for name in ("x_m", "y_m", "heading_rad", "body_radius_m"):
            _finite(f"RobotView.{name}", getattr(self, name))
        if self.body_radius_m <= 0:
            raise ValueError(f"RobotView.body_radius_m: expected > 0, got {self.body_radius_m!r}")
        object.__setattr__(self, "visible_peers", tuple(int(i) for i in self.visible_peers))


@dataclass(frozen=True)
class SceneView:
    """A snapshot of the arena for the renderer: its size, the pillars, the robots, the time."""

    width_m: float
    height_m: float
    obstacles: tuple[tuple[float, float, float], ...]  # (x_m, y_m, radius_m)
    robots: tuple[RobotView, ...]
    time_s: float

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


class Renderer:
    """Draws :class:`SceneView` snapshots with pygame.

    Args:
        render_mode: ``None``, ``"human"`` or ``"rgb_array"``, fixed for the renderer's life.
        width_px: image width in pixels (int >= 64); the height follows the arena's aspect ratio.
        fps: frames per second the ``"human"`` window is held to (int >= 1).
        title: the ``"human"`` window's caption.

    ``close()`` shuts the window (the pygame display module) if this renderer opened one; it is
    safe to call twice or before any ``render()``. A later ``render()`` opens a new window.
    """

    def __init__(
        self,
        render_mode: str | None,
        width_px: int = 600,
        fps: int = 10,
        title: str = "coopfdi",
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode: expected one of None, {', '.join(repr(m) for m in RENDER_MODES)}, got {render_mode!r}"
            )
        if isinstance(width_px, bool) or not isinstance(width_px, numbers.Integral) or width_px < 64:
            raise ValueError(f"width_px: expected an int >= 64, got {width_px!r}")
        if isinstance(fps, bool) or not isinstance(fps, numbers.Integral) or fps < 1:
            raise ValueError(f"fps: expected an int >= 1, got {fps!r}")
        if not isinstance(title, str):
            raise TypeError(f"title: expected a str, got {type(title).__name__}")
        self.render_mode = render_mode
        self.width_px = int(width_px)
        self.fps = int(fps)
        self.title = title
        self._pygame: Any = None
        self._window: Any = None  # the "human" display surface
        self._clock: Any = None
        self._font: Any = None
        self._font_size = max(11, self.width_px // 42)
        self._font_failed = False
        if render_mode is not None:
            # Fail at construction, not at the first frame, when pygame is missing.
            self._pygame = _import_pygame()

    # ------------------------------------------------------------------ public API

    def render(self, scene: SceneView) -> np.ndarray | None:
        """Draw ``scene``; an ``(H, W, 3)`` uint8 array in ``"rgb_array"`` mode, else ``None``."""
        if self.render_mode is None:
            return None
        if not isinstance(scene, SceneView):
            raise TypeError(f"scene: expected a SceneView, got {type(scene).__name__}")
        pygame = self._pygame
        canvas = pygame.Surface(self._size_px(scene))
        self._draw(canvas, scene)
        if self.render_mode == "human":
            self._show(canvas)
            return None
        # array3d copies (x, y, c); transpose to rows first and make it contiguous: a fresh array.
        return np.ascontiguousarray(np.transpose(pygame.surfarray.array3d(canvas), (1, 0, 2)))

    def close(self) -> None:
        """Close the window, if this renderer opened one. Safe to call any number of times."""
        if self._window is not None and self._pygame is not None:
            self._pygame.display.quit()
        self._window = None
        self._clock = None
        self._font = None

    # ------------------------------------------------------------------ geometry

    def _size_px(self, scene: SceneView) -> tuple[int, int]:
        ppm = self.width_px / scene.width_m
        return self.width_px, max(1, round(scene.height_m * ppm))

    # ------------------------------------------------------------------ window

    def _show(self, canvas: Any) -> None:
        pygame = self._pygame
        size = canvas.get_size()
        if (
            self._window is None
            or not pygame.display.get_init()
            or pygame.display.get_surface() is None
            or pygame.display.get_surface().get_size() != size
        ):
            pygame.display.init()
            pygame.display.set_caption(self.title)
            self._window = pygame.display.set_mode(size)
        if self._clock is None:
            self._clock = pygame.time.Clock()
        self._window.blit(canvas, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.fps)

    # ------------------------------------------------------------------ text

    def _get_font(self) -> Any:
        """The label font, or ``None`` when pygame.font cannot be used (text is then skipped)."""
        if self._font_failed:
            return None
        pygame = self._pygame
        try:
            if not pygame.font.get_init():
                pygame.font.init()
                self._font = None
            if self._font is None:
                self._font = pygame.font.Font(None, self._font_size)
        except (ImportError, NotImplementedError, AttributeError, OSError, RuntimeError):
            # pygame.error is a RuntimeError; a missing font module raises NotImplementedError.
            self._font_failed = True
            self._font = None
        return self._font

    def _text(self, canvas: Any, text: str, pos: tuple[float, float], margin: int, boxed: bool = False) -> None:
        """Draw ``text`` at ``pos``, kept ``margin`` pixels inside the canvas edges."""
        font = self._get_font()
        if font is None:
            return
        try:
            image = font.render(text, True, TEXT)
        except (RuntimeError, OSError):
            return
        w, h = image.get_size()
        cw, ch = canvas.get_size()
        x = min(max(margin, int(pos[0])), max(margin, cw - w - margin))
        y = min(max(margin, int(pos[1])), max(margin, ch - h - margin))
        if boxed:
            box = self._pygame.Surface((w + 6, h + 2), self._pygame.SRCALPHA)
            box.fill((255, 255, 255, 170))
            canvas.blit(box, (x - 3, y - 1))
        canvas.blit(image, (x, y))

    # ------------------------------------------------------------------ drawing

    def _draw(self, canvas: Any, scene: SceneView) -> None:
        pygame = self._pygame
        width_px, height_px = canvas.get_size()
        ppm = width_px / scene.width_m

        def to_px(x_m: float, y_m: float) -> tuple[float, float]:
            return x_m * ppm, height_px - y_m * ppm

        # Floor and a 1 m grid.
        canvas.fill(FLOOR)
        for k in range(1, math.ceil(scene.width_m)):
            pygame.draw.line(canvas, GRID, to_px(k, 0), to_px(k, scene.height_m), 1)
        for k in range(1, math.ceil(scene.height_m)):
            pygame.draw.line(canvas, GRID, to_px(0, k), to_px(scene.width_m, k), 1)

        # Sensors, under everything solid.
        max_len_m = math.hypot(scene.width_m, scene.height_m)
        for robot in scene.robots:
            if robot.camera_range_m > 0 and robot.camera_half_fov_rad > 0:
                pts = _wedge(robot, min(robot.camera_range_m, max_len_m), robot.camera_half_fov_rad, to_px)
                _translucent_polygon(pygame, canvas, pts, CAMERA_FILL, CAMERA_EDGE)
        for robot in scene.robots:
            reading = robot.sonar_m
            if math.isfinite(reading) and reading > 0 and robot.sonar_half_angle_rad > 0:
                pts = _wedge(robot, min(reading, max_len_m), robot.sonar_half_angle_rad, to_px)
                _translucent_polygon(pygame, canvas, pts, SONAR_FILL, SONAR_EDGE)
        for robot in scene.robots:
            for j in robot.visible_peers:
                _peer_arrow(pygame, canvas, robot, scene.robots[j], ppm, to_px)

        # Pillars and walls.
        for x_m, y_m, r_m in scene.obstacles:
            centre = to_px(x_m, y_m)
            r_px = max(1, round(r_m * ppm))
            pygame.draw.circle(canvas, PILLAR, centre, r_px)
            pygame.draw.circle(canvas, PILLAR_EDGE, centre, r_px, max(1, round(0.01 * ppm)))
        wall_px = max(3, round(0.025 * ppm))
        pygame.draw.rect(canvas, WALL, pygame.Rect(0, 0, width_px, height_px), wall_px)

        # Robots, then the text, kept clear of the walls.
        margin = wall_px + 4
        for robot in scene.robots:
            self._draw_robot(canvas, robot, ppm, to_px)
        for i, robot in enumerate(scene.robots):
            cx, cy = to_px(robot.x_m, robot.y_m)
            r_px = robot.body_radius_m * ppm
            self._text(canvas, str(i), (cx + 0.75 * r_px, cy - 1.45 * r_px), margin)
            status = robot.fault if robot.fault is not None else ("fault pending" if robot.pending_fault else None)
            if status is not None:
                self._text(canvas, status, (cx - 1.0 * r_px, cy + 1.15 * r_px), margin, boxed=True)
        self._text(canvas, f"t = {scene.time_s:.1f} s", (0, 0), margin, boxed=True)

    def _draw_robot(self, canvas: Any, robot: RobotView, ppm: float, to_px: Any) -> None:
        pygame = self._pygame
        centre = to_px(robot.x_m, robot.y_m)
        r_px = max(3, round(robot.body_radius_m * ppm))
        pygame.draw.circle(canvas, fault_colour(robot.fault), centre, r_px)
        pygame.draw.circle(canvas, BODY_EDGE, centre, r_px, max(1, r_px // 12))
        c, s = math.cos(robot.heading_rad), math.sin(robot.heading_rad)
        tip = (centre[0] + c * r_px, centre[1] - s * r_px)  # screen y points down
        pygame.draw.line(canvas, HEADING, centre, tip, max(2, r_px // 7))
        ball_px = max(2, round(0.32 * r_px))
        pygame.draw.circle(canvas, BALL, centre, ball_px)
        pygame.draw.circle(canvas, BALL_EDGE, centre, ball_px, 1)
        if robot.pending_fault:
            _dashed_ring(pygame, canvas, centre, r_px + max(3, r_px // 5), PENDING_RING, 2)
        if robot.in_collision:
            pygame.draw.circle(canvas, COLLISION_RING, centre, r_px + max(6, r_px // 2), max(3, r_px // 6))


def _wedge(robot: RobotView, length_m: float, half_angle_rad: float, to_px: Any) -> list[tuple[float, float]]:
    """Screen points of a circular sector from the robot's centre along its heading."""
    half = min(half_angle_rad, math.pi)
    n = max(3, math.ceil(math.degrees(2 * half) / 3))
    pts = [to_px(robot.x_m, robot.y_m)]
    for k in range(n + 1):
        a = robot.heading_rad - half + 2 * half * k / n
        pts.append(to_px(robot.x_m + length_m * math.cos(a), robot.y_m + length_m * math.sin(a)))
    return pts


def _translucent_polygon(
    pygame: Any,
    canvas: Any,
    pts: list[tuple[float, float]],
    fill_rgba: tuple[int, int, int, int],
    edge_rgba: tuple[int, int, int, int] | None = None,
) -> None:
    """Blend a polygon onto ``canvas`` through an SRCALPHA overlay the size of its bounding box."""
    cw, ch = canvas.get_size()
    x0 = max(0, math.floor(min(p[0] for p in pts)) - 1)
    y0 = max(0, math.floor(min(p[1] for p in pts)) - 1)
    x1 = min(cw, math.ceil(max(p[0] for p in pts)) + 2)
    y1 = min(ch, math.ceil(max(p[1] for p in pts)) + 2)
    if x1 <= x0 or y1 <= y0:
        return
    overlay = pygame.Surface((x1 - x0, y1 - y0), pygame.SRCALPHA)
    local = [(p[0] - x0, p[1] - y0) for p in pts]
    pygame.draw.polygon(overlay, fill_rgba, local)
    if edge_rgba is not None:
        pygame.draw.lines(overlay, edge_rgba, True, local, 1)
    canvas.blit(overlay, (x0, y0))


def _peer_arrow(pygame: Any, canvas: Any, seer: RobotView, seen: RobotView, ppm: float, to_px: Any) -> None:
    """A line from ``seer`` to ``seen`` with an arrow head at the edge of the seen robot's body."""
    dx, dy = seen.x_m - seer.x_m, seen.y_m - seer.y_m
    dist = math.hypot(dx, dy)
    if dist <= seen.body_radius_m:
        return
    ux, uy = dx / dist, dy / dist
    end_m = (seen.x_m - ux * seen.body_radius_m * 1.15, seen.y_m - uy * seen.body_radius_m * 1.15)
    start, end = to_px(seer.x_m, seer.y_m), to_px(*end_m)
    head_m = 0.6 * seen.body_radius_m
    a = math.atan2(uy, ux)
    left = to_px(end_m[0] - head_m * math.cos(a - 0.45), end_m[1] - head_m * math.sin(a - 0.45))
    right = to_px(end_m[0] - head_m * math.cos(a + 0.45), end_m[1] - head_m * math.sin(a + 0.45))
    cw, ch = canvas.get_size()
    overlay = pygame.Surface((cw, ch), pygame.SRCALPHA)
    pygame.draw.line(overlay, PEER_LINE, start, end, max(2, round(0.012 * ppm)))
    pygame.draw.polygon(overlay, PEER_LINE, [end, left, right])
    canvas.blit(overlay, (0, 0))


def _dashed_ring(
    pygame: Any, canvas: Any, centre: tuple[float, float], r_px: float, colour: Colour, width: int
) -> None:
    n_dashes = 16
    step = 2 * math.pi / n_dashes
    for k in range(n_dashes):
        a0 = k * step
        pts = [
            (centre[0] + r_px * math.cos(a0 + t * 0.55 * step), centre[1] + r_px * math.sin(a0 + t * 0.55 * step))
            for t in (0.0, 0.33, 0.67, 1.0)
        ]
        pygame.draw.lines(canvas, colour, False, pts, width)


def save_png(frame: np.ndarray, path: str | os.PathLike[str]) -> None:
    """Write an ``(H, W, 3)`` uint8 array (e.g. an ``rgb_array`` frame) to ``path`` as PNG.

    The parent directories are created. The file is PNG whatever its extension.
    """
    if not isinstance(frame, np.ndarray):
        raise TypeError(f"frame: expected a numpy array, got {type(frame).__name__}")
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"frame: expected an (H, W, 3) uint8 array, got shape {frame.shape} dtype {frame.dtype}")
    if frame.shape[0] == 0 or frame.shape[1] == 0:
        raise ValueError(f"frame: expected a non-empty image, got shape {frame.shape}")
    pygame = _import_pygame()
    surface = pygame.surfarray.make_surface(np.ascontiguousarray(np.transpose(frame, (1, 0, 2))))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        pygame.image.save(surface, f, "png")
