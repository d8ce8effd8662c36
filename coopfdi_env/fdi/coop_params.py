"""The cooperative layer's parameters (:class:`CoopParams`); the method is in :mod:`coopfdi_env.fdi.cooperative`."""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

from coopfdi_env._checks import real

from .pairwise import SAMPLE_MODES

__all__ = ["MEETING_MODES", "CoopParams"]

MEETING_MODES = ("paper", "close")


def _real(obj: str, name: str, value: Any) -> float:
    return real(value, f"{obj}.{name}")


@dataclass(frozen=True)
class CoopParams:
    """Parameters of the cooperative layer (units in the names)."""

    p_n: float = 0.9999
    """P_n of eq. 17: probability that a healthy pair passes a test."""
    threshold_sonar_m: float = 0.05
    """D_THs: largest tolerated difference of the two sonar distances, m."""
    threshold_compass_deg: float = 0.5
    """D_THc: largest tolerated deviation of the two directions from 180 deg, deg."""
    sample_count: str | int = "eq14"
    """"eq14" (eq. 14 as written), "paper" (one sensor's sigma: the paper's n) or an int >= 1."""
    max_samples: int | None = None
    """n_max: cap on n; a capped test raises its threshold by eq. 18. None: no cap."""
    bearing_tolerance_deg: float = 7.5
    """How squarely two robots must face each other to meet, |bearing| <= this, deg.

    7.5 deg is the sonar cone's half-angle (RobotParams.sonar_half_angle_deg): within it the
    peer's centre lies inside the cone, so the echo comes from the peer's nearest face and both
    sonars measure the same gap (a wider tolerance lets the cone graze the peer's flank, a
    centimetre-scale bias against a 5 cm threshold). The compass test is corrected by the
    bearings, so it does not need the robots aligned better than this."""
    meeting_range_m: float = 1.5
    """``meeting="paper"``: a meeting needs min(sonar_i, sonar_j) (and any camera distance given) <= this, m."""
    meeting: str = "paper"
    """How two robots meet: ``"paper"`` (section 4, the handshake above) or ``"close"`` (close range
    by the camera, samples voided while a third robot is in a sonar cone; the module docstring)."""
    cone_fill: float = 0.6
    """``meeting="close"``: both robots must see the peer fill their sonar cone: at the peer's centre
    distance D (the camera's range) the cone's outermost ray, |bearing| + the half-angle off the
    peer's direction, passes within ``cone_fill`` x the peer's radius of its centre,
    ``D sin(half-angle + |bearing|) <= cone_fill x body_radius_m``; then every ray meets the peer
    first unless something stands between the two robots."""
    sonar_half_angle_deg: float = 7.5
    """``meeting="close"``: the sonar cone's half-angle (RobotParams.sonar_half_angle_deg), deg."""
    body_radius_m: float = 0.10
    """``meeting="close"``: the robots' radius (RobotParams.body_radius_m), for a peer's angular size."""
    sizing_min_gap_m: float = 0.6
    """``meeting="close"``: a pair in which a sonar needs sizing (its readings were clipped at 0 m in a
    close test, so the close test could not size its offset) also meets in the paper's geometry:
    facing within ``bearing_tolerance_deg``, both cameras' gaps between this and ``meeting_range_m``,
    m (within the paper's 0.3-1.5 m, past the task's largest negative offset, 0.5 m, by five sonar
    sigmas: a nearer test would clip again). Other pairs meet only at close range."""
    obstruction_margin_m: float = 0.05
    """``meeting="close"``: a sonar test is void when both robots' sonar means lie more than this
    below their cameras' gaps: with at most one faulty sonar in the team, at least one of the two
    ranges something between the robots, and the test says nothing about either sensor, m."""
    shadow_margin_m: float = 0.2
    """``meeting="close"``: a third robot in a sonar cone voids the sample unless its gap is larger
    than the peer's by more than this (the camera's range noise, with room to spare), m."""
    consistency_sigmas: float | None = None
    """k: two offset estimates agree when |d1 - d2| <= k sigma_t sqrt 2 (m > 2: the chi-square
    test at the same rate); None: D_P, so one offset is called "stuck" with probability 1 - P_n."""
    missed_detection_prob: float = 0.02
    """Assumed chance that a faulty sensor passes a test by coincidence; weighs a pass (-ln of
    this, 3.9) against an unexplained fail (-ln(1 - P_n), 9.2). A stuck sonar agrees by chance
    when its constant lies within D_THs of the gap (about 10 % for gaps spread over a metre), a
    stuck compass about 2 D_THc / 360 deg = 0.3 %, an offset of twice the threshold almost never.
    With 0.02 a fault hypothesis survives two coincidental passes per unexplained fail, and a
    lone disagreement is taken for a false alarm once both robots have agreed three times since."""
    use_flat_readings: bool = True
    """Take a sensor whose readings within a meeting show no noise as evidence of "stuck"."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        p_n = _real(name, "p_n", self.p_n)
        if not 0.0 < p_n < 1.0:
            raise ValueError(f"{name}.p_n: expected a probability in (0, 1), got {self.p_n!r}")
        for f in (
            "threshold_sonar_m",
            "threshold_compass_deg",
            "meeting_range_m",
            "cone_fill",
            "body_radius_m",
            "sizing_min_gap_m",
            "obstruction_margin_m",
            "shadow_margin_m",
        ):
            if _real(name, f, getattr(self, f)) <= 0:
                raise ValueError(f"{name}.{f}: expected a finite value > 0, got {getattr(self, f)!r}")
        sc = self.sample_count
        if isinstance(sc, str):
            if sc not in SAMPLE_MODES:
                raise ValueError(f"{name}.sample_count: expected 'eq14', 'paper' or an int >= 1, got {sc!r}")
        elif isinstance(sc, bool) or not isinstance(sc, numbers.Integral):
            raise TypeError(f"{name}.sample_count: expected 'eq14', 'paper' or an int >= 1, got {sc!r}")
        elif sc < 1:
            raise ValueError(f"{name}.sample_count: expected 'eq14', 'paper' or an int >= 1, got {sc!r}")
        ms = self.max_samples
        if ms is not None:
            if isinstance(ms, bool) or not isinstance(ms, numbers.Integral):
                raise TypeError(f"{name}.max_samples: expected an int >= 1 or None, got {ms!r}")
            if ms < 1:
                raise ValueError(f"{name}.max_samples: expected an int >= 1 or None, got {ms!r}")
        if not isinstance(self.meeting, str) or self.meeting not in MEETING_MODES:
            raise ValueError(f"{name}.meeting: expected one of {', '.join(MEETING_MODES)}, got {self.meeting!r}")
        cone = _real(name, "sonar_half_angle_deg", self.sonar_half_angle_deg)
        if not 0.0 < cone < 90.0:
            raise ValueError(f"{name}.sonar_half_angle_deg: expected a value in (0, 90), got {cone!r}")
        tol = _real(name, "bearing_tolerance_deg", self.bearing_tolerance_deg)
        if not 0.0 < tol < 90.0:
            raise ValueError(f"{name}.bearing_tolerance_deg: expected a value in (0, 90), got {tol!r}")
        if self.consistency_sigmas is not None and _real(name, "consistency_sigmas", self.consistency_sigmas) <= 0:
            raise ValueError(
                f"{name}.consistency_sigmas: expected a value > 0 or None, got {self.consistency_sigmas!r}"
            )
        mdp = _real(name, "missed_detection_prob", self.missed_detection_prob)
        if not 0.0 < mdp < 1.0:
            raise ValueError(f"{name}.missed_detection_prob: expected a probability in (0, 1), got {mdp!r}")
        if not isinstance(self.use_flat_readings, bool):
            raise TypeError(f"{name}.use_flat_readings: expected a bool, got {self.use_flat_readings!r}")
