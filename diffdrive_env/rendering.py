"""Top-down pygame rendering. Imported lazily; reads the world, never changes physics or RNG."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import numpy as np

from diffdrive_env.sim.scenes import ARENA_BOUNDS

if TYPE_CHECKING:
    from diffdrive_env.envs.diffdrive import DiffDriveEnv

PIXELS_PER_METRE = 100
MARGIN = 0.3  # [m] around the arena, room for the walls
HEADER = 0.35  # [m] band above the arena for the legend
FLOOR = (236, 232, 222)
GRID = (220, 215, 204)
WALL = (70, 70, 78)
OBSTACLE = (150, 120, 90)
OBSTACLE_EDGE = (95, 75, 55)
RAY = (235, 120, 90)
ROBOT = (40, 90, 170)
WHEEL = (25, 25, 25)
TRUE_TRAIL = (30, 150, 60)
CONTACT = (220, 30, 30)
TEXT = (30, 30, 30)


class Renderer:
    """Draws arena, obstacles, the robot with its heading and wheels, the range rays, the true
    path and any extra trails registered with ``env.set_trail`` (the deduced path, say)."""

    def __init__(self, mode: str, fps: int):
        try:
            import pygame
        except ImportError as e:  # pragma: no cover - depends on the install
            from gymnasium.error import DependencyNotInstalled

            raise DependencyNotInstalled(
                'pygame is not installed: run `pip install "diffdrive[render]"`'
            ) from e
        self.pg = pygame
        self.mode = mode
        self.fps = fps
        x0, y0, x1, y1 = ARENA_BOUNDS
        self.origin = (x0 - MARGIN, y1 + MARGIN + HEADER)
        self.size = (
            int((x1 - x0 + 2 * MARGIN) * PIXELS_PER_METRE),
            int((y1 - y0 + 2 * MARGIN + HEADER) * PIXELS_PER_METRE),
        )
        if mode == "human":
            pygame.display.init()
            self.window = pygame.display.set_mode(self.size)
            pygame.display.set_caption("DiffDrive-v0")
            self.clock = pygame.time.Clock()
        else:
            if "SDL_VIDEODRIVER" not in os.environ:
                os.environ["SDL_VIDEODRIVER"] = "dummy"
            self.window = None
        pygame.font.init()
        self.font = pygame.font.Font(None, 22)
        self.surface = pygame.Surface(self.size)

    def to_px(self, x: float, y: float) -> tuple[int, int]:
        """World metres to pixel coordinates (y up in the world, down on screen)."""
        return (
            round((x - self.origin[0]) * PIXELS_PER_METRE),
            round((self.origin[1] - y) * PIXELS_PER_METRE),
        )

    def draw(self, env: DiffDriveEnv) -> np.ndarray | None:
        pg, surf = self.pg, self.surface
        world = env.world
        surf.fill(FLOOR)
        x0, y0, x1, y1 = ARENA_BOUNDS
        for gx in range(math.ceil(x0), math.floor(x1) + 1):
            pg.draw.line(surf, GRID, self.to_px(gx, y0), self.to_px(gx, y1))
        for gy in range(math.ceil(y0), math.floor(y1) + 1):
            pg.draw.line(surf, GRID, self.to_px(x0, gy), self.to_px(x1, gy))
        for wall in world.walls:
            pg.draw.polygon(surf, WALL, [self.to_px(*v) for v in wall])
        for poly in world.scene.obstacles:
            pts = [self.to_px(*v) for v in poly]
            pg.draw.polygon(surf, OBSTACLE, pts)
            pg.draw.polygon(surf, OBSTACLE_EDGE, pts, 2)

        robot = world.robot
        x, y, th = robot.pose
        sensor = world.sensor
        ranges = sensor.cast(x, y, th)
        sx, sy = sensor.origin(x, y, th)
        for a, r in zip(sensor.angles, ranges):
            end = (sx + r * math.cos(th + a), sy + r * math.sin(th + a))
            pg.draw.line(surf, RAY, self.to_px(sx, sy), self.to_px(*end), 1)
            if r < sensor.cfg.max_range:
                pg.draw.circle(surf, RAY, self.to_px(*end), 3)

        legend: list[tuple[str, tuple[int, int, int]]] = [("true path", TRUE_TRAIL)]
        self._polyline(env._trail, TRUE_TRAIL, 3)
        for name, (points, color) in env.trails.items():
            self._polyline(points, color, 2)
            legend.append((name, color))

        cfg = robot.cfg
        c, s = math.cos(th), math.sin(th)

        def body_pt(bx: float, by: float) -> tuple[int, int]:
            return self.to_px(x + bx * c - by * s, y + bx * s + by * c)

        hl, hw = cfg.chassis_length / 2, cfg.chassis_width / 2
        chassis = [body_pt(-hl, -hw), body_pt(hl, -hw), body_pt(hl, hw), body_pt(-hl, hw)]
        touching = world._contacts > 0
        pg.draw.polygon(surf, ROBOT, chassis)
        pg.draw.polygon(surf, CONTACT if touching else WHEEL, chassis, 3 if touching else 1)
        r = cfg.wheel_radius
        for side in (-1, 1):
            wy = side * robot.actual_track / 2
            wheel = [
                body_pt(-r, wy - 0.015),
                body_pt(r, wy - 0.015),
                body_pt(r, wy + 0.015),
                body_pt(-r, wy + 0.015),
            ]
            pg.draw.polygon(surf, WHEEL, wheel)
        pg.draw.line(surf, (255, 255, 255), body_pt(0, 0), body_pt(hl, 0), 3)
        pg.draw.circle(surf, (255, 255, 255), body_pt(0, 0), 3)

        self._legend(env, legend)
        if self.mode == "human":
            self.window.blit(surf, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)).copy()

    def _polyline(self, points: Any, color: tuple[int, int, int], width: int) -> None:
        if len(points) >= 2:
            self.pg.draw.lines(
                self.surface, color, False, [self.to_px(px, py) for px, py in points], width
            )

    def _legend(self, env: DiffDriveEnv, entries: list[tuple[str, tuple[int, int, int]]]) -> None:
        top = int(HEADER * PIXELS_PER_METRE) // 2
        x = 12
        info = f"{env.scene_name}  t = {env._steps * env._dt:5.1f} s"
        self.surface.blit(self.font.render(info, True, TEXT), (x, top - 6))
        x += 190
        for name, color in entries:
            self.pg.draw.line(self.surface, color, (x, top + 2), (x + 24, top + 2), 4)
            label = self.font.render(name, True, TEXT)
            self.surface.blit(label, (x + 30, top - 6))
            x += 40 + label.get_width()

    def close(self) -> None:
        if self.mode == "human":
            self.pg.display.quit()
