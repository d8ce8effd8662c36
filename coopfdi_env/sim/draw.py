"""pygame drawing primitives for the renderer: sectors, translucent polygons, arrows, dashed rings and lines.

Each takes the pygame module as an argument (imported lazily by :mod:`coopfdi_env.sim.render`).
"""

from __future__ import annotations

import math
from typing import Any

from .scene import PEER_LINE, Colour, RobotView


def wedge(robot: RobotView, length_m: float, half_angle_rad: float, to_px: Any) -> list[tuple[float, float]]:
    """Screen points of a circular sector from the robot's centre along its heading."""
    half = min(half_angle_rad, math.pi)
    n = max(3, math.ceil(math.degrees(2 * half) / 3))
    pts = [to_px(robot.x_m, robot.y_m)]
    for k in range(n + 1):
        a = robot.heading_rad - half + 2 * half * k / n
        pts.append(to_px(robot.x_m + length_m * math.cos(a), robot.y_m + length_m * math.sin(a)))
    return pts


def translucent_polygon(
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


def peer_arrow(pygame: Any, canvas: Any, seer: RobotView, seen: RobotView, ppm: float, to_px: Any) -> None:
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


def dashed_ring(pygame: Any, canvas: Any, centre: tuple[float, float], r_px: float, colour: Colour, width: int) -> None:
    n_dashes = 16
    step = 2 * math.pi / n_dashes
    for k in range(n_dashes):
        a0 = k * step
        pts = [
            (centre[0] + r_px * math.cos(a0 + t * 0.55 * step), centre[1] + r_px * math.sin(a0 + t * 0.55 * step))
            for t in (0.0, 0.33, 0.67, 1.0)
        ]
        pygame.draw.lines(canvas, colour, False, pts, width)


def dashed_line(
    pygame: Any, canvas: Any, a: tuple[float, float], b: tuple[float, float], colour: Colour, width: int
) -> None:
    """A dashed line from a to b (dashes and gaps of 3 line widths)."""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    if length < 1:
        return
    dash = 3 * width
    n = max(1, int(length // (2 * dash)))
    for k in range(n + 1):
        t0, t1 = min(1.0, 2 * k * dash / length), min(1.0, (2 * k + 1) * dash / length)
        if t1 > t0:
            p0 = (a[0] + (b[0] - a[0]) * t0, a[1] + (b[1] - a[1]) * t0)
            p1 = (a[0] + (b[0] - a[0]) * t1, a[1] + (b[1] - a[1]) * t1)
            pygame.draw.line(canvas, colour, p0, p1, width)
