"""Chipmunk's own geometry of a scene, the reference the compiled ray casts are compared with."""

import numpy as np
import pymunk

from coopfdi_env.sim.config import ArenaParams, RobotParams
from coopfdi_env.sim.world import Geometry, Layout, build_space


def chipmunk_geometry(arena: ArenaParams, layout: Layout, poses: np.ndarray, robot: RobotParams) -> Geometry:
    """pymunk's geometry of ``poses`` (n, 3): the arena's space and one kinematic disc per robot."""
    space = build_space(arena, layout)
    shapes = []
    for i, (x, y, phi) in enumerate(np.asarray(poses).tolist()):
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        body.position, body.angle = (x, y), phi
        shape = pymunk.Circle(body, robot.body_radius_m)
        shape.filter = pymunk.ShapeFilter(group=i + 1)
        space.add(body, shape)
        shapes.append(shape)
    return Geometry(space, shapes, robot)
