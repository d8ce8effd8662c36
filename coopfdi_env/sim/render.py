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
* the simulated time in the top-left corner;
* with FDI overlays (below), a dashed teal line with a label between two robots for each
  :class:`LinkView` (a layer-2 meeting in progress).

The diagnosis panel
===================
When the scene carries :class:`OverlayView` s (the FDI wrappers hand them over, one per layer;
see ``coopfdi_env.wrappers.base.Layer.overlay``), the frame gets a panel to the right of the
arena, ``P = panel_px(W)`` pixels wide (about 0.8 W, even), so the frame is ``(H, W + P, 3)``.
Without overlays the frame is the arena alone, as above. The panel has one block per robot:

* a header: a disc in the robot's body colour, its name, and the truth: ``truth: healthy``,
  ``truth: right_wheel_stuck since 5.0 s`` (with the magnitude where the fault has one), or,
  before the onset, ``truth: healthy (right_wheel_stuck at 5.0 s)``;
* per overlay, sorted by name (``"layer 1"`` before ``"layer 2"``): a square and the verdict
  coloured by how it compares with the truth (:func:`judge`): green **right** (it names the
  robot's active fault, or its sensor when the kind is not known yet), red **wrong** (it names a
  fault the robot does not have now), grey **none** (it names nothing); then the layer's chips
  (small labels coloured by tone: ``good`` green, ``warn`` amber, ``bad`` red, ``info`` blue,
  ``neutral`` grey), then its bars, if any: values in [0, 1] drawn as columns over a grey
  track, labelled underneath, the ``highlight`` one outlined;
* at the foot of the panel, each overlay's legend entries (e.g. ``H3 right_wheel_stuck``) and
  the key of the verdict colours.

The renderer only draws what the overlays say: the layers decide the text, the tones and the
values; the one comparison made here is :func:`judge`'s, of two fault names.


Text needs ``pygame.font``; when it is not available the labels are skipped, nothing else.
"""

from __future__ import annotations

import math
import numbers
import os
from pathlib import Path
from typing import Any

import numpy as np

from .draw import dashed_line, dashed_ring, peer_arrow, translucent_polygon, wedge
from .scene import (  # the palette and the views; re-exported
    BALL,
    BALL_EDGE,
    BAR_COLOURS,
    BAR_TRACK,
    BODY_EDGE,
    CAMERA_EDGE,
    CAMERA_FILL,
    COLLISION_RING,
    FLOOR,
    GRID,
    HEADING,
    LINK,
    MUTED,
    PANEL_BG,
    PANEL_RULE,
    PENDING_RING,
    PILLAR,
    PILLAR_EDGE,
    SONAR_EDGE,
    SONAR_FILL,
    TEXT,
    TONE_COLOURS,
    TONES,
    VERDICT_COLOURS,
    WALL,
    Colour,
    DiagnosisView,
    LinkView,
    OverlayView,
    RobotView,
    SceneView,
    fault_colour,
    fault_label,
    judge,
    magnitude_text,
)

__all__ = [
    "RENDER_MODES",
    "TONES",
    "RobotView",
    "DiagnosisView",
    "LinkView",
    "OverlayView",
    "SceneView",
    "Renderer",
    "save_png",
    "fault_colour",
    "fault_label",
    "magnitude_text",
    "judge",
    "panel_px",
    "BAR_COLOURS",
]

RENDER_MODES = ("human", "rgb_array")
"""The modes an env should list in ``metadata["render_modes"]``."""

_PYGAME_MISSING = "rendering needs pygame: pip install coopfdi-env[render]"


def panel_px(width_px: int) -> int:
    """Width of the diagnosis panel beside an arena ``width_px`` wide: about 0.8 of it, even."""
    return 2 * round(0.4 * width_px)


def _import_pygame() -> Any:
    """Import pygame on first use, with an install hint when it is missing."""
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as e:
        raise ImportError(_PYGAME_MISSING) from e
    return pygame


class Renderer:
    """Draws :class:`SceneView` snapshots with pygame.

    Args:
        render_mode: ``None``, ``"human"`` or ``"rgb_array"``, fixed for the renderer's life.
        width_px: the arena's width in pixels (int >= 64); the height follows the arena's aspect
            ratio. A scene with overlays adds the diagnosis panel (:func:`panel_px`) to the right.
        fps: frames per second the ``"human"`` window is held to (int >= 1).
        title: the ``"human"`` window's caption.

    ``close()`` shuts the window (the pygame display module) if this renderer opened one; it is
    safe to call twice or before any ``render()``. A later ``render()`` opens a new window.

    A renderer pickles and deep-copies at any time: its pygame state (module, window, clock,
    fonts) is left out and made again, lazily, by the copy's first ``render()``. A copy never
    owns the original's window.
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
        self._font_size = max(11, self.width_px // 42)  # labels in the arena
        self._panel_font_size = max(12, self.width_px // 30)
        self._small_font_size = max(11, self.width_px // 37)
        self._drop_pygame_state()
        if render_mode is not None:
            # Fail at construction, not at the first frame, when pygame is missing.
            self._pygame = _import_pygame()

    def _drop_pygame_state(self) -> None:
        self._pygame: Any = None
        self._window: Any = None  # the "human" display surface
        self._clock: Any = None
        self._fonts: dict[int, Any] = {}
        self._font_failed = False
        self._texts: dict[tuple, Any] = {}  # rendered text images: most labels repeat from frame to frame

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        for key in ("_pygame", "_window", "_clock", "_fonts", "_font_failed", "_texts"):
            state.pop(key)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._drop_pygame_state()

    # ------------------------------------------------------------------ public API

    def render(self, scene: SceneView) -> np.ndarray | None:
        """Draw ``scene``; an ``(H, W, 3)`` uint8 array in ``"rgb_array"`` mode, else ``None``."""
        if self.render_mode is None:
            return None
        if not isinstance(scene, SceneView):
            raise TypeError(f"scene: expected a SceneView, got {type(scene).__name__}")
        if self._pygame is None:
            self._pygame = _import_pygame()
        pygame = self._pygame
        arena_size = self._size_px(scene)
        panel = panel_px(self.width_px) if scene.overlays else 0
        canvas = pygame.Surface((arena_size[0] + panel, arena_size[1]))
        self._draw(canvas.subsurface(pygame.Rect((0, 0), arena_size)), scene)
        if panel:
            self._draw_panel(canvas.subsurface(pygame.Rect((arena_size[0], 0), (panel, arena_size[1]))), scene)
        if self.render_mode == "human":
            self._show(canvas)
            return None
        # The pixels row by row, RGB: one copy into a fresh, writable array.
        width, height = canvas.get_size()
        data = bytearray(pygame.image.tobytes(canvas, "RGB"))
        return np.frombuffer(data, np.uint8).reshape(height, width, 3)

    def close(self) -> None:
        """Close the window, if this renderer opened one. Safe to call any number of times."""
        if self._window is not None and self._pygame is not None:
            self._pygame.display.quit()
        self._window = None
        self._clock = None
        self._fonts = {}
        self._texts = {}

    # ------------------------------------------------------------------ geometry

    def _size_px(self, scene: SceneView) -> tuple[int, int]:
        """The arena's part of the frame, (width, height) in pixels."""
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

    def _get_font(self, size: int | None = None) -> Any:
        """The font of ``size`` (default: the arena labels'), or ``None`` when pygame.font cannot be used."""
        if self._font_failed:
            return None
        size = self._font_size if size is None else size
        pygame = self._pygame
        try:
            if not pygame.font.get_init():
                pygame.font.init()
                self._fonts, self._texts = {}, {}
            if size not in self._fonts:
                self._fonts[size] = pygame.font.Font(None, size)
        except (ImportError, NotImplementedError, AttributeError, OSError, RuntimeError):
            # pygame.error is a RuntimeError; a missing font module raises NotImplementedError.
            self._font_failed = True
            self._fonts = {}
            return None
        return self._fonts[size]

    def _text_image(self, text: str, colour: Colour = TEXT, size: int | None = None, bold: bool = False) -> Any:
        """``text`` rendered in ``colour`` (cached), or ``None`` when there is no font."""
        size = self._font_size if size is None else size
        key = (text, colour, size, bold)
        image = self._texts.get(key)
        if image is not None:
            return image
        font = self._get_font(size)
        if font is None:
            return None
        try:
            font.set_bold(bold)
            image = font.render(text, True, colour)
        except (RuntimeError, OSError):
            return None
        finally:
            font.set_bold(False)
        if len(self._texts) >= 2048:
            self._texts.clear()
        self._texts[key] = image
        return image

    def _text(self, canvas: Any, text: str, pos: tuple[float, float], margin: int, boxed: bool = False) -> None:
        """Draw ``text`` at ``pos``, kept ``margin`` pixels inside the canvas edges."""
        image = self._text_image(text)
        if image is None:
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

    def _line_height(self, size: int) -> int:
        font = self._get_font(size)
        return font.get_linesize() if font is not None else size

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
                pts = wedge(robot, min(robot.camera_range_m, max_len_m), robot.camera_half_fov_rad, to_px)
                translucent_polygon(pygame, canvas, pts, CAMERA_FILL, CAMERA_EDGE)
        for robot in scene.robots:
            reading = robot.sonar_m
            if math.isfinite(reading) and reading > 0 and robot.sonar_half_angle_rad > 0:
                pts = wedge(robot, min(reading, max_len_m), robot.sonar_half_angle_rad, to_px)
                translucent_polygon(pygame, canvas, pts, SONAR_FILL, SONAR_EDGE)
        for robot in scene.robots:
            for j in robot.visible_peers:
                peer_arrow(pygame, canvas, robot, scene.robots[j], ppm, to_px)

        # Pillars and walls.
        for x_m, y_m, r_m in scene.obstacles:
            centre = to_px(x_m, y_m)
            r_px = max(1, round(r_m * ppm))
            pygame.draw.circle(canvas, PILLAR, centre, r_px)
            pygame.draw.circle(canvas, PILLAR_EDGE, centre, r_px, max(1, round(0.01 * ppm)))
        wall_px = max(3, round(0.025 * ppm))
        pygame.draw.rect(canvas, WALL, pygame.Rect(0, 0, width_px, height_px), wall_px)

        # The overlays' links, under the robots.
        links = [link for overlay in scene.overlays for link in overlay.links]
        for link in links:
            a, b = scene.robots[link.i], scene.robots[link.j]
            dashed_line(pygame, canvas, to_px(a.x_m, a.y_m), to_px(b.x_m, b.y_m), LINK, max(3, round(0.02 * ppm)))

        # Robots, then the text, kept clear of the walls.
        margin = wall_px + 4
        for robot in scene.robots:
            self._draw_robot(canvas, robot, ppm, to_px)
        for link in links:
            if link.label:
                a, b = scene.robots[link.i], scene.robots[link.j]
                mx, my = to_px((a.x_m + b.x_m) / 2, (a.y_m + b.y_m) / 2)
                self._text(canvas, link.label, (mx + 6, my + 4), margin, boxed=True)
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
            dashed_ring(pygame, canvas, centre, r_px + max(3, r_px // 5), PENDING_RING, 2)
        if robot.in_collision:
            pygame.draw.circle(canvas, COLLISION_RING, centre, r_px + max(6, r_px // 2), max(3, r_px // 6))

    # ------------------------------------------------------------------ the diagnosis panel

    def _draw_panel(self, panel: Any, scene: SceneView) -> None:
        pygame = self._pygame
        width, height = panel.get_size()
        panel.fill(PANEL_BG)
        pygame.draw.line(panel, PANEL_RULE, (0, 0), (0, height), 2)
        pad = max(6, width // 48)
        small = self._small_font_size
        overlays = sorted(scene.overlays, key=lambda o: o.name)

        # The foot first (its height decides the blocks'): legend entries and the verdict key.
        legend = [entry for o in overlays for entry in o.legend]
        foot = self._flow(legend, width - 2 * pad, small)
        line_small = self._line_height(small)
        foot_h = (len(foot) + 1) * line_small + pad
        y = height - foot_h
        pygame.draw.line(panel, PANEL_RULE, (pad, y), (width - pad, y), 1)
        y += pad // 2
        for line in foot:
            self._blit_text(panel, line, (pad, y), MUTED, small)
            y += line_small
        x = pad
        for key, colour in VERDICT_COLOURS.items():
            pygame.draw.rect(panel, colour, pygame.Rect(x, y + 2, line_small - 4, line_small - 4))
            x += line_small
            x += self._blit_text(panel, key, (x, y), MUTED, small) + 2 * pad
        self._blit_text(panel, "diagnosis vs truth", (x, y), MUTED, small)

        n = len(scene.robots)
        block_h = (height - foot_h) / max(1, n)
        for i, robot in enumerate(scene.robots):
            top = round(i * block_h)
            if i:
                pygame.draw.line(panel, PANEL_RULE, (pad, top), (width - pad, top), 1)
            self._draw_block(panel, robot, [o.robots[i] for o in overlays], [o.name for o in overlays], top, pad)

    def _draw_block(
        self, panel: Any, robot: RobotView, views: list[DiagnosisView], names: list[str], top: int, pad: int
    ) -> None:
        pygame = self._pygame
        width = panel.get_width()
        size, small = self._panel_font_size, self._small_font_size
        line = self._line_height(size)
        y = top + pad // 2
        # Header: the body colour, the name, the truth.
        r = line // 2 - 1
        pygame.draw.circle(panel, fault_colour(robot.fault), (pad + r, y + line // 2), r)
        pygame.draw.circle(panel, BODY_EDGE, (pad + r, y + line // 2), r, 1)
        x = pad + 2 * r + pad // 2
        x += self._blit_text(panel, robot.label, (x, y), TEXT, size, bold=True) + pad
        self._blit_text(panel, "truth: " + self._truth_text(robot), (x, y), TEXT, size)
        y += line + pad // 3
        for name, view in zip(names, views):
            verdict = judge(view.verdict, robot.fault)
            colour = VERDICT_COLOURS[verdict]
            pygame.draw.rect(panel, colour, pygame.Rect(pad, y + 2, line - 4, line - 4))
            x = pad + line + 2
            x += self._blit_text(panel, f"{name}:", (x, y), TEXT, size) + 4
            said = view.verdict if view.verdict is not None else "no fault isolated"
            x += self._blit_text(panel, said, (x, y), colour, size, bold=verdict != "none") + pad
            y = self._draw_chips(panel, view.chips, x, y, pad + line + 2, width - pad, line)
            y += line + pad // 3
            if view.bars:
                y = self._draw_bars(panel, view, pad + line + 2, y, width - pad, small) + pad // 3

    def _truth_text(self, robot: RobotView) -> str:
        if robot.fault is not None:
            since = f" since {robot.onset_s:.1f} s" if robot.onset_s is not None else ""
            return fault_label(robot.fault, robot.magnitude) + since
        if robot.scheduled_fault is not None:
            at = f" at {robot.onset_s:.1f} s" if robot.onset_s is not None else " later"
            return f"healthy ({fault_label(robot.scheduled_fault, robot.magnitude)}{at})"
        return "healthy"

    def _draw_chips(
        self, panel: Any, chips: tuple[tuple[str, str], ...], x: int, y: int, x_wrap: int, x_max: int, line: int
    ) -> int:
        """Chips from (x, y), wrapping to x_wrap on a new line; returns the y of the last line."""
        small = self._small_font_size
        for text, tone in chips:
            background, ink = TONE_COLOURS[tone]
            image = self._text_image(text, ink, small)
            if image is None:
                continue
            w = image.get_width() + 8
            if x + w > x_max and x > x_wrap:
                x, y = x_wrap, y + line + 2
            chip = self._pygame.Rect(x, y + 1, w, line - 2)
            self._pygame.draw.rect(panel, background, chip, border_radius=(line - 2) // 2)
            panel.blit(image, (x + 4, y + 1 + (line - 2 - image.get_height()) // 2))
            x += w + 4
        return y

    def _draw_bars(self, panel: Any, view: DiagnosisView, x0: int, y: int, x1: int, small: int) -> int:
        """The bars of ``view`` between x0 and x1 from y down; returns the y below their labels."""
        pygame = self._pygame
        n = len(view.bars)
        slot = (x1 - x0) / n
        bar_w = max(3, round(0.62 * slot))
        bar_h = max(16, round(3.0 * self._line_height(self._panel_font_size)))
        label_h = self._line_height(small) if view.bar_labels else 0
        for k, value in enumerate(view.bars):
            left = round(x0 + k * slot + (slot - bar_w) / 2)
            track = pygame.Rect(left, y, bar_w, bar_h)
            pygame.draw.rect(panel, BAR_TRACK, track)
            filled = round(value * bar_h)
            if filled:
                pygame.draw.rect(
                    panel, BAR_COLOURS[k % len(BAR_COLOURS)], pygame.Rect(left, y + bar_h - filled, bar_w, filled)
                )
            if view.highlight == k:
                pygame.draw.rect(panel, TEXT, track.inflate(4, 4), 2)
            if view.bar_labels:
                image = self._text_image(view.bar_labels[k], TEXT, small)
                if image is not None:
                    panel.blit(image, (round(x0 + k * slot + (slot - image.get_width()) / 2), y + bar_h + 2))
        return y + bar_h + 2 + label_h

    def _blit_text(
        self, panel: Any, text: str, pos: tuple[int, int], colour: Colour, size: int, bold: bool = False
    ) -> int:
        """Draw ``text`` at ``pos``; returns its width in pixels (0 without a font)."""
        image = self._text_image(text, colour, size, bold)
        if image is None:
            return 0
        panel.blit(image, pos)
        return image.get_width()

    def _flow(self, entries: list[str], width: int, size: int) -> list[str]:
        """``entries`` joined into lines no wider than ``width`` (an entry wider than that stands alone)."""
        font = self._get_font(size)
        lines: list[str] = []
        for entry in entries:
            candidate = f"{lines[-1]}   {entry}" if lines else entry
            if lines and (font is None or font.size(candidate)[0] <= width):
                lines[-1] = candidate
            else:
                lines.append(entry)
        return lines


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
