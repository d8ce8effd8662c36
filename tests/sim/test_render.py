"""Tests for coopfdi_env.sim.render: modes, frame shape and freshness, colours, window, PNG output."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import math
import sys

import numpy as np
import pygame  # noqa: E402  (the [test] extra installs it; a missing pygame fails, never skips)
import pytest

from coopfdi_env.sim import render as render_mod  # noqa: E402
from coopfdi_env.sim.render import (  # noqa: E402
    COLLISION_RING,
    HEALTHY,
    PENDING_RING,
    Renderer,
    RobotView,
    SceneView,
    fault_colour,
    save_png,
)

WIDTH_PX = 600
ARENA_M = 4.0
PPM = WIDTH_PX / ARENA_M
BODY_M = 0.10


def robot(i=0, x=1.0, y=1.0, heading=0.0, fault=None, pending=False, peers=(), collision=False, sonar=1.0):
    return RobotView(
        label=f"robot_{i}",
        x_m=x,
        y_m=y,
        heading_rad=heading,
        body_radius_m=BODY_M,
        sonar_m=sonar,
        sonar_half_angle_rad=math.radians(7.5),
        camera_half_fov_rad=math.radians(30),
        camera_range_m=3.0,
        fault=fault,
        pending_fault=pending,
        visible_peers=peers,
        in_collision=collision,
    )


def scene(*robots, width=ARENA_M, height=ARENA_M, time_s=1.5):
    return SceneView(
        width_m=width,
        height_m=height,
        obstacles=((2.0, 3.0, 0.2), (3.0, 1.0, 0.15)),
        robots=tuple(robots),
        time_s=time_s,
    )


def three_robots():
    return scene(
        robot(0, 0.8, 0.9, math.radians(40), peers=(1,)),
        robot(1, 2.2, 1.9, math.radians(160), fault="right_wheel_stuck", peers=(0,)),
        robot(2, 3.4, 3.5, math.radians(-120), pending=True, collision=True),
    )


def to_px(x_m, y_m, height_px=WIDTH_PX):
    return int(round(x_m * PPM)), int(round(height_px - y_m * PPM))


def body_pixel(frame, r):
    """A body pixel behind the centre: clear of the red ball, the heading line and the sonar cone."""
    d = 0.6 * r.body_radius_m
    col, row = to_px(r.x_m - d * math.cos(r.heading_rad), r.y_m - d * math.sin(r.heading_rad), frame.shape[0])
    return tuple(int(v) for v in frame[row, col])


@pytest.fixture
def rgb():
    renderer = Renderer("rgb_array", width_px=WIDTH_PX)
    yield renderer
    renderer.close()


# ---------------------------------------------------------------- rgb_array


def test_rgb_array_shape_and_dtype(rgb):
    frame = rgb.render(three_robots())
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (WIDTH_PX, WIDTH_PX, 3)
    assert frame.dtype == np.uint8
    assert frame.flags.c_contiguous


def test_height_follows_aspect_ratio():
    renderer = Renderer("rgb_array", width_px=300)
    frame = renderer.render(scene(robot(0, 1.0, 1.0), width=6.0, height=3.0))
    assert frame.shape == (150, 300, 3)
    renderer.close()


def test_frames_are_fresh_arrays(rgb):
    s = three_robots()
    first = rgb.render(s)
    reference = first.copy()
    first[:] = 0
    second = rgb.render(s)
    assert second is not first
    assert not np.shares_memory(first, second)
    np.testing.assert_array_equal(second, reference)


def test_rgb_array_does_not_open_a_display(rgb):
    pygame.display.quit()
    rgb.render(three_robots())
    assert not pygame.display.get_init()


def test_scene_is_drawn(rgb):
    """Floor, wall border and pillars land where the geometry says."""
    frame = rgb.render(scene(robot(0, 1.0, 1.0)))
    assert tuple(frame[2, WIDTH_PX // 2]) == render_mod.WALL  # top wall
    assert tuple(frame[WIDTH_PX - 2, WIDTH_PX // 2]) == render_mod.WALL  # bottom wall
    col, row = to_px(2.0, 3.0)
    assert tuple(frame[row, col]) == render_mod.PILLAR
    col, row = to_px(0.5, 3.5)  # an empty corner of the floor, away from every sensor wedge
    assert tuple(frame[row, col]) == render_mod.FLOOR


def test_world_y_up_is_screen_up(rgb):
    r = robot(0, 1.0, 3.0, heading=0.0)
    frame = rgb.render(scene(r))
    assert body_pixel(frame, r) == HEALTHY  # near the top of the image (row ~150 of 600)
    col, row = int(round((r.x_m - 0.06) * PPM)), int(round((r.y_m) * PPM))  # where it would be unflipped
    assert tuple(frame[row, col]) != HEALTHY


# ---------------------------------------------------------------- colours


def test_faulty_robot_colour_differs_from_healthy(rgb):
    healthy = robot(0, 1.0, 1.0, heading=0.3)
    faulty = robot(1, 3.0, 2.5, heading=2.0, fault="right_wheel_stuck")
    frame = rgb.render(scene(healthy, faulty))
    assert body_pixel(frame, healthy) == HEALTHY
    assert body_pixel(frame, faulty) == fault_colour("right_wheel_stuck")
    assert body_pixel(frame, faulty) != body_pixel(frame, healthy)


@pytest.mark.parametrize(
    "fault",
    [
        "right_wheel_slip",
        "left_wheel_stuck",
        "both_wheels_stuck",
        "right_encoder_zero",
        "sonar_offset",
        "compass_stuck",
    ],
)
def test_each_fault_is_drawn_in_its_colour(rgb, fault):
    r = robot(0, 2.0, 2.0, heading=1.0, fault=fault)
    frame = rgb.render(scene(r))
    assert body_pixel(frame, r) == fault_colour(fault) != HEALTHY


def test_fault_colour_families():
    actuator = {
        fault_colour(f) for f in ("right_wheel_slip", "right_wheel_stuck", "both_wheels_stuck", "left_encoder_zero")
    }
    assert len(actuator) == 4  # slip, stuck, both stuck, encoder: distinct shades
    assert fault_colour("left_wheel_slip") == fault_colour("right_wheel_slip")
    sensor = {fault_colour(f) for f in ("sonar_offset", "compass_offset")}
    assert len(sensor) == 2
    assert fault_colour("sonar_stuck") == fault_colour("sonar_offset")
    assert not (actuator & sensor)
    assert HEALTHY not in actuator | sensor
    for r, g, b in actuator:  # orange/red: red dominates
        assert r > g and r > b
    for r, g, b in sensor:  # purple: red and blue over green
        assert r > g and b > g
    assert fault_colour(None) == fault_colour("nominal") == HEALTHY


def _ring_has(frame, centre, radius_px, colour):
    cx, cy = centre
    for a in np.linspace(0, 2 * math.pi, 180, endpoint=False):
        col = int(round(cx + radius_px * math.cos(a)))
        row = int(round(cy + radius_px * math.sin(a)))
        if tuple(frame[row, col]) == colour:
            return True
    return False


def test_pending_fault_keeps_healthy_colour_with_a_ring(rgb):
    plain = robot(0, 1.0, 1.0, heading=math.pi / 2)
    pending = robot(1, 3.0, 3.0, heading=math.pi / 2, pending=True)
    frame = rgb.render(scene(plain, pending))
    assert body_pixel(frame, pending) == HEALTHY
    r_px = BODY_M * PPM
    assert _ring_has(frame, to_px(pending.x_m, pending.y_m), r_px + 3, PENDING_RING)
    assert not _ring_has(frame, to_px(plain.x_m, plain.y_m), r_px + 3, PENDING_RING)


def test_collision_marker(rgb):
    free = robot(0, 1.0, 1.0, heading=math.pi / 2)
    hit = robot(1, 3.0, 3.0, heading=math.pi / 2, collision=True)
    frame = rgb.render(scene(free, hit))
    r_px = BODY_M * PPM
    assert _ring_has(frame, to_px(hit.x_m, hit.y_m), r_px + 6, COLLISION_RING)
    assert not _ring_has(frame, to_px(free.x_m, free.y_m), r_px + 6, COLLISION_RING)


def test_sonar_cone_has_the_reading_length(rgb):
    short = robot(0, 1.0, 1.0, heading=0.0, sonar=0.5)
    frame = rgb.render(scene(short))
    inside = frame[to_px(1.4, 1.0)[1], to_px(1.4, 1.0)[0]].astype(int)
    beyond = frame[to_px(1.7, 1.0)[1], to_px(1.7, 1.0)[0]].astype(int)
    # inside the cone the floor is tinted amber (blue drops); beyond it only the faint camera wedge remains
    assert inside[2] < beyond[2] - 30


def test_labels_are_drawn_and_missing_fonts_are_skipped(rgb, monkeypatch):
    s = three_robots()
    with_text = rgb.render(s)

    def no_font(*args, **kwargs):
        raise pygame.error("font not available")

    quiet = Renderer("rgb_array", width_px=WIDTH_PX)
    monkeypatch.setattr(pygame.font, "Font", no_font)
    without_text = quiet.render(s)
    assert without_text.shape == with_text.shape
    corner = (slice(0, 30), slice(0, 90))  # the time stamp
    assert not np.array_equal(with_text[corner], without_text[corner])
    quiet.close()


# ---------------------------------------------------------------- human, None, close


def test_human_mode_under_dummy_driver():
    renderer = Renderer("human", width_px=200, fps=60, title="test")
    try:
        assert renderer.render(three_robots()) is None
        assert renderer.render(three_robots()) is None
        window = pygame.display.get_surface()
        assert window is not None and window.get_size() == (200, 200)
    finally:
        renderer.close()
    assert not pygame.display.get_init()
    renderer.close()


def test_none_mode_never_touches_pygame(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)  # any import of pygame now fails
    renderer = Renderer(None)
    assert renderer.render(three_robots()) is None
    renderer.close()
    renderer.close()


def test_missing_pygame_gives_an_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "pygame", None)
    with pytest.raises(ImportError, match=r"pip install coopfdi-env\[render\]"):
        Renderer("rgb_array")
    with pytest.raises(ImportError, match="rendering needs pygame"):
        save_png(np.zeros((4, 4, 3), np.uint8), "unused.png")


@pytest.mark.parametrize("mode", [None, "human", "rgb_array"])
def test_close_twice_and_before_render_is_safe(mode):
    renderer = Renderer(mode, width_px=128)
    renderer.close()
    renderer.close()


def test_close_twice_after_render_is_safe(rgb):
    rgb.render(three_robots())
    rgb.close()
    rgb.close()
    assert rgb.render(three_robots()).shape == (WIDTH_PX, WIDTH_PX, 3)  # still usable


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize("mode", ["rgb", "ansi", "HUMAN", 3])
def test_bad_render_mode(mode):
    with pytest.raises(ValueError, match=r"render_mode: expected one of None, 'human', 'rgb_array'"):
        Renderer(mode)


@pytest.mark.parametrize("width", [63, 0, -600, 600.0, True, "600"])
def test_bad_width(width):
    with pytest.raises(ValueError, match="width_px: expected an int >= 64"):
        Renderer("rgb_array", width_px=width)


def test_bad_fps():
    with pytest.raises(ValueError, match="fps: expected an int >= 1"):
        Renderer("human", fps=0)


def test_render_needs_a_scene(rgb):
    with pytest.raises(TypeError, match="expected a SceneView"):
        rgb.render({"robots": ()})


def test_scene_rejects_bad_peer_indices():
    with pytest.raises(ValueError, match="visible_peers"):
        scene(robot(0, peers=(1,)))
    with pytest.raises(ValueError, match="visible_peers"):
        scene(robot(0, peers=(0,)), robot(1, 2.0, 2.0))


def test_scene_rejects_bad_size():
    with pytest.raises(ValueError, match=r"SceneView.width_m: expected > 0"):
        scene(robot(0), width=0.0)


# ---------------------------------------------------------------- save_png


def test_save_png_roundtrip(rgb, tmp_path):
    frame = rgb.render(three_robots())
    path = tmp_path / "nested" / "dir" / "frame.png"
    save_png(frame, path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    loaded = pygame.image.load(str(path))
    assert loaded.get_size() == (frame.shape[1], frame.shape[0])
    np.testing.assert_array_equal(np.transpose(pygame.surfarray.array3d(loaded), (1, 0, 2)), frame)


def test_save_png_rejects_bad_frames(tmp_path):
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        save_png(np.zeros((4, 4, 3), np.float32), tmp_path / "a.png")
    with pytest.raises(ValueError, match=r"\(H, W, 3\) uint8"):
        save_png(np.zeros((4, 4), np.uint8), tmp_path / "b.png")
    with pytest.raises(TypeError, match="numpy array"):
        save_png([[0, 0, 0]], tmp_path / "c.png")
