"""The simulation kernels (``coopfdi_env.sim.kernels``) run as Python under ``NUMBA_DISABLE_JIT=1`` with
the same numbers, bit for bit."""

from helpers.nojit import trace_without_jit

TRACE = """
import numpy as np
from coopfdi_env.sim.batched import BatchSim

def trace():
    # both plants' sensor model, the kinematic plant's step with blocked moves, every sensor fault
    faults = [
        [{"agent": "robot_0", "fault": "sonar_offset", "onset_s": 0.5, "magnitude": -0.3},
         {"agent": "robot_1", "fault": "compass_stuck", "onset_s": 1.0, "magnitude": 359.9},
         {"agent": "robot_2", "fault": "left_encoder_zero", "onset_s": 0.2}],
        [{"agent": "robot_0", "fault": "right_wheel_slip", "onset_s": 0.3, "magnitude": 0.4},
         {"agent": "robot_1", "fault": "sonar_stuck", "onset_s": 0.0, "magnitude": 1.5},
         {"agent": "robot_2", "fault": "compass_offset", "onset_s": 0.7, "magnitude": 5.0}],
    ]
    out = []
    for plant in ("kinematic", "pymunk"):
        sim = BatchSim(2, plant=plant, seed_mode="exact")
        out.append(sim.reset(3, options=[{"faults": f} for f in faults]).tobytes())
        rng = np.random.default_rng(7)
        for t in range(25):
            out.append(sim.step(rng.uniform(-1, 1, (2, 3, 2))).tobytes())
            out.append((sim.pose.tobytes(), sim.wheel_speed.tobytes(), sim.in_collision.tobytes()))
            if t == 12:
                sim.reset_done(np.array([True, False]))
    return out
"""


def test_the_same_bits_without_the_jit():
    got = trace_without_jit(TRACE)
    space: dict = {}
    exec(TRACE, space)
    want = space["trace"]()
    assert len(got) == len(want)
    assert got == want


TRACE_BEYOND = """
import numpy as np
from coopfdi_env.sim.batched import BatchSim

def trace():
    # incipient and intermittent faults, two faults on one robot: both plants, as TRACE
    faults = [
        [{"agent": "robot_0", "fault": "sonar_offset", "onset_s": 0.3, "magnitude": 0.07, "profile": "incipient", "ramp_s": 1.1},
         {"agent": "robot_0", "fault": "left_wheel_slip", "onset_s": 0.2, "magnitude": 0.7, "profile": "incipient", "ramp_s": 0.9},
         {"agent": "robot_1", "fault": "compass_stuck", "onset_s": 0.1, "magnitude": 12.0, "profile": "intermittent",
          "on_s": 0.3, "off_s": 0.4},
         {"agent": "robot_2", "fault": "right_wheel_stuck", "onset_s": 0.4, "profile": "intermittent", "on_s": 0.5, "off_s": 0.3}],
        [{"agent": "robot_1", "fault": "compass_offset", "onset_s": 0.0, "magnitude": -0.6, "profile": "incipient", "ramp_s": 2.0},
         {"agent": "robot_1", "fault": "right_encoder_zero", "onset_s": 0.5, "profile": "intermittent", "on_s": 0.2, "off_s": 0.2}],
    ]
    out = []
    for plant in ("kinematic", "pymunk"):
        sim = BatchSim(2, plant=plant, seed_mode="exact")
        out.append(sim.reset(3, options=[{"faults": f} for f in faults]).tobytes())
        rng = np.random.default_rng(7)
        for t in range(25):
            out.append(sim.step(rng.uniform(-1, 1, (2, 3, 2))).tobytes())
            out.append((sim.pose.tobytes(), sim.wheel_speed.tobytes(), sim.faults.levels(sim.time_s).tobytes()))
    return out
"""


def test_the_same_bits_without_the_jit_beyond_the_paper():
    got = trace_without_jit(TRACE_BEYOND)
    space: dict = {}
    exec(TRACE_BEYOND, space)
    assert got == space["trace"]()
