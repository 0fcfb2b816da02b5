"""Many rooms in one pymunk space: N robots stepped together, each in its own copy of its scene.

Room ``i`` sits at its own offset on a grid, far enough from the others that nothing of one
room can touch another; robots never collide with robots (collision categories). All robots
share one Chipmunk solve per substep, and the per-substep work of the single ``Robot.drive``
(motor force limits, rolling directions, wheel speeds, and the split traction model's friction
limits) is one compiled loop over all robots (``native.drive_batch_split``, or
``native.drive_batch`` for the pivot model). Where that cannot run, the same is done without
it: for the split model each robot's ``Robot.split_substep`` in turn (the single robot's Python
loop); for the pivot model as numpy over all robots, with body state read and written in bulk
through ``pymunk.batch`` and the four constraint parameters a robot's motors and traction need
per substep set one call at a time.

Bit for bit per room. The arithmetic is the single robot's, in the same order (numpy float64
``+ - * /``, ``minimum``, ``abs``, ``cos`` and ``sin`` give the same bits as Python's floats and
``math``; the tests check that on the machine they run on), and rooms do not interact in the
solver: they share no body, and impulses into the static body change nothing. What is left is
the order of a robot's own constraints and contacts:

- constraints: Chipmunk removes a constraint by moving the last one into its slot, which
  would reorder another robot's; after a room is rebuilt all constraints are re-added room by
  room, in the order each robot added them.
- contacts: where a robot touches two shapes at once, the broad phase decides which the solver
  takes first. With more than one room the space uses a spatial hash, which lists a room's
  shapes in the same order whatever the other rooms hold; a single room keeps Chipmunk's
  default tree, like ``World``, so that a batch of one equals the single environment exactly.

So room ``i``'s rollout does not depend on what the other rooms do. Rooms other than room 0
compute in coordinates shifted by their offset, so they equal a single environment with the
same seed to rounding (about 1e-14 m), not bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as pbatch

from diffdrive_env.config import EnvConfig
from diffdrive_env.sim import chipmunk as cp
from diffdrive_env.sim import native
from diffdrive_env.sim.fleet import FloorPatch
from diffdrive_env.sim.robot import ROBOT_COLLISION_TYPE, Robot
from diffdrive_env.sim.scenes import Scene, wall_boxes
from diffdrive_env.sim.sensors import arena_edges, polygon_edges
from diffdrive_env.sim.world import OBSTACLE_COLLISION_TYPE, add_static, make_space

ROOM_SPACING = 10.0  # [m] between room centres: a 6.4 m room with walls, and a margin
_FIELDS = (
    pbatch.BodyFields.ANGLE
    | pbatch.BodyFields.POSITION
    | pbatch.BodyFields.VELOCITY
    | pbatch.BodyFields.ANGULAR_VELOCITY
)  # records [angle, x, y, vx, vy, w]
_SET_MOVE = pbatch.BodyFields.ANGLE | pbatch.BodyFields.VELOCITY  # [angle, vx, vy]
_SET_ALL = _SET_MOVE | pbatch.BodyFields.POSITION  # [angle, x, y, vx, vy]
_SWEEP = pymunk.ShapeFilter(mask=0)  # a query filter no shape passes


def room_offsets(count: int) -> np.ndarray:
    """(count, 2) room centres [m] on a square grid, room 0 at the origin."""
    side = math.ceil(math.sqrt(count))
    index = np.arange(count)
    return np.stack([index % side, index // side], axis=1) * ROOM_SPACING


def hash_buckets(count: int) -> int:
    """Buckets of the many-room spatial hash, 4 a room (0: a single room keeps the tree).

    Chipmunk clears the dynamic table every substep, so buckets cost time too. Measured once
    at N = 64 (a loaded machine, so roughly): 2 m cells with 4 buckets a room stepped about as
    fast as Chipmunk's tree, 0.5 m cells with 64 buckets a room about twice as slow."""
    return 0 if count == 1 else 4 * count + 101


class Room:
    """One room's content for its current episode: robot, obstacles, floor, sensor edges."""

    def __init__(
        self,
        cfg: EnvConfig,
        scene: Scene,
        floor: tuple[FloorPatch, ...],
        robot: Robot,
        shapes: list[pymunk.Shape],
        edges: tuple[np.ndarray, np.ndarray],
    ):
        self.cfg = cfg
        self.scene = scene
        self.floor = floor
        self.robot = robot
        self.shapes = shapes
        self.edges = edges


class RoomContacts:
    """Each room's running robot contacts, from Chipmunk's begin/separate callbacks.

    An object of its own (as ``world.ContactCounter``), so that the space's callbacks do not
    hold the ``BatchWorld``, which holds the space.
    """

    def __init__(self, count: int):
        self.slot_of_shape: dict[pymunk.Shape, int] = {}
        self.contacts = np.zeros(count, dtype=np.int64)
        self.touched = np.zeros(count, dtype=bool)

    def begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        slot = self.slot_of_shape.get(arbiter.shapes[0])
        if slot is not None:
            self.contacts[slot] += 1
            self.touched[slot] = True

    def separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        slot = self.slot_of_shape.get(arbiter.shapes[0])
        if slot is not None:
            self.contacts[slot] -= 1


class BatchWorld:
    """N rooms, one robot each, stepped one control period at a time.

    Args:
        count: number of rooms.
        dt: control period [s].
        substeps: physics steps per control period.
        traction_model: ``SimConfig.traction_model``, the same for every room.
        iterations: of Chipmunk's solve (``config.solver_iterations``), the same for every room.
    """

    def __init__(
        self,
        count: int,
        dt: float,
        substeps: int,
        traction_model: str,
        iterations: int,
    ):
        self.count = count
        self.traction_model = traction_model
        self.iterations = iterations
        self._split = traction_model == "split"
        self.h = dt / substeps
        self.substeps = substeps
        self.offsets = room_offsets(count)
        self.rooms: list[Room | None] = [None] * count
        self.space: pymunk.Space | None = None  # every room's, built by build_many
        self._indexed = False  # stepping needs a finished build_many
        self._native: tuple[np.ndarray, np.ndarray] | None = None
        self._walls: list[list[pymunk.Shape]] = []
        # The same objects as the callbacks' (changed in place only).
        self._watch = RoomContacts(count)
        self._slot_of_shape = self._watch.slot_of_shape
        self.contacts = self._watch.contacts
        self._touched = self._watch.touched
        # Reused for every read and write: each pymunk.batch.Buffer() mallocs native arrays that
        # pymunk never frees (a fresh one per substep leaked ~150 bytes a substep).
        self._buffer = pbatch.Buffer()
        # One write buffer per field set, bound once to its own array (a read into a buffer bound
        # to a numpy array would realloc numpy's memory, so reads and writes never share one).
        self._writers: dict[pbatch.BodyFields, tuple[pbatch.Buffer, np.ndarray]] = {}
        # What the substeps carry over, one row per robot: its Robot's state (wheel speeds
        # [rad/s] and angles [rad] (left, right), rolling angle, last spin, then the motor and
        # friction limits the split traction model carries; native.drive_batch reads the first
        # six).
        self._state = np.zeros((count, 14))
        self.omega = self._state[:, 0:2]  # [rad/s] wheel speeds
        self.wheel_angle = self._state[:, 2:4]  # [rad] what the encoders count
        self._rolling = self._state[:, 4]
        self._last_spin = self._state[:, 5]
        # Per robot, nominal order (left, right): actual radii, half track, motor gains.
        self._radius = np.ones((count, 2))
        self._half_track = np.ones(count)
        self._gain = np.zeros((count, 2))
        self._tmax = np.zeros((count, 2))
        if count > 1:
            self._new_space()

    # -- building rooms ----------------------------------------------------------------------
    def _new_space(self) -> None:
        self.space = make_space(hash_buckets(self.count), self.iterations)
        self.space.on_collision(
            ROBOT_COLLISION_TYPE,
            OBSTACLE_COLLISION_TYPE,
            begin=self._watch.begin,
            separate=self._watch.separate,
        )
        cp.unlink_handlers(self.space)
        # A many-room space keeps its walls for good; a single room is rebuilt whole per
        # episode, as World is (the tree's order depends on what was added and removed).
        self._walls = [
            add_static(self.space, wall_boxes(), tuple(o)) if self.count > 1 else []
            for o in self.offsets
        ]

    def build(
        self,
        slot: int,
        cfg: EnvConfig,
        scene: Scene,
        floor: tuple[FloorPatch, ...],
        start: tuple[float, float, float],
    ) -> None:
        """Replace room ``slot``'s episode by a new one (its start pose already checked)."""
        self.build_many([(slot, cfg, scene, floor, start)])

    def build_many(self, episodes: list[tuple]) -> None:
        """Replace the episodes of several rooms, then restore the canonical solver order.

        Until it has finished, the world cannot be stepped: a rebuild an error broke off (a
        KeyboardInterrupt, say) leaves rooms removed and the substeps' C addresses stale."""
        self._indexed = False
        self._native = None
        if self.count == 1:
            self._slot_of_shape.clear()
            self.rooms[0] = None
            self._new_space()
        for slot, cfg, scene, floor, start in episodes:
            self._remove(slot)
            ox, oy = self.offsets[slot]
            if self.count == 1:  # World's order: walls, then obstacles
                shapes = add_static(self.space, [*wall_boxes(), *scene.obstacles])
            else:
                shapes = add_static(self.space, list(scene.obstacles), (ox, oy))
            # The robot's floor patches stay in its room's frame: traction looks them up there.
            pose = (start[0] + ox, start[1] + oy, start[2])
            robot = Robot(self.space, cfg.robot, pose, floor, self.traction_model)
            robot.set_physics_step(self.h)
            self._slot_of_shape[robot.shape] = slot
            edges = arena_edges_with(scene)
            self.rooms[slot] = Room(cfg, scene, floor, robot, shapes, edges)
            self.contacts[slot] = 0
            self._state[slot] = robot._state  # at rest, rolling along the start heading
            self._radius[slot] = (robot.radius_l, robot.radius_r)
            self._half_track[slot] = robot.actual_track / 2
            (gl, tl), (gr, tr) = robot.motor_loops(self.h)
            self._gain[slot] = (gl, gr)
            self._tmax[slot] = (tl, tr)
        if self.count > 1:
            self._reorder_constraints()
        else:  # a single room's space holds one episode, as World's
            cp.release_at_end(self.space)
        self._index()

    def _remove(self, slot: int) -> None:
        room = self.rooms[slot]
        if room is None or self.count == 1:
            return
        robot = room.robot
        space = self.space
        area = room.shapes[0].bb if room.shapes else None
        for shape in room.shapes[1:]:
            area = area.merge(shape.bb)
        space.remove(*room.shapes)
        if area is not None:
            # Chipmunk's spatial hash drops a removed shape's cell entries only when a query
            # passes that cell; cells the next robot never reaches kept them (~200 bytes an
            # episode). A query that accepts nothing sweeps them now; the live
            # entries keep their order, so the solver's contact order does not change.
            space.bb_query(area, _SWEEP)
        cp.forget_static_shapes(space, room.shapes)
        space.remove(robot.shape)
        space.remove(*robot.constraints)
        space.remove(robot.chassis, *robot.wheels, *robot.grounds)
        cp.drop_removed_shapes(space)
        cp.release_handles([*room.shapes, robot.shape, *robot.constraints, robot.chassis])
        cp.release_handles([*robot.wheels, *robot.grounds])
        self._slot_of_shape.pop(robot.shape, None)
        self.rooms[slot] = None

    def _reorder_constraints(self) -> None:
        """Re-add every constraint room by room, each robot's in the order it added them."""
        constraints = [c for room in self.rooms if room is not None for c in room.robot.constraints]
        cp.readd_constraints(self.space, constraints)

    def _index(self) -> None:
        """Where each robot's bodies are in the space's body records (they move on rebuilds)."""
        buf = self._buffer
        buf.clear()
        pbatch.get_space_bodies(self.space, pbatch.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        where = {int(body_id): i for i, body_id in enumerate(ids.tolist())}
        self._records = len(ids)
        robots = [room.robot for room in self.rooms]
        self._chassis_rec = np.array([where[r.chassis.id] for r in robots])
        self._wheel_rec = np.array([[where[w.id] for w in r.wheels] for r in robots])
        self._ground_rec = np.array([[where[g.id] for g in r.grounds] for r in robots])
        self._motor_ptrs = [r._motor_ptrs for r in robots]
        self._traction_ptrs = [r._traction_ptrs for r in robots]
        self._patch_slots = [i for i, r in enumerate(robots) if r.floor]
        self._indexed = True
        self._last_poses = np.zeros((self.count, 3))
        # The compiled loop's per-robot handles (the robot's, without the space) and geometry.
        self._native = None
        if native.available() and all(r.addresses is not None for r in robots):
            self._space_address = cp.handle_address(cp.space_handle(self.space))
            pointers = np.stack([r.addresses[[0, *range(2, len(r.addresses))]] for r in robots])
            geometry = np.column_stack(
                [self._radius, self._half_track, self._gain[:, 0], self._tmax[:, 0]]
                + [self._gain[:, 1], self._tmax[:, 1]]
            )
            self._native = (pointers, geometry)

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._native = None  # a copy's C objects are new: the compiled loop's addresses are not
        if self.space is not None:
            cp.unlink_handlers(self.space)  # the copy's space has fresh handlers and objects
            if self.count == 1:
                cp.release_at_end(self.space)

    # -- stepping ----------------------------------------------------------------------------
    def _read(self) -> np.ndarray:
        buf = self._buffer
        buf.clear()
        pbatch.get_space_bodies(self.space, _FIELDS, buf)
        return np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(self._records, 6).copy()

    def _write(self, fields: pbatch.BodyFields, records: np.ndarray) -> None:
        """Set ``fields`` of every body from ``records`` (one row per body record)."""
        writer = self._writers.get(fields)
        if writer is None or writer[1].shape != records.shape:
            store = np.empty(records.shape)
            buf = pbatch.Buffer() if writer is None else writer[0]
            buf.set_float_buf(store)
            writer = self._writers[fields] = (buf, store)
        buf, store = writer
        store[...] = records
        pbatch.set_space_bodies(self.space, fields, buf)

    def step(self, cmd: np.ndarray) -> np.ndarray:
        """One control period with wheel speed commands ``cmd`` (N, 2) [rad/s].

        Returns (N,) bool: whether each robot touched anything during the period. The same
        substeps as ``Robot.drive``, for all robots at once: compiled (``native.drive_batch_split``
        or ``native.drive_batch``) where ``native.available()``, else in Python and numpy (the
        same bits).
        """
        if not self._indexed:
            raise RuntimeError(
                "the batch world's last rebuild did not finish (an error broke it off): reset "
                "every env before stepping"
            )
        if np.shape(cmd) != (self.count, 2):
            raise ValueError(f"cmd must have shape ({self.count}, 2), got {np.shape(cmd)}")
        self._touched[:] = self.contacts > 0
        if self._native is None:
            if self._split:
                self._step_split_in_python(np.asarray(cmd, dtype=np.float64))
            else:
                self._step_in_numpy(cmd)
        else:
            self._update_traction()
            pointers, geometry = self._native
            drive = native.drive_batch_split if self._split else native.drive_batch
            drive(
                native.functions(), self._space_address, pointers, geometry, self._state,
                np.ascontiguousarray(cmd, dtype=np.float64), self.h, self.substeps,
                self.offsets, self._last_poses,
            )  # fmt: skip
        return self._touched | (self.contacts > 0)

    def _update_traction(self) -> None:
        """The friction limits of the robots on floor patches, from the patches under them."""
        for slot in self._patch_slots:
            robot = self.rooms[slot].robot
            robot.update_traction(tuple(self.offsets[slot]))
            if self._split:  # the split model's substeps read them from the state
                self._state[slot, 12:14] = robot._state[12:14]

    def _step_split_in_python(self, cmd: np.ndarray) -> None:
        """``step``'s substeps for the split traction model without the compiled loop: each
        robot's ``Robot.split_substep`` (the single robot's arithmetic), one solve for all."""
        h = self.h
        robots = [room.robot for room in self.rooms]
        self._update_traction()
        states = self._state.tolist()
        cmds = cmd.tolist()
        get_velocity, space_ptr = cp.body_get_velocity, cp.space_handle(self.space)
        for robot in robots:
            robot.recentre()
        for _ in range(self.substeps):
            rolls = [
                robot.split_substep(state, cl, cr, h)
                for robot, state, (cl, cr) in zip(robots, states, cmds)
            ]
            cp.space_step(space_ptr, h)
            for robot, state, (c, s) in zip(robots, states, rolls):
                wheel_l, wheel_r = robot._wheel_ptrs
                vel = get_velocity(wheel_l)
                state[0] = (vel.x * c + vel.y * s) / robot.radius_l
                vel = get_velocity(wheel_r)
                state[1] = (vel.x * c + vel.y * s) / robot.radius_r
        self._state[:] = states
        self._last_poses = self.poses()

    def _step_in_numpy(self, cmd: np.ndarray) -> None:
        """``step``'s substeps in numpy over all robots, with bulk reads and writes through
        ``pymunk.batch``: what ``native.drive_batch`` compiles."""
        h = self.h
        radius, half_track = self._radius, self._half_track
        rl, rr = radius[:, 0], radius[:, 1]
        gain_l, gain_r = self._gain[:, 0], self._gain[:, 1]
        tmax_l, tmax_r = self._tmax[:, 0], self._tmax[:, 1]
        cmd_l, cmd_r = cmd[:, 0], cmd[:, 1]
        wl, wr = self.omega[:, 0].copy(), self.omega[:, 1].copy()
        al, ar = self.wheel_angle[:, 0].copy(), self.wheel_angle[:, 1].copy()
        last_spin = self._last_spin
        ci = self._chassis_rec
        wli, wri = self._wheel_rec[:, 0], self._wheel_rec[:, 1]
        gli, gri = self._ground_rec[:, 0], self._ground_rec[:, 1]
        set_max_force, set_anchor = cp.constraint_set_max_force, cp.pivot_joint_set_anchor_b
        space_step, space_ptr = cp.space_step, cp.space_handle(self.space)
        motors, traction = self._motor_ptrs, self._traction_ptrs

        rec = self._read()
        # Re-centre the force-free bodies on the chassis once a period (see Robot.drive).
        centre = rec[ci, 1:3]
        rec[wli, 1:3] = centre
        rec[wri, 1:3] = centre
        rec[gli, 1:3] = centre
        rec[gri, 1:3] = centre
        self._update_traction()
        vl, vr = cmd_l * rl, cmd_r * rr
        rolling = self._rolling
        for k in range(self.substeps):
            al += wl * h
            ar += wr * h
            force_l = np.minimum(np.abs(gain_l * (cmd_l - wl)), tmax_l) / rl
            force_r = np.minimum(np.abs(gain_r * (cmd_r - wr)), tmax_r) / rr
            spin = rec[ci, 5]
            ahead = (spin - 0.5 * last_spin) * h
            last_spin = spin
            rolling = rec[ci, 0] + spin * h + ahead
            c, s = np.cos(rolling), np.sin(rolling)
            anchor_x = -np.sin(ahead) * half_track
            anchor_y = np.cos(ahead) * half_track
            for (m_l, m_r), (t_l, t_r), f_l, f_r, ax, ay in zip(
                motors,
                traction,
                force_l.tolist(),
                force_r.tolist(),
                anchor_x.tolist(),
                anchor_y.tolist(),
            ):
                set_max_force(m_l, f_l)
                set_max_force(m_r, f_r)
                set_anchor(t_l, (ax, ay))
                set_anchor(t_r, (-ax, -ay))
            rec[gli, 0] = rolling
            rec[gri, 0] = rolling
            rec[gli, 3] = vl * c
            rec[gli, 4] = vl * s
            rec[gri, 3] = vr * c
            rec[gri, 4] = vr * s
            if k == 0:
                self._write(_SET_ALL, rec[:, :5])
            else:
                self._write(_SET_MOVE, rec[:, [0, 3, 4]])
            space_step(space_ptr, h)
            rec = self._read()
            wl = (rec[wli, 3] * c + rec[wli, 4] * s) / rl
            wr = (rec[wri, 3] * c + rec[wri, 4] * s) / rr
        self.omega[:, 0], self.omega[:, 1] = wl, wr
        self.wheel_angle[:, 0], self.wheel_angle[:, 1] = al, ar
        self._rolling[:], self._last_spin[:] = rolling, last_spin
        self._last_poses = self._poses_from(rec[ci])

    def poses(self) -> np.ndarray:
        """(N, 3) true [x, y, theta] of each axle midpoint in its room's frame, theta wrapped."""
        rec = self._read()
        return self._poses_from(rec[self._chassis_rec])

    def _poses_from(self, chassis: np.ndarray) -> np.ndarray:
        """Poses from the chassis' records (rows [angle, x, y, ...])."""
        pose = np.empty((self.count, 3))
        pose[:, 0] = chassis[:, 1] - self.offsets[:, 0]
        pose[:, 1] = chassis[:, 2] - self.offsets[:, 1]
        a = np.fmod(chassis[:, 0] + math.pi, 2 * math.pi)
        a = np.where(a <= 0, a + 2 * math.pi, a)
        pose[:, 2] = a - math.pi
        return pose

    def last_poses(self) -> np.ndarray:
        """The poses after the last ``step`` (no extra read): a fresh (N, 3) array."""
        return self._last_poses.copy()


def arena_edges_with(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The sensor's edges of a room in its own frame: walls, then the scene's obstacles."""
    from diffdrive_env.sim.scenes import ARENA_BOUNDS

    edges = arena_edges(ARENA_BOUNDS)
    if scene.obstacles:
        obstacle_edges = polygon_edges(list(scene.obstacles))
        edges = tuple(np.concatenate(pair) for pair in zip(edges, obstacle_edges))
    return edges
