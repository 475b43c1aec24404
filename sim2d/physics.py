"""The pymunk space: static walls of a world and N robot bodies that do not collide with each other.

The robot is driven like a velocity-controlled base: before each physics substep its body velocity
is set to what the wheels command (along the chord of the arc the wheels would drive, so a free
robot follows the unicycle model exactly), and pymunk's contact solver stops it at walls (it slides
along them, friction 0, no bounce). At top
speed a control step moves the body 2.6 cm, far less than its 0.22 m radius, so it cannot tunnel
through a wall.
"""

from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as pb

from sim2d.config import RobotConfig
from sim2d.world import World

#: Collision type of robot shapes (walls keep the default 0).
ROBOT_COLLISION_TYPE = 1
#: Robots share one non-zero group, so they pass through each other (each particle's robot runs as if alone).
_ROBOT_FILTER = pymunk.ShapeFilter(group=1)
_STEP_FIELDS = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_STATE_FIELDS = pb.BodyFields.POSITION | pb.BodyFields.ANGLE


def build_static_space(world: World) -> pymunk.Space:
    """A pymunk space holding the world's walls as zero-radius static segments (no robots)."""
    space = pymunk.Space()
    space.iterations = 20
    for ax, ay, bx, by in world.segments:
        seg = pymunk.Segment(space.static_body, (float(ax), float(ay)), (float(bx), float(by)), 0.0)
        seg.friction = 0.0
        seg.elasticity = 0.0
        space.add(seg)
    return space


def _vector(x: np.ndarray | float, n: int) -> np.ndarray:
    """``x`` as a float64 vector (n,) (returned as is if it already is one)."""
    if type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (n,):
        return x
    return np.broadcast_to(np.asarray(x, dtype=float), (n,))


class RobotSpace:
    """N robot discs in one pymunk space over a world's walls, stepped together.

    Args:
        world: the world whose segments become static walls.
        poses: (N, 3) initial x, y (m) and heading (rad).
        cfg: robot dimensions, mass and control timing.
    """

    def __init__(self, world: World, poses: np.ndarray, cfg: RobotConfig) -> None:
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        self.cfg = cfg
        self.n = len(poses)
        self.space = build_static_space(world)
        self.bodies: list[pymunk.Body] = []
        moment = pymunk.moment_for_circle(cfg.mass, 0.0, cfg.radius)
        for x, y, th in poses:
            body = pymunk.Body(cfg.mass, moment)
            body.position = (float(x), float(y))
            body.angle = float(th)
            shape = pymunk.Circle(body, cfg.radius)
            shape.friction = 0.0
            shape.elasticity = 0.0
            shape.filter = _ROBOT_FILTER
            shape.collision_type = ROBOT_COLLISION_TYPE
            self.space.add(body, shape)
            self.bodies.append(body)
        # Records come back in pymunk's own body order: find the permutation once.
        buf = pb.Buffer()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, buf)
        native_ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        position_of = {int(b.id): i for i, b in enumerate(self.bodies)}
        # The static body is listed too: keep the native rows that are robots and whose robot each is.
        self._n_native = len(native_ids)
        self._rows = np.array([k for k, i in enumerate(native_ids) if int(i) in position_of], dtype=np.intp)
        self._order = np.array([position_of[int(i)] for i in native_ids if int(i) in position_of], dtype=np.intp)
        self._id_to_index = position_of
        # Flat indices into the native records: robot i's (x, y, heading) and (vx, vy, w).
        native_row = np.empty(self.n, dtype=np.intp)
        native_row[self._order] = self._rows
        state = pb.get_body_layout(_STATE_FIELDS)
        p0, a0 = state[pb.BodyFields.POSITION][0], state[pb.BodyFields.ANGLE][0]
        self._state_stride = state.float_stride
        self._state_idx = native_row[:, None] * state.float_stride + np.array([p0, p0 + 1, a0])
        vel = pb.get_body_layout(_STEP_FIELDS)
        v0, w0 = vel[pb.BodyFields.VELOCITY][0], vel[pb.BodyFields.ANGULAR_VELOCITY][0]
        self._vel_idx = native_row[:, None] * vel.float_stride + np.array([v0, v0 + 1, w0])
        # One velocity record array, exported to pymunk once and rewritten in place every substep
        # (rows of the static body stay 0).
        self._vel_rec = np.zeros(self._n_native * vel.float_stride)
        self._vel_buf = pb.Buffer()
        self._vel_buf.set_float_buf(self._vel_rec)
        self._vel = np.empty((self.n, 3))
        self._state_buf = pb.Buffer()
        self.contact = np.zeros(self.n, dtype=bool)
        self._poses = self._read_state()

    def _read_state(self) -> np.ndarray:
        self._state_buf.clear()
        pb.get_space_bodies(self.space, _STATE_FIELDS, self._state_buf)
        rec = np.frombuffer(self._state_buf.float_buf(), dtype=np.float64)
        return rec[self._state_idx]

    def state(self) -> np.ndarray:
        """Current (N, 3) poses: x, y, heading (heading not wrapped)."""
        return self._poses.copy()

    def step(self, speed: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
        """Advance one control period with per-robot forward speed (m/s) and yaw rate (rad/s).

        Returns the new (N, 3) poses. ``self.contact`` tells which robots touched a wall. The bodies
        move only through this method (their poses are read back once per call).
        """
        speed, yaw_rate = _vector(speed, self.n), _vector(yaw_rate, self.n)
        h = self.cfg.control_period / self.cfg.substeps
        contact = np.zeros(self.n, dtype=bool)
        # Contacts push along the normal through the centre of the frictionless disc, so they never
        # turn it: the heading follows the commanded yaw rate exactly and need not be read back.
        heading0 = self._poses[:, 2]
        # Over a substep the free robot moves along a circular arc; its chord points along the
        # mid-substep heading and is sinc(w h / 2) times the arc long. Driving the body straight along
        # that chord makes a free substep exact, whatever its length.
        chord = speed * np.sinc(yaw_rate * h / (2 * np.pi))  # np.sinc(x) = sin(pi x) / (pi x)
        vel = self._vel
        vel[:, 2] = yaw_rate
        for k in range(self.cfg.substeps):
            heading = heading0 + (k + 0.5) * h * yaw_rate  # mid-substep heading
            np.multiply(chord, np.cos(heading), out=vel[:, 0])
            np.multiply(chord, np.sin(heading), out=vel[:, 1])
            self._vel_rec[self._vel_idx] = vel
            pb.set_space_bodies(self.space, _STEP_FIELDS, self._vel_buf)
            self.space.step(h)
            contact |= self._touching()
        self.contact = contact
        self._poses = self._read_state()
        return self._poses.copy()

    def _touching(self) -> np.ndarray:
        buf = pb.Buffer()
        pb.get_space_arbiters(self.space, pb.ArbiterFields.BODY_A_ID | pb.ArbiterFields.BODY_B_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        out = np.zeros(self.n, dtype=bool)
        for i in ids:
            k = self._id_to_index.get(int(i))
            if k is not None:
                out[k] = True
        return out
