"""The physics world: a fresh pymunk space per episode with the arena, a scene and the robot."""

from __future__ import annotations

import numpy as np
import pymunk

from diffdrive_env.config import EnvConfig, solver_iterations
from diffdrive_env.sim.chipmunk import release_at_end, unlink_handlers
from diffdrive_env.sim.fleet import FloorPatch
from diffdrive_env.sim.robot import ROBOT_COLLISION_TYPE, Robot
from diffdrive_env.sim.scenes import ARENA_BOUNDS, Scene, wall_boxes
from diffdrive_env.sim.sensors import RangeSensor, arena_edges, polygon_edges
from diffdrive_env.sim.sweep import SweptSensor

OBSTACLE_COLLISION_TYPE = 2
STATIC_CATEGORY = 0b01
SENSOR_SETBACK = 0.02  # [m] range sensor behind the front bumper
HASH_CELL = 2.0  # [m] cell of the spatial hash of a many-room space (see hash_buckets)


def make_space(hash_buckets: int, iterations: int) -> pymunk.Space:
    """An empty space with the solver settings every world uses, and ``iterations`` of
    Chipmunk's solver (``config.solver_iterations``).

    ``hash_buckets > 0`` replaces Chipmunk's default broad phase (a tree) by a spatial hash with
    that many buckets, for a space that holds many rooms (``diffdrive_env.vector``). Where a
    robot touches two shapes at once, the order in which the solver takes the two contacts comes
    from the broad phase; a hash lists one room's shapes in the same order whatever the other
    rooms hold and whenever they are rebuilt, the tree does not.
    """
    space = pymunk.Space()
    space.iterations = iterations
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

    ``iterations``: of Chipmunk's solve, ``config.solver_iterations(cfg)`` unless given (an env
    gives its own config's, which an episode's drawn robot does not change).

    Raises:
        ValueError: if the start pose puts the robot outside the arena or into an obstacle.
    """

    def __init__(
        self,
        cfg: EnvConfig,
        scene: Scene,
        start_pose: tuple[float, float, float],
        floor: tuple[FloorPatch, ...] = (),
        iterations: int | None = None,
    ):
        self.cfg = cfg
        self.scene = scene
        self.floor = floor
        if iterations is None:
            iterations = solver_iterations(cfg)
        self.space = make_space(0, iterations)
        self.walls = wall_boxes()
        add_static(self.space, [*self.walls, *scene.obstacles])

        self.robot = Robot(self.space, cfg.robot, start_pose, floor, cfg.sim.traction_model)
        self._check_start(start_pose)
        edges = arena_edges(ARENA_BOUNDS)
        if scene.obstacles:
            obstacle_edges = polygon_edges(list(scene.obstacles))
            edges = tuple(np.concatenate(pair) for pair in zip(edges, obstacle_edges))
        # Mounted SENSOR_SETBACK behind the front bumper, so it stays outside an obstacle the
        # bumper touches (contacts may overlap by up to collision_slop).
        offset = cfg.robot.chassis_length / 2 - SENSOR_SETBACK
        self.sensor: RangeSensor | SweptSensor
        if cfg.sensor.sensor_kind == "swept":
            self.sensor = SweptSensor(cfg.sensor, edges, offset, cfg.sim.dt)
        else:
            self.sensor = RangeSensor(cfg.sensor, edges, offset=offset)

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
