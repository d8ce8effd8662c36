"""The two plants behind one interface (the README, *Two plants*).

``PymunkPlant`` (default): each robot is a dynamic disc. Each drive wheel is a kinematic control
body tied to the disc at the wheel's contact point by a ``PivotJoint`` with no positional bias
and a ``max_force`` equal to the wheel's friction limit (mu_tyre x its share of the weight): the
joint drives the contact point towards the wheel's rim velocity (along the heading) and stops
sideways sliding, in C, until the force needed exceeds the friction limit, and then the wheel
slips. So slip emerges: a robot pushing a wall, a robot dragging a locked wheel, a wheel on a
slippery patch. A slip fault puts the wheel on such a patch: its contact transmits only the
traction fraction of the rim speed (a slip ratio, as on a loose or slick floor) and its friction
limit is cut by the same fraction. Cutting the friction alone is not enough (it leaves the fault
invisible to layer 1: docs/layer1.md); real slips need a load that the lowered grip cannot carry.
A third joint to the static body is the caster's drag (Coulomb, ``caster_drag_coeff`` x the
caster's load). The only Python work per substep is setting two velocities per robot (the idea of
pymunk's tank example, one control body per wheel).

The kinematic plant, the ideal differential drive of the paper's Matlab setting (section 2.1),
is no space: it is ``BatchSim``'s compiled array step (:func:`coopfdi_env.sim.arrays.kinematic_step`)
with the compiled ray casts of :mod:`coopfdi_env.sim.raycast`. The wheel speeds follow the
first-order lag exactly, w' = a w + (1 - a) u with a = exp(-dt/tau); the body moves with eq. 12
at the end-of-step wheel speeds, lambda and mu applied exactly, so its phi_dot and wheel speeds
are exactly what the layer-1 Kalman bank models. It has no contact dynamics: a move that would
overlap a wall, pillar or robot is cancelled (the robot still turns on the spot), which sets
``in_collision``.

``PymunkPlant`` exposes ``pose`` (n, 3: x_m, y_m, heading_rad), ``wheel_speed`` (n, 2: the true
right and left wheel speeds, rad/s), ``in_collision`` (n,) and ``geometry`` (chipmunk's own queries, the
reference of the compiled ray casts).
"""

from __future__ import annotations

import functools

import numpy as np
import pymunk
from pymunk._chipmunk import lib as cp

from .config import ArenaParams, RobotParams
from .dynamics import motor_pole
from .world import ROBOT_COLLISION_TYPE, Geometry, Layout, build_space

GRAVITY_M_S2 = 9.81
PLANTS = ("pymunk", "kinematic")


class _PlantBase:
    def __init__(self, robot: RobotParams, arena: ArenaParams, dt_s: float, n_robots: int):
        self.robot, self.arena, self.dt_s, self.n = robot, arena, dt_s, n_robots
        self.pose = np.zeros((n_robots, 3))
        self.wheel_speed = np.zeros((n_robots, 2))
        self.in_collision = np.zeros(n_robots, dtype=bool)
        self.transmit = np.ones((n_robots, 2))  # traction fraction per wheel (slip faults)
        self.locked = np.zeros((n_robots, 2), dtype=bool)  # stuck wheels
        self._geometry: Geometry | None = None

    @property
    def geometry(self) -> Geometry:
        """Chipmunk's own sonar and camera queries on this space (``world.Geometry``): the reference the
        compiled ray casts (``raycast``) are tested against; the sensors read the ray casts."""
        if self._geometry is None:
            self._geometry = Geometry(self.space, self._shapes, self.robot)
        return self._geometry

    def set_faults(self, transmit: np.ndarray, locked: np.ndarray) -> None:
        """Per-wheel traction fraction and locked flags, from the faults active now."""
        self.transmit = np.array(transmit, dtype=np.float64)
        self.locked = np.array(locked, dtype=bool)

    def place(self, target: np.ndarray) -> None:
        """Move robots to ``target`` (n, 3: x_m, y_m, heading_rad), at rest, in the running episode.

        Robots whose pose is unchanged keep their motion. Takes effect at the next ``step``;
        nothing is checked here (``TeamSim.teleport`` checks the poses first).
        """
        target = np.array(target, dtype=np.float64)
        moved = [k for k in range(self.n) if not np.array_equal(target[k], self.pose[k])]
        for k in moved:
            self._put(k, *target[k])
            self.space.reindex_shapes_for_body(self.bodies[k])
            self.wheel_speed[k] = 0.0
            self.in_collision[k] = False
        self.pose = target

    def _put(self, k: int, x: float, y: float, phi: float) -> None:
        """Robot k's bodies at pose (x, y, phi), at rest (shared by ``reset`` and ``place``)."""
        body = self.bodies[k]
        body.position, body.angle = (float(x), float(y)), float(phi)

    def _shape(self, body: pymunk.Body, i: int) -> pymunk.Circle:
        shape = pymunk.Circle(body, self.robot.body_radius_m)
        shape.filter = pymunk.ShapeFilter(group=i + 1)
        shape.collision_type = ROBOT_COLLISION_TYPE
        shape.friction = 0.3
        shape.elasticity = 0.0
        return shape


class PymunkPlant(_PlantBase):
    def __init__(self, robot: RobotParams, arena: ArenaParams, dt_s: float, n_robots: int, substeps: int = 4):
        super().__init__(robot, arena, dt_s, n_robots)
        self.substeps = substeps
        self.h = dt_s / substeps
        self._pow = motor_pole(self.h, robot.motor_time_constant_s) ** np.arange(1, substeps + 1)
        weight = robot.mass_kg * GRAVITY_M_S2
        self._wheel_friction_n = robot.wheel_friction_coeff * robot.wheel_load_fraction * weight
        self._caster_drag_n = robot.caster_drag_coeff * (1 - 2 * robot.wheel_load_fraction) * weight

    def reset(self, layout: Layout, poses: np.ndarray) -> None:
        robot = self.robot
        space = build_space(self.arena, layout)
        self.space = space
        self.bodies, self.wheels, self.joints, self.casters, shapes = [], [], [], [], []
        moment = pymunk.moment_for_circle(robot.mass_kg, 0.0, robot.body_radius_m)
        b = robot.half_axle_m
        caster_local = (-0.7 * robot.body_radius_m, 0.0)
        for i, (x, y, phi) in enumerate(poses):
            body = pymunk.Body(robot.mass_kg, moment)
            shape = self._shape(body, i)
            pair, joints = [], []
            for side in (-b, b):  # right wheel at -b (to the right of the heading), left at +b
                control = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                joint = pymunk.PivotJoint(control, body, (0.0, 0.0), (0.0, side))
                joint.max_bias = 0.0  # velocity only: friction, not a positional pin
                joint.max_force = self._wheel_friction_n
                pair.append(control)
                joints.append(joint)
            # the caster's drag: a joint to a world point (set by _put) with no bias, force-limited
            caster = pymunk.PivotJoint(space.static_body, body, (0.0, 0.0), caster_local)
            caster.max_bias = 0.0
            caster.max_force = self._caster_drag_n
            self.bodies.append(body)
            self.wheels.append(pair)
            self.joints.append(joints)
            self.casters.append(caster)
            shapes.append(shape)
            self._put(i, x, y, phi)  # placed before they join the space, so it indexes them there
            space.add(body, shape)
            for control, joint in zip(pair, joints):
                space.add(control, joint)
            space.add(caster)
        self._contacts: set[frozenset] = set()
        self._touched = np.zeros(self.n, dtype=bool)
        self._robot_of = {s: i for i, s in enumerate(shapes)}
        space.on_collision(ROBOT_COLLISION_TYPE, None, begin=self._begin, separate=self._separate)
        self._bind()
        self._shapes, self._geometry = shapes, None  # chipmunk's queries, built when first asked for
        self.pose = np.array(poses, dtype=np.float64)
        self.wheel_speed = np.zeros((self.n, 2))
        self.in_collision = np.zeros(self.n, dtype=bool)
        self._joints_set = False  # new joints: set their forces
        self.set_faults(np.ones((self.n, 2)), np.zeros((self.n, 2), dtype=bool))

    def _put(self, k: int, x: float, y: float, phi: float) -> None:
        body = self.bodies[k]
        body.position, body.angle = (float(x), float(y)), float(phi)
        body.velocity, body.angular_velocity = (0.0, 0.0), 0.0
        b = self.robot.half_axle_m
        for side, control in zip((-b, b), self.wheels[k]):  # right wheel at -b, left at +b
            control.position = body.local_to_world((0.0, side))
            control.velocity = (0.0, 0.0)
        caster = self.casters[k]  # its static anchor is a world point: it moves with the robot
        caster.anchor_a = body.local_to_world(caster.anchor_b)

    def _bind(self) -> None:
        """C handles of the bodies, for the hot loop (rebuilt after unpickling)."""
        self._handles = [(b._body, w[0]._body, w[1]._body) for b, w in zip(self.bodies, self.wheels)]

    def _begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        key = frozenset(arbiter.shapes)
        self._contacts.add(key)
        for s in key:
            i = self._robot_of.get(s)
            if i is not None:
                self._touched[i] = True

    def _separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        self._contacts.discard(frozenset(arbiter.shapes))

    def set_faults(self, transmit: np.ndarray, locked: np.ndarray) -> None:
        if self._joints_set and np.array_equal(transmit, self.transmit) and np.array_equal(locked, self.locked):
            return  # the joints have these forces already (the faults change only at their onsets)
        self._joints_set = True
        super().set_faults(transmit, locked)
        self._any_locked = bool(self.locked.any())
        self._rim_per_rad = self.robot.wheel_radius_m * self.transmit  # rim speed per wheel rad/s
        for joints, fractions in zip(self.joints, self.transmit):
            for joint, fraction in zip(joints, fractions):
                joint.max_force = self._wheel_friction_n * float(fraction)

    def step(self, u: np.ndarray) -> None:
        """Advance one control interval with wheel-speed commands ``u`` (n, 2), rad/s."""
        w0 = self.wheel_speed
        # exact first-order lag at the end of each substep; a locked wheel does not turn
        speeds = u[None] + (w0 - u)[None] * self._pow[:, None, None]
        if self._any_locked:
            speeds[:, self.locked] = 0.0
        # a slipping wheel's contact moves at its traction fraction of the rim speed
        rim = (speeds * self._rim_per_rad).tolist()
        self._touched[:] = False
        # pymunk's own C functions, called directly: the property wrappers cost more (docs/batched.md)
        get_rot, set_vel = cp.cpBodyGetRotation, cp.cpBodySetVelocity
        handles, h, space = self._handles, self.h, self.space
        if space._bodies_to_check or space._add_later or space._remove_later or space._post_step_callbacks:
            step = space.step  # pymunk has checks or changes pending (a new space): its own step
        else:  # nothing for pymunk's step to do but chipmunk's (the collision callbacks change no space)
            step = functools.partial(cp.cpSpaceStep, space._space)
        for rim_s in rim:
            for (body, right, left), (v1, v2) in zip(handles, rim_s):
                rot = get_rot(body)
                cx, cy = rot.x, rot.y
                set_vel(right, (cx * v1, cy * v1))
                set_vel(left, (cx * v2, cy * v2))
            step(h)
        self.wheel_speed = speeds[-1].copy()
        get_pos, get_angle = cp.cpBodyGetPosition, cp.cpBodyGetAngle
        pose = []
        for body, _, _ in handles:
            p = get_pos(body)
            pose.append((p.x, p.y, get_angle(body)))
        self.pose = np.array(pose)
        in_contact = np.zeros(self.n, dtype=bool)
        for key in self._contacts:
            for s in key:
                i = self._robot_of.get(s)
                if i is not None:
                    in_contact[i] = True
        self.in_collision = in_contact | self._touched
