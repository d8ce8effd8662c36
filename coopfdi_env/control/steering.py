"""Steering after a diagnosis: a robot whose layer 1 gives one stuck wheel turns with the other.

With its turn spread over both wheels, the stuck one takes its half and the robot turns at half
the rate or less, too slowly to face a partner for a meeting (a trace: docs/layer2_closed_loop.md).
:func:`one_wheel` puts the command's turn on the working wheel alone. It reads only the robot's
own layer-1 probabilities (the task observation's ``probabilities``), never ground truth.
Used by ``agents.scripted`` (``stuck_steering``) and by the option layer
(``coopfdi_env.task.options``).
"""

from __future__ import annotations

import numpy as np

from coopfdi_env.fdi.models import BankParams

P_STUCK = BankParams().p_isolate
"""P(H3) or P(H4) above this (layer 1's isolation threshold P_IS, 0.99) counts as that wheel stuck."""


def one_wheel(wheels: np.ndarray, probabilities: np.ndarray) -> np.ndarray:
    """Wheel commands ``[right, left]`` for a robot that may have a stuck wheel: when layer 1 gives
    P(H3) (right stuck) or P(H4) (left stuck) above ``P_STUCK``, the command's turn goes on the
    other wheel alone (right stuck: left = left - right, which turns the robot as the pair would),
    its forward part is dropped (one wheel cannot drive straight); otherwise ``wheels`` unchanged."""
    right, left = float(wheels[0]), float(wheels[1])
    if probabilities[3] > P_STUCK:
        return np.array([0.0, min(max(left - right, -1.0), 1.0)], np.float32)
    if probabilities[4] > P_STUCK:
        return np.array([min(max(right - left, -1.0), 1.0), 0.0], np.float32)
    return wheels
