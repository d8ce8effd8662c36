"""Tests for coopfdi_env.sim.render and the envs' rendering: modes, frames, colours, the diagnosis panel,
human frames through every wrapper stack, copies, PNG output."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import copy
import math
import pickle
import sys

import gymnasium as gym
import numpy as np
import pygame  # noqa: E402  (the [test] extra installs it; a missing pygame fails, never skips)
import pytest

import coopfdi_env
from coopfdi_env.sim import scene as palette  # noqa: E402
from coopfdi_env.sim.envs import _Rendering
from coopfdi_env.sim.render import Renderer, panel_px, save_png  # noqa: E402
from coopfdi_env.sim.scene import (  # noqa: E402
    BAR_COLOURS,
    COLLISION_RING,
    HEALTHY,
    PENDING_RING,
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
from coopfdi_env.sim.world import meeting_poses
from coopfdi_env.task import TEAM_ID, make_task_parallel_env
from coopfdi_env.wrappers import ContinuousFDI, CooperativeFDI
from coopfdi_env.wrappers.continuous import ContinuousLayer
from coopfdi_env.wrappers.cooperative import CooperativeLayer, find_diagnoser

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
    assert tuple(frame[2, WIDTH_PX // 2]) == palette.WALL  # top wall
    assert tuple(frame[WIDTH_PX - 2, WIDTH_PX // 2]) == palette.WALL  # bottom wall
    col, row = to_px(2.0, 3.0)
    assert tuple(frame[row, col]) == palette.PILLAR
    col, row = to_px(0.5, 3.5)  # an empty corner of the floor, away from every sensor wedge
    assert tuple(frame[row, col]) == palette.FLOOR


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


# ---------------------------------------------------------------- overlays: the diagnosis panel


def diagnosis(verdict=None, bars=(), labels=(), chips=(), highlight=None):
    return DiagnosisView(verdict=verdict, chips=chips, bars=bars, bar_labels=labels, highlight=highlight)


def one_robot_scene(fault="right_wheel_stuck", *overlays, scheduled=None, onset=2.0):
    r = RobotView(
        label="robot_0",
        x_m=1.0,
        y_m=1.0,
        heading_rad=0.0,
        body_radius_m=BODY_M,
        sonar_m=1.0,
        sonar_half_angle_rad=math.radians(7.5),
        camera_half_fov_rad=math.radians(30),
        camera_range_m=3.0,
        fault=fault,
        pending_fault=False,
        visible_peers=(),
        in_collision=False,
        scheduled_fault=scheduled if scheduled is not None else fault,
        onset_s=onset,
    )
    return SceneView(ARENA_M, ARENA_M, (), (r,), 3.0, overlays)


def count(frame, colour):
    return int(np.all(frame == np.array(colour, np.uint8), axis=2).sum())


def test_overlays_add_the_panel_beside_the_arena(rgb):
    plain = rgb.render(one_robot_scene())
    with_panel = rgb.render(one_robot_scene("right_wheel_stuck", OverlayView("layer 1", (diagnosis(),))))
    assert plain.shape == (WIDTH_PX, WIDTH_PX, 3)
    assert panel_px(WIDTH_PX) % 2 == 0 and panel_px(WIDTH_PX) == 480
    assert with_panel.shape == (WIDTH_PX, WIDTH_PX + panel_px(WIDTH_PX), 3)
    np.testing.assert_array_equal(with_panel[:, :WIDTH_PX], plain)  # the arena is drawn as without a panel
    assert count(with_panel[:, WIDTH_PX:], palette.PANEL_BG) > 0


@pytest.mark.parametrize(
    "verdict,expected",
    [("right_wheel_stuck", palette.RIGHT), ("left_wheel_stuck", palette.WRONG)],
)
def test_verdict_colour_compares_with_the_truth(rgb, verdict, expected):
    """The verdict's square and text are green when right, red when wrong; grey (none) otherwise."""
    frames = {
        v: rgb.render(one_robot_scene("right_wheel_stuck", OverlayView("layer 1", (diagnosis(v),))))[:, WIDTH_PX:]
        for v in (None, verdict)
    }
    other = palette.WRONG if expected == palette.RIGHT else palette.RIGHT
    assert count(frames[verdict], expected) > count(frames[None], expected) + 50  # the square and the text
    assert count(frames[verdict], other) == count(frames[None], other)  # the key's square only
    assert count(frames[None], palette.NONE) > count(frames[verdict], palette.NONE)


def test_judge_and_labels():
    assert judge(None, "right_wheel_stuck") == "none"
    assert judge("right_wheel_stuck", "right_wheel_stuck") == "right"
    assert judge("compass", "compass_offset") == "right"  # the sensor, its kind not known yet
    assert judge("compass_stuck", "compass_offset") == "wrong"
    assert judge("comp", "compass_offset") == "wrong"  # a prefix only up to an underscore
    assert judge("right_wheel_stuck", None) == "wrong"  # before the onset, or a healthy robot
    assert fault_label(None) == fault_label("nominal") == "healthy"
    assert fault_label("compass_offset", 5.0) == "compass_offset +5.0 deg"
    assert fault_label("sonar_offset", -0.3) == "sonar_offset -0.30 m"
    assert fault_label("sonar_stuck", 1.2) == "sonar_stuck at 1.20 m"
    assert fault_label("right_wheel_slip", 0.4) == "right_wheel_slip traction 0.40"
    assert fault_label("right_wheel_stuck", None) == "right_wheel_stuck"
    assert magnitude_text("compass_stuck", 90.0) == "at 90.0 deg"


def test_bars_are_as_tall_as_their_values(rgb):
    """Bar k is drawn in BAR_COLOURS[k], its height proportional to its value; a zero draws nothing."""
    bars = (0.0, 1.0, 0.0, 0.5)
    frame = rgb.render(one_robot_scene("right_wheel_stuck", OverlayView("layer 1", (diagnosis(bars=bars),))))
    panel = frame[:, WIDTH_PX:]
    full, half = count(panel, BAR_COLOURS[1]), count(panel, BAR_COLOURS[3])
    assert full > 500
    assert abs(full - 2 * half) <= full * 0.05
    assert count(panel, BAR_COLOURS[2]) == 0


def test_highlighted_bar_is_outlined(rgb):
    def render(highlight):
        ov = OverlayView("layer 1", (diagnosis(bars=(0.2, 0.9), labels=("H0", "H1"), highlight=highlight),))
        return rgb.render(one_robot_scene("right_wheel_stuck", ov))[:, WIDTH_PX:]

    assert count(render(1), palette.TEXT) > count(render(None), palette.TEXT)


def test_chips_and_labels_draw_text(rgb):
    bare = rgb.render(one_robot_scene("right_wheel_stuck", OverlayView("layer 2", (diagnosis(),))))
    chips = (("sonar: ok", "good"), ("compass: faulty, offset +5.0 deg", "bad"))
    chipped = rgb.render(one_robot_scene("right_wheel_stuck", OverlayView("layer 2", (diagnosis(chips=chips),))))
    good_bg, bad_bg = palette.TONE_COLOURS["good"][0], palette.TONE_COLOURS["bad"][0]
    assert count(chipped, good_bg) > 100 and count(chipped, bad_bg) > 100
    assert count(bare, good_bg) == 0


def test_links_are_drawn_between_the_robots(rgb):
    a, b = robot(0, 1.0, 1.0), robot(1, 3.0, 1.0)
    empty = (diagnosis(), diagnosis())

    def render(links):
        return rgb.render(SceneView(ARENA_M, ARENA_M, (), (a, b), 1.0, (OverlayView("layer 2", empty, links),)))

    linked = render((LinkView(0, 1, "meeting 2/5"),))
    between = linked[to_px(2.0, 1.0)[1] - 3 : to_px(2.0, 1.0)[1] + 4, to_px(1.3, 1.0)[0] : to_px(2.7, 1.0)[0]]
    assert count(between, palette.LINK) > 50
    assert count(render(())[:, :WIDTH_PX], palette.LINK) == 0


def test_truth_text(rgb):
    r = rgb
    scene = one_robot_scene(None, scheduled="right_wheel_stuck", onset=5.0)
    assert r._truth_text(scene.robots[0]) == "healthy (right_wheel_stuck at 5.0 s)"
    assert r._truth_text(one_robot_scene("sonar_offset").robots[0]) == "sonar_offset since 2.0 s"
    healthy = one_robot_scene(None, scheduled=None, onset=None)
    assert r._truth_text(healthy.robots[0]) == "healthy"


@pytest.mark.parametrize(
    "kwargs,exc,match",
    [
        ({"chips": (("x", "loud"),)}, ValueError, "tones"),
        ({"bars": (1.5,)}, ValueError, r"values in \[0, 1\]"),
        ({"bars": (0.5,), "bar_labels": ("a", "b")}, ValueError, "one per bar"),
        ({"bars": (0.5,), "highlight": 1}, ValueError, "highlight"),
        ({"verdict": 3}, TypeError, "verdict"),
    ],
)
def test_diagnosis_view_rejects_bad_data(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        DiagnosisView(**{"verdict": None, **kwargs})


def test_scene_rejects_bad_overlays():
    with pytest.raises(ValueError, match="one DiagnosisView per robot"):
        one_robot_scene("right_wheel_stuck", OverlayView("layer 1", (diagnosis(), diagnosis())))
    with pytest.raises(ValueError, match="links"):
        one_robot_scene("right_wheel_stuck", OverlayView("layer 2", (diagnosis(),), (LinkView(0, 0),)))
    with pytest.raises(TypeError, match="OverlayView"):
        one_robot_scene("right_wheel_stuck", {"robots": ()})
    with pytest.raises(TypeError, match="DiagnosisView"):
        OverlayView("layer 1", ({"verdict": None},))


def test_renderer_pickles_and_copies_after_render(rgb):
    frame = rgb.render(three_robots())
    for clone in (pickle.loads(pickle.dumps(rgb)), copy.deepcopy(rgb)):
        assert clone._pygame is None and clone._fonts == {}  # no pygame state travels
        np.testing.assert_array_equal(clone.render(three_robots()), frame)
        clone.close()
        clone.close()


# ---------------------------------------------------------------- the envs: human frames through the wrapper stacks


def _par(mode):
    return coopfdi_env.parallel_env(render_mode=mode, max_cycles=50)


def _gym(name, mode):
    return gym.make(f"coopfdi_env/{name}-v0", render_mode=mode)


STACKS = {
    "parallel": _par,
    "parallel, continuous": lambda m: ContinuousFDI(_par(m), probe="auto"),
    "parallel, cooperative": lambda m: CooperativeFDI(_par(m)),
    "parallel, cooperative inside continuous": lambda m: ContinuousFDI(CooperativeFDI(_par(m)), probe="auto"),
    "parallel, continuous inside cooperative": lambda m: CooperativeFDI(ContinuousFDI(_par(m), probe="auto")),
    "parallel task": lambda m: make_task_parallel_env(render_mode=m),
    "gym single": lambda m: _gym("SingleRobot", m),
    "gym single, continuous": lambda m: ContinuousFDI(_gym("SingleRobot", m)),
    "gym team, cooperative inside continuous": lambda m: ContinuousFDI(CooperativeFDI(_gym("CoopRobots", m))),
    "gym team, continuous inside cooperative": lambda m: CooperativeFDI(ContinuousFDI(_gym("CoopRobots", m))),
    "gym task": lambda m: gym.make(TEAM_ID, render_mode=m),
}
LAYERS = {  # the overlays each stack should draw
    "parallel": (),
    "parallel, continuous": ("layer 1",),
    "parallel, cooperative": ("layer 2",),
    "parallel task": ("layer 1", "layer 2"),
    "gym single": (),
    "gym single, continuous": ("layer 1",),
}


def _layers(name):
    return LAYERS.get(name, ("layer 1", "layer 2"))


def _actions(env, rng):
    if hasattr(env, "possible_agents"):
        return {a: rng.uniform(-1, 1, env.action_space(a).shape).astype(np.float32) for a in env.agents}
    return rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)


def _infos(out, env):
    """Per robot info dicts of a reset's or step's return value."""
    info = out[-1]
    return [info[a] for a in env.unwrapped.sim.agents]


@pytest.fixture
def no_wait(monkeypatch):
    """The human window's clock does not sleep (the frame count is what is tested, not the pace)."""

    class Clock:
        def tick(self, fps=0):
            return 0

    monkeypatch.setattr(pygame.time, "Clock", Clock)


@pytest.fixture
def flips(monkeypatch, no_wait):
    """The number of frames shown in a window (pygame.display.flip calls)."""
    shown = []
    real = pygame.display.flip
    monkeypatch.setattr(pygame.display, "flip", lambda: (shown.append(1), real())[1])
    return shown


@pytest.fixture
def scenes(monkeypatch):
    """Every scene a Renderer draws, in order."""
    seen = []
    real = Renderer.render

    def spy(self, scene):
        seen.append(scene)
        return real(self, scene)

    monkeypatch.setattr(Renderer, "render", spy)
    return seen


@pytest.mark.parametrize("name", STACKS)
def test_human_mode_draws_one_frame_per_reset_and_step(name, flips, scenes):
    """One frame per reset and per step, drawn after every wrapper has done its step: the overlays
    show the FDI state the same step reported (a frame from inside the core env would be a step behind)."""
    env = STACKS[name]("human")
    rng = np.random.default_rng(0)
    try:
        out = env.reset(seed=2)
        assert len(flips) == len(scenes) == 1
        changed = False
        for k in range(1, 5):
            out = env.step(_actions(env, rng))
            assert len(flips) == len(scenes) == k + 1
            scene = scenes[-1]
            assert scene.time_s == pytest.approx(env.unwrapped.sim.time_s)
            names = [o.name for o in scene.overlays]
            assert sorted(names) == list(_layers(name))
            if "layer 1" in names:
                bars = [list(v.bars) for v in scene.overlays[names.index("layer 1")].robots]
                reported = [info["fdi"]["continuous"]["probabilities"] for info in _infos(out, env)]
                assert bars == reported
                changed |= bars != [list(v.bars) for v in scenes[-2].overlays[names.index("layer 1")].robots]
            if "layer 2" in names:
                chips = [v.chips[0][0] for v in scene.overlays[names.index("layer 2")].robots]
                assert chips == [f"sonar: {info['fdi']['cooperative']['sonar']['status']}" for info in _infos(out, env)]
        if "layer 1" in _layers(name):
            assert changed  # the probabilities moved, so a frame a step behind would have failed above
        window = pygame.display.get_surface()
        width = WIDTH_PX + (panel_px(WIDTH_PX) if _layers(name) else 0)
        assert window is not None and window.get_size() == (width, WIDTH_PX)
        assert env.render() is None  # by hand: one more frame
        assert len(flips) == 6
    finally:
        env.close()
    assert not pygame.display.get_init()
    env.close()


@pytest.mark.parametrize("name", ["parallel, cooperative inside continuous", "gym team, continuous inside cooperative"])
def test_rgb_array_draws_only_on_render(name, scenes):
    env = STACKS[name]("rgb_array")
    rng = np.random.default_rng(0)
    env.reset(seed=1)
    for _ in range(3):
        env.step(_actions(env, rng))
    assert scenes == []
    frame = env.render()
    assert len(scenes) == 1 and frame.shape == (WIDTH_PX, WIDTH_PX + panel_px(WIDTH_PX), 3)
    env.close()
    env.close()


@pytest.mark.parametrize("name", STACKS)
def test_no_render_mode_does_no_rendering_work(name, monkeypatch):
    def boom(self):
        raise AssertionError("rendering work with render_mode=None")

    for target in (_Rendering, ContinuousLayer, CooperativeLayer):
        monkeypatch.setattr(target, "_scene" if target is _Rendering else "overlay", boom)
    monkeypatch.setattr(Renderer, "__init__", boom)
    env = STACKS[name](None)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(3):
        env.step(_actions(env, rng))
    env.close()


def _fdi_episode(mode, steps=40):
    """Both layers on: robot_1's wheel sticks while it drives, robots 0 and 2 meet; the trace of every step."""
    env = ContinuousFDI(CooperativeFDI(coopfdi_env.parallel_env(render_mode=mode, max_cycles=steps)), probe="auto")
    faults = [
        {"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 0.5},
        {"agent": "robot_2", "fault": "compass_offset", "onset_s": 0.0, "magnitude": 5.0},
    ]
    trace, frames = [env.reset(seed=7, options={"faults": faults})], []
    sim = env.unwrapped.sim
    sim.teleport(meeting_poses(np.random.default_rng(1), (0, 2), 0.18, sim.arena, sim.robot, layout=sim.layout))
    actions = {"robot_0": np.zeros(2, np.float32), "robot_1": np.full(2, 0.6, np.float32)}
    actions["robot_2"] = actions["robot_0"]
    while env.agents:
        trace.append(env.step(actions))
        if mode == "rgb_array":
            frames.append(env.render())
    env.close()
    return trace, frames


def test_rendering_changes_nothing(no_wait):
    from helpers.envs import same

    plain, _ = _fdi_episode(None)
    rendered, frames = _fdi_episode("rgb_array")
    assert same(rendered, plain)
    assert len(frames) == 40 and not np.array_equal(frames[0], frames[-1])
    assert same(_fdi_episode("human")[0], plain)
    # the episode exercised both layers: layer 1 probed robot_1, layer 2 tested robots 0 and 2
    final = plain[-1][-1]
    assert final["robot_1"]["fdi"]["continuous"]["probe"] != "idle"
    assert final["robot_0"]["fdi"]["cooperative"]["compass"]["status"] == "suspect"


def test_meeting_in_progress_is_a_link(scenes):
    env = ContinuousFDI(CooperativeFDI(coopfdi_env.parallel_env(render_mode="rgb_array", noise="paper_layer2")))
    env.reset(seed=5, options={"faults": []})
    sim = env.unwrapped.sim
    sim.teleport(meeting_poses(np.random.default_rng(0), (0, 1), 0.18, sim.arena, sim.robot, layout=sim.layout))
    rest = {a: np.zeros(2, np.float32) for a in env.agents}
    env.step(rest)
    env.step(rest)
    diag = find_diagnoser(env)
    assert diag.active_meetings == ((0, 1, 2),)
    env.render()
    layer2 = next(o for o in scenes[-1].overlays if o.name == "layer 2")
    assert layer2.links == (LinkView(0, 1, f"meeting 2/{diag.n_readings}"),)
    assert ("meeting robot_1", "info") in layer2.robots[0].chips
    for _ in range(diag.n_readings):
        env.step(rest)
    env.render()
    layer2 = next(o for o in scenes[-1].overlays if o.name == "layer 2")
    assert layer2.links == () and layer2.robots[0].chips[:2] == (("sonar: ok", "good"), ("compass: ok", "good"))
    env.close()


@pytest.mark.parametrize("mode", ["rgb_array", "human"])
def test_env_pickles_and_deep_copies_after_render(mode, no_wait):
    env = coopfdi_env.parallel_env(render_mode=mode)
    env.reset(seed=1)
    env.step({a: np.full(2, 0.5, np.float32) for a in env.agents})
    first = env.render()
    for clone in (pickle.loads(pickle.dumps(env)), copy.deepcopy(env)):
        again = clone.render()
        if mode == "rgb_array":
            np.testing.assert_array_equal(again, first)
        else:
            assert again is None and first is None
        clone.close()
        clone.close()
    env.close()


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_fdi_stack_copies_after_render_and_draws_its_own_layers(how, scenes):
    env = ContinuousFDI(CooperativeFDI(coopfdi_env.parallel_env(render_mode="rgb_array")), probe="auto")
    env.reset(seed=3)
    env.render()
    clone = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    actions = {a: np.array([0.6, -0.2], np.float32) for a in env.agents}
    for _ in range(5):
        env.step(actions)
        clone.step(actions)
    np.testing.assert_array_equal(clone.render(), env.render())
    assert [o.name for o in scenes[-1].overlays] == ["layer 2", "layer 1"]
    assert clone.unwrapped._overlay_sources == (clone.env.layer, clone.layer)  # the copy's core draws its layers
    env.close()
    clone.close()


# ---------------------------------------------------------------- the option layer: the task's frames


@pytest.mark.parametrize("mode", ["rgb_array", "human"])
def test_the_option_layer_draws_the_task_frames(mode, flips, scenes):
    """ParallelTeamOptions draws what the task env driven by hand draws (tests.helpers.hand_options): the same
    scenes, FDI panels included, one per reset and per control step in ``"human"`` mode, and the
    same pixels by ``render()``."""
    from coopfdi_env.task.options import EXCITE, MEET, ParallelTeamOptions

    from helpers.hand_options import HandOptions

    env, hand = ParallelTeamOptions(render_mode=mode, max_cycles=40), HandOptions(render_mode=mode, max_cycles=40)
    faults = {"faults": [{"agent": "robot_1", "fault": "right_wheel_stuck", "onset_s": 0.5}]}
    try:
        mine, theirs = [], []
        for e, out in ((env, mine), (hand, theirs)):
            start = len(scenes)
            e.reset(seed=6, options=faults)
            frames = [e.render() if e is env else e.task.render()]
            for _ in range(3):
                e.step({"robot_0": MEET, "robot_1": EXCITE, "robot_2": MEET + 1})
                frames.append(e.render() if e is env else e.task.render())
            out.append((scenes[start:], frames))
        (a_scenes, a_frames), (b_scenes, b_frames) = mine[0], theirs[0]
        assert a_scenes == b_scenes and [o.name for o in a_scenes[-1].overlays] == ["layer 2", "layer 1"]
        if mode == "human":
            assert len(a_scenes) == 1 + 3 * 10 + 4 and len(flips) == 2 * len(a_scenes)  # by hand: 4 more each
            assert all(f is None for f in a_frames)
        else:
            assert all(x.tobytes() == y.tobytes() for x, y in zip(a_frames, b_frames)) and len(a_frames) == 4
    finally:
        env.close()
        hand.task.close()
