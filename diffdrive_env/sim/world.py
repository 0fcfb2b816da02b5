"""The physics world: a fresh pymunk space per episode with the arena, a scene and the robot."""

from __future__ import annotations

import weakref

import numpy as np
import pymunk
from pymunk._chipmunk import ffi as _ffi
from pymunk._chipmunk import lib as _lib

from diffdrive_env.config import EnvConfig
from diffdrive_env.sim.fleet import FloorPatch
from diffdrive_env.sim.robot import ROBOT_COLLISION_TYPE, Robot
from diffdrive_env.sim.scenes import ARENA_BOUNDS, Scene, wall_boxes
from diffdrive_env.sim.sensors import RangeSensor, arena_edges, polygon_edges

OBSTACLE_COLLISION_TYPE = 2
STATIC_CATEGORY = 0b01
SENSOR_SETBACK = 0.02  # [m] range sensor behind the front bumper
HASH_CELL = 2.0  # [m] cell of the spatial hash of a many-room space (see hash_buckets)


def make_space(hash_buckets: int = 0) -> pymunk.Space:
    """An empty space with the solver settings every world uses.

    ``hash_buckets > 0`` replaces Chipmunk's default broad phase (a tree) by a spatial hash with
    that many buckets, for a space that holds many rooms (``diffdrive_env.vector``). Where a
    robot touches two shapes at once, the order in which the solver takes the two contacts comes
    from the broad phase; a hash lists one room's shapes in the same order whatever the other
    rooms hold and whenever they are rebuilt, the tree does not.
    """
    space = pymunk.Space()
    space.iterations = 20
    # pymunk's defaults are for pixels: 0.1 units of allowed overlap would be 10 cm here.
    space.collision_slop = 0.0005  # [m]
    if hash_buckets:
        space.use_spatial_hash(HASH_CELL, hash_buckets)
    return space


def add_static(
    space: pymunk.Space, polygons: list[np.ndarray], offset: tuple[float, float] = (0.0, 0.0)
) -> list[pymunk.Poly]:
    """Add walls or obstacles (CCW vertex arrays [m], shifted by ``offset``) as static shapes."""
    shapes = []
    ox, oy = offset
    for poly in polygons:
        shape = pymunk.Poly(space.static_body, [(v[0] + ox, v[1] + oy) for v in poly.tolist()])
        shape.friction = 0.3
        shape.elasticity = 0.0
        shape.collision_type = OBSTACLE_COLLISION_TYPE
        shape.filter = pymunk.ShapeFilter(categories=STATIC_CATEGORY)
        shapes.append(shape)
    space.add(*shapes)
    return shapes


def release_handles(objects) -> None:
    """Let pymunk bodies, shapes and constraints no space needs any more go by reference count.

    Each keeps a cffi handle to itself as Chipmunk's user data (pymunk's way to find it again
    from C), a cycle that only a full collection frees, with the Chipmunk memory behind it: the
    batched env's rebuilt rooms kept ~12 KB an episode that way. This clears both the
    handle and the user data, so using such an object in a space again raises RuntimeError
    (cffi's from_handle on NULL) instead of reaching freed memory. Only for objects the caller
    owns and has taken out of their space, or whose space is being freed.
    """
    for obj in objects:
        if isinstance(obj, pymunk.Shape):
            _lib.cpShapeSetUserData(obj._shape, _ffi.NULL)
            obj.__dict__.pop("_h", None)
        elif isinstance(obj, pymunk.Body):
            _lib.cpBodySetUserData(obj._body, _ffi.NULL)
            obj.__dict__.pop("_data_handle", None)
        elif isinstance(obj, pymunk.Constraint):
            _lib.cpConstraintSetUserData(obj._constraint, _ffi.NULL)
            obj.__dict__.pop("_data_handle", None)


def release_at_end(space: pymunk.Space) -> None:
    """``release_handles`` of everything ``space`` holds now, when the space itself goes (for a
    space whose contents never change: a ``World``'s)."""
    objects = [*space.shapes, *space.constraints, *space.bodies, space.static_body]
    weakref.finalize(space, release_handles, objects)


def _mute(handler) -> None:
    # The space is being freed: Chipmunk calls separate for every contact it still holds.
    handler.begin = None
    handler.separate = None
    handler._handler.userData = _ffi.NULL  # and its own handle cycle, as release_handles
    handler.__dict__.pop("_userData", None)


def unlink_handlers(space: pymunk.Space) -> None:
    """Let ``space`` be freed as soon as its last reference goes, not at a full collection.

    pymunk's collision handler keeps a strong reference to its space and the space one to the
    handler, so every space with a callback is cyclic garbage: freed only when Python's cyclic
    collector next sweeps its oldest generation, which a long run reaches after hundreds of
    episodes (Chipmunk's pools are some 30 KB a space, invisible to the collector's thresholds;
    RSS grew ~5 MB over 200 episodes of the single env). Each handler gets a weak
    proxy of the space instead, and a finalizer mutes its callbacks before Chipmunk's free calls
    ``separate`` for the contacts left. Call it after every ``on_collision`` and after a copy
    (pickling rebuilds the handlers).
    """
    for handler in space._handlers.values():
        if not isinstance(handler._space, weakref.ProxyType):
            handler._space = weakref.proxy(space)
            weakref.finalize(space, _mute, handler)


class ContactCounter:
    """The robot's running contacts with walls and obstacles, from Chipmunk's begin/separate.

    An object of its own, so that the space's callbacks hold this and not the ``World`` (which
    holds the space: a cycle again). ``touched`` is set by any contact that begins.
    """

    def __init__(self) -> None:
        self.contacts = 0
        self.touched = False

    def begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self.contacts += 1
        self.touched = True

    def separate(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self.contacts -= 1


class World:
    """Arena walls, the scene's obstacles and the robot, stepped one control period at a time.

    Raises:
        ValueError: if the start pose puts the robot outside the arena or into an obstacle.
    """

    def __init__(
        self,
        cfg: EnvConfig,
        scene: Scene,
        start_pose: tuple[float, float, float],
        floor: tuple[FloorPatch, ...] = (),
    ):
        self.cfg = cfg
        self.scene = scene
        self.floor = floor
        self.space = make_space()
        self.walls = wall_boxes()
        add_static(self.space, [*self.walls, *scene.obstacles])

        self.robot = Robot(self.space, cfg.robot, start_pose, floor)
        self._check_start(start_pose)
        edges = arena_edges(ARENA_BOUNDS)
        if scene.obstacles:
            obstacle_edges = polygon_edges(list(scene.obstacles))
            edges = tuple(np.concatenate(pair) for pair in zip(edges, obstacle_edges))
        # Mounted SENSOR_SETBACK behind the front bumper, so it stays outside an obstacle the
        # bumper touches (contacts may overlap by up to collision_slop).
        self.sensor = RangeSensor(
            cfg.sensor, edges, offset=cfg.robot.chassis_length / 2 - SENSOR_SETBACK
        )

        self._contact = ContactCounter()
        self.space.on_collision(
            ROBOT_COLLISION_TYPE,
            OBSTACLE_COLLISION_TYPE,
            begin=self._contact.begin,
            separate=self._contact.separate,
        )
        unlink_handlers(self.space)
        release_at_end(self.space)
        self.substep_dt = cfg.sim.dt / cfg.sim.substeps

    def _check_start(self, pose: tuple[float, float, float]) -> None:
        x0, y0, x1, y1 = ARENA_BOUNDS
        x, y, _ = pose
        if not (x0 < x < x1 and y0 < y < y1):
            raise ValueError(f"start_pose {list(pose)} is outside the arena {ARENA_BOUNDS}")
        hits = self.space.shape_query(self.robot.shape)
        if hits:
            raise ValueError(
                f"start_pose {list(pose)} puts the robot into an obstacle or a wall "
                f"(overlap {max(-p.contact_point_set.points[0].distance for p in hits):.3f} m)"
            )

    @property
    def contacts(self) -> int:
        """Contacts running now (what the renderer draws)."""
        return self._contact.contacts

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        unlink_handlers(self.space)  # the copy's space has fresh handlers and objects
        release_at_end(self.space)

    def step(self, cmd_l: float, cmd_r: float) -> bool:
        """Run one control period with wheel speed commands [rad/s]; True if anything touched."""
        contact = self._contact
        contact.touched = contact.contacts > 0
        self.robot.drive(cmd_l, cmd_r, self.substep_dt, self.cfg.sim.substeps)
        return contact.touched or contact.contacts > 0
