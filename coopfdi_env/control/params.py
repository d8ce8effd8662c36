"""The meeting behaviours' settings: one :class:`MeetingParams` for ``coopfdi_env.control.approach``,
``meeting`` and ``huddle`` (each field's docstring says what it sets; the approach's module docstring
how they work together)."""

from __future__ import annotations

from dataclasses import dataclass

from coopfdi_env._checks import positive_fields
from coopfdi_env.sim.config import RobotParams

_ROBOT = RobotParams()  # the defaults below are the robot's
__all__ = ["MeetingParams"]


@dataclass(frozen=True)
class MeetingParams:
    """The behaviour's settings (units in the names; steps are control steps of 0.1 s)."""

    distance_m: float = 0.18
    """Gap to meet at, front to front, by the camera's range: near enough that the peer fills the
    sonar cone (the close-range meeting's condition: at ``cone_fill`` 0.6 a gap up to 0.20 m with
    the bearing within 1 deg), far enough that a negative sonar offset of 3 D_THs (0.15 m) still
    reads above 0. Both robots of a pair drive to it, so either closes the gap when the other
    cannot drive (a stuck wheel)."""
    distance_tol_m: float = 0.02
    """Arrived when the camera's gap is within this of ``distance_m``."""
    sizing_gap_m: float = 0.7
    """Gap to meet at while a robot of the pair has a sonar to size (see the module docstring): in
    the paper's geometry (layer 2 accepts 0.6-1.5 m for such a pair), past the task's largest
    negative offset (0.5 m) by several sonar sigmas."""
    sizing_tol_m: float = 0.04
    """Arrived at ``sizing_gap_m`` within this."""
    obstruction_m: float = 0.05
    """A partner's sonar this far below its camera's gap ranges something between the two: that
    meeting's test is void in layer 2 (``CoopParams.obstruction_margin_m``) and sizes nothing."""
    meeting_readings: int = 5
    """Readings a layer-2 test takes (the diagnoser's n_readings: 5 with the default noise): whether a
    completed meeting clipped this robot's sonar at 0 m is read over this many last steps."""
    blink_steps: int = 3
    """After a meeting at the sizing gap, with another to come, the robots turn off each other for
    this many steps: layer 2 counts one test per meeting until the pair has parted."""
    retest_steps: int = 20
    """A robot still meeting the partner of its last completed test this many steps later turns off
    it for ``blink_steps``: layer 2 counts one test per meeting until the pair has parted, and a
    fault that began since (or an offset to size) needs a new one."""
    sizing_meetings: int = 2
    """Meetings at ``sizing_gap_m`` a robot asks for once its sonar read 0 m in a close meeting:
    layer 2 sizes an offset from two consistent tests."""
    sizing_relocate_steps: int = 15
    """After a test at the sizing gap that the partner's sonar found obstructed (something beside the
    line inside the wider cone, often a pillar's edge), the robot with the sonar to size circles
    its partner this many steps (the k-th such test: k times as many; alternately either way), so
    the pair's next test looks along another line."""
    sizing_obstructed_max: int = 4
    """Obstructed tests at the sizing gap after which the robot asks no more (the team moves on;
    layer 2 keeps the upper bound of the clipped test)."""
    sizing_wait_steps: int = 30
    """A pair facing each other at ``sizing_gap_m`` (within 7.5 deg, the gap within twice
    ``sizing_tol_m``) this many steps without a completed test:
    layer 2 holds no test that far apart for it (it needs no sizing: one unclipped test sized the
    offset), so the pair asks no more and meets at ``distance_m``."""
    align_deg: float = 1.0
    """Facing the peer: |bearing| within this."""
    hold_steps: int = 30
    """Steps to hold facing an unanswering peer at least (with a ``done`` callback, plus a random part
    of half as many again): the diagnoser's n_readings (5) and room for a late peer."""
    speed: float = 0.9
    """Largest forward command, a fraction of the wheel-speed limit."""
    approach_gain: float = 1.5
    """Forward command per metre of gap error while closing in (at least 0.08, at most ``speed``).
    ``HuddlePolicy`` uses 4.0 (``coopfdi_env.control.huddle.HUDDLE_APPROACH``; what 1.5 costs over
    the last centimetres: docs/layer2_closed_loop.md)."""
    turn_gain_per_deg: float = 1.0 / 40.0
    """Turn command per degree of bearing error."""
    max_turn: float = 0.3
    """Largest turn command while facing a peer."""
    drive_within_deg: float = 15.0
    """The robot drives toward the peer only while |bearing| is within this (else it turns first)."""
    scan_steps: int = 35
    """Steps of a scanning spin (a full turn at ``scan_turn``), and a random part of half as many again."""
    lost_steps: int = 10
    """Steps the target may be out of view (holding), or out of view where the picture puts it
    (approaching), before it counts as lost."""
    approach_steps: int = 150
    """An approach that has not reached a hold by then gives the peer up (as if met)."""
    back_steps: int = 2
    """Steps backing off after a hold (the pair then separates, so the diagnoser may count it again)."""
    spin_away_steps: int = 2
    """Steps turning away after backing off."""
    scan_turn: float = 0.5
    """Turn command of the scanning spin."""
    located_steps: int = 200
    """A peer a sighting placed within this many steps is approached where it is placed (odometry
    carries the estimate meanwhile); older estimates are explored for."""
    explore_min_m: float = 0.3
    """Exploring: the scan's mean reading vector shorter than this means open space all round (the
    middle of the arena): the next leg goes the way of the longest reading, ``explore_blind_m``."""
    explore_leg_m: float = 1.5
    """Exploring: the longest drive between two scans."""
    explore_blind_m: float = 0.8
    """Exploring with a sonar not trusted: a leg this long a random way between two scans (it may
    bump into a wall or a pillar; nothing better is known)."""
    explore_stop_m: float = 0.35
    """Exploring: a leg ends when the (trusted) sonar reads less than this."""
    axis_gain: float = 3.0
    """Meeting a partner that cannot turn: the steer off its bearing per degree of the partner's
    camera bearing of this robot (which is 0 on the partner's axis)."""
    front_clear_m: float = 0.35
    """Meeting a partner that cannot turn: first to the point this far beyond the meeting gap on its
    axis (from beside or behind it, by way of its side), then in along the axis."""
    front_reach_m: float = 0.06
    """At the point on the axis within this; back out to it when at the gap but off the axis."""
    front_align_deg: float = 1.2
    """Meeting a partner that cannot turn at the close gap: arrived when the partner's camera bearing of
    this robot is within this (its sonar cone must be filled too)."""
    front_speed: float = 0.3
    """Coming in along the partner's axis: the largest forward command (room to steer onto the axis)."""
    front_reline_deg: float = 4.0
    """Coming in along the axis to the close gap: the partner's camera bearing of this robot beyond
    this, out to the axis point again (1.5 times layer 2's tolerance at the sizing gap, which is
    also the axis point there)."""
    body_radius_m: float = _ROBOT.body_radius_m
    """The robots' radius (RobotParams.body_radius_m): the camera ranges a peer's centre."""
    wheel_radius_m: float = _ROBOT.wheel_radius_m
    """The wheels' radius (RobotParams.wheel_radius_m), for odometry."""
    axle_length_m: float = _ROBOT.axle_length_m
    """The axle's length (RobotParams.axle_length_m), for a turn from the wheels."""
    dt_s: float = 0.1
    """The control step, s."""
    max_wheel_speed_rad_s: float = _ROBOT.max_wheel_speed_rad_s
    """The wheel-speed limit (RobotParams.max_wheel_speed_rad_s): a command of 1 asks for it."""
    pass_margin_m: float = 0.05
    """A nearer peer whose disc comes within this of the line to the target is in the way: the
    approach steers past it (else the robot would push it, and face it at close range: a meeting
    with the wrong peer)."""
    pass_within_m: float = 0.35
    """Nearer the target than this gap, the approach passes no peer: it faces the target (a peer that
    close beside the line cannot be got round, and the robots only need to turn)."""
    detour_deg: float = 25.0
    """The largest steer off the target's bearing when passing a peer (the camera sees +-30 deg)."""
    progress_steps: int = 40
    """Approaching a peer out of view where the picture puts it, and getting no nearer by
    ``progress_m`` in this many steps (a wall or a pillar in the way, or a wrong estimate): the
    estimate is dropped and the robot explores."""
    progress_m: float = 0.05
    """See ``progress_steps``."""
    detour_steps: int = 12
    """Steps of driving twice ``detour_deg`` off the line to a peer out of view (or to the point in
    front of a partner that cannot turn), when the sonar sees something nearer than it on the way."""

    def __post_init__(self) -> None:
        positive_fields(self)
        for name, tol in (("distance_m", "distance_tol_m"), ("sizing_gap_m", "sizing_tol_m")):
            if getattr(self, tol) >= getattr(self, name):
                raise ValueError(
                    f"MeetingParams.{tol}: expected less than {name} ({getattr(self, name)!r}), got {getattr(self, tol)!r}"
                )
