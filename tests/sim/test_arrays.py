"""``arrays.kinematic_step`` over a batch whose teams have different numbers of pillars.

The batch pads the pillars to a common count (``raycast.pillar_arrays``) and ``pillar_limits``
gives a padding entry the distance -inf, which no robot is nearer than, whatever the entry holds.
A team of such a batch must move exactly as it moves alone with its own pillars (the batch-of-one
guarantee), also when its robots push into pillars, walls and each other.
"""

import numpy as np

from coopfdi_env.sim import raycast
from coopfdi_env.sim.arrays import kinematic_step, pillar_limits
from coopfdi_env.sim.config import ArenaParams, RobotParams
from coopfdi_env.sim.dynamics import motor_pole
from coopfdi_env.sim.world import Layout, make_layout, sample_poses

ROBOT = RobotParams()
ARENA = ArenaParams(n_obstacles=6)
DT_S = 0.1
POLE = motor_pole(DT_S, ROBOT.motor_time_constant_s)


def test_a_padded_batch_moves_each_team_as_alone():
    rng = np.random.default_rng(3)
    n_env = 24
    layouts = [Layout(make_layout(ARENA, rng).obstacles[: rng.integers(7)]) for _ in range(n_env)]
    pose = np.stack([sample_poses(rng, 3, layout, ARENA, ROBOT) for layout in layouts])
    for k, layout in enumerate(layouts[: n_env // 2]):  # robot 0 right beside a pillar, facing it
        if layout.obstacles:
            x, y, r = layout.obstacles[0]
            pose[k, 0] = (x - r - ROBOT.body_radius_m - 0.005, y, 0.0)
    pillars, mask = raycast.pillar_arrays(layouts)
    pillars[~mask] = (2.0, 2.0, 5.0)  # padding that would cover the arena, were it read
    batch = pillar_limits(pillars, mask, ROBOT)
    alone = [pillar_limits(*raycast.pillar_arrays([layout]), ROBOT) for layout in layouts]
    assert batch.shape[-1] == max(len(layout.obstacles) for layout in layouts) == 6
    assert min(a.shape[-1] for a in alone) == 0
    wheel = np.zeros((n_env, 3, 2))
    blocked_total = 0
    for _ in range(40):
        u = rng.uniform(-1, 1, (n_env, 3, 2)) * ROBOT.max_wheel_speed_rad_s
        u[: n_env // 2, 0] = ROBOT.max_wheel_speed_rad_s  # straight into the pillar
        transmit = np.where(rng.random((n_env, 3, 2)) < 0.1, 0.4, 1.0)
        locked = rng.random((n_env, 3, 2)) < 0.05
        new, w, blocked = kinematic_step(pose, wheel, u, transmit, locked, POLE, ROBOT, ARENA, DT_S, batch)
        for k in range(n_env):
            one = kinematic_step(
                pose[k : k + 1], wheel[k : k + 1], u[k : k + 1], transmit[k : k + 1], locked[k : k + 1],
                POLE, ROBOT, ARENA, DT_S, alone[k],
            )  # fmt: skip
            for a, b in zip((new, w, blocked), one):
                assert a[k].tobytes() == b[0].tobytes()
        blocked_total += int(blocked.sum())
        pose, wheel = new, w
    assert blocked_total >= n_env // 2  # robots did push into the pillars (and walls, and each other)


def test_a_pymunk_batch_sees_what_chipmunk_sees():
    """Both plants read the sonar and camera through the compiled ray casts (``raycast``); on the
    poses a pymunk batch's physics reaches, also while robots push into pillars, walls and each
    other, they give the same true sonar distances, views and bearings as each team's chipmunk
    queries (``Geometry``)."""
    from coopfdi_env.sim import batched, raycast

    sim = batched.BatchSim(4, seed_mode="exact", plant="pymunk", arena=ARENA)
    sim.reset(11)
    rng = np.random.default_rng(5)
    closed, chipmunk = [], []
    for t in range(300):  # full speed ahead, spinning, or stuck in place: sonar and camera see contacts
        action = np.sign(rng.normal(size=(4, 3, 2))) if t % 60 < 40 else np.ones((4, 3, 2))
        sim.step(action)
        forms = (
            raycast.sonar(sim.pose, sim.pillars, sim.pillar_mask, sim.arena, sim.robot),
            *raycast.camera(sim.pose, sim.pillars, sim.pillar_mask, sim.robot),
        )
        geometry = [sim._plants[k].geometry for k in range(4)]
        queries = (
            np.stack([g.sonar(p) for g, p in zip(geometry, sim.pose)]),
            *(np.stack(v) for v in zip(*(g.camera(p) for g, p in zip(geometry, sim.pose)))),
        )
        closed.append(np.concatenate([np.ravel(v).astype(float) for v in forms]))
        chipmunk.append(np.concatenate([np.ravel(v).astype(float) for v in queries]))
    closed = np.stack(closed)
    assert np.array_equal(closed, np.stack(chipmunk))
    sonar = closed[:, : 4 * 3]
    assert (sonar < ROBOT.sonar_range_m).mean() > 0.2 and (closed[:, 12:48] != 0).mean() > 0.02  # things were seen
