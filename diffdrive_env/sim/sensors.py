"""Sensors: the front range fan (batched ray casting) and the wheel encoders."""

from __future__ import annotations

import math

import numpy as np

from diffdrive_env.config import EncoderConfig, RangeSensorConfig


def polygon_edges(polygons: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Start points (S, 2) and edge vectors (S, 2) of every edge of the given CCW polygons.

    An edge is seen from its right-hand side (a CCW polygon's outside).
    """
    starts = np.concatenate(polygons)
    ends = np.concatenate([np.roll(p, -1, axis=0) for p in polygons])
    return starts, ends - starts


def arena_edges(bounds: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The inner faces of the arena walls, clockwise, so that they are seen from inside."""
    x0, y0, x1, y1 = bounds
    corners = np.array([[x0, y0], [x0, y1], [x1, y1], [x1, y0]])
    return corners, np.roll(corners, -1, axis=0) - corners


class RangeSensor:
    """A fan of rays cast against the static scene's edges, all at once with numpy.

    The robot never sees itself: only the static geometry (walls and obstacles) is cast against.
    A reading is the distance to the first edge hit, clipped to [min_range, max_range], with
    optional Gaussian noise; a dropped reading (probability ``dropout``) reads max_range, like a
    missing echo.
    """

    def __init__(self, cfg: RangeSensorConfig, edges: tuple[np.ndarray, np.ndarray], offset: float):
        self.cfg = cfg
        self.offset = offset  # [m] forward of the axle midpoint
        fov, n = cfg.field_of_view, cfg.num_rays
        if n == 1:
            self.angles = np.zeros(1)
        elif fov >= 2 * math.pi:  # a full circle: the first and last ray would coincide
            self.angles = -math.pi + 2 * math.pi * np.arange(n) / n
        else:
            self.angles = np.linspace(-fov / 2, fov / 2, n)
        # Ray P + t D meets edge A + u E (u in [0, 1]) at t = (AP x E) / (D x E), with
        # AP = A - P. Only an edge facing the sensor (AP x E < 0) can be hit first, and then
        # only with D x E < 0 and D x E <= AP x D <= 0, i.e. |2 AP x D - D x E| < -(D x E).
        # Both cross products are linear in D, so one matmul against static edge data gives
        # them for every ray and edge; the sensor position enters as a per-ray offset.
        starts, vectors = edges
        ax, ay = starts[:, 0], starts[:, 1]
        ex, ey = vectors[:, 0], vectors[:, 1]
        self._e_perp = np.stack([ey, -ex], axis=1)  # (S, 2): D x E = e_perp @ D
        self._u_part = np.stack([-2 * ay - ey, 2 * ax + ex], axis=1)  # 2 AP x D - D x E at P = 0
        self._k = ax * ey - ay * ex  # AP x E at P = 0
        self._rays = np.stack([np.cos(self.angles), np.sin(self.angles)])  # (2, n) robot frame
        self._inv_max = 1.0 / cfg.max_range

    def origin(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """World position of the sensor for the robot pose (x, y, theta)."""
        return x + self.offset * math.cos(theta), y + self.offset * math.sin(theta)

    def cast(self, x: float, y: float, theta: float) -> np.ndarray:
        """Noise-free distances [m] along each ray, max_range where nothing is hit."""
        c, s = math.cos(theta), math.sin(theta)
        px, py = x + self.offset * c, y + self.offset * s
        rays = np.array([[c, -s], [s, c]]) @ self._rays  # (2, n) world directions
        cross_de = self._e_perp @ rays  # (S, n)
        u_test = (self._u_part + (2 * py, -2 * px)) @ rays
        t_num = self._k - self._e_perp @ (px, py)
        inv_t_num = (t_num < 0) / t_num  # 1 / (AP x E) on edges facing the sensor, else 0
        hit = np.abs(u_test, out=u_test) < np.negative(cross_de)
        inv_t = np.multiply(cross_de, inv_t_num[:, None], out=cross_de)  # 1/t, <= 0 if missed
        inv_t *= hit
        nearest = 1.0 / np.maximum(inv_t.max(axis=0), self._inv_max)
        return np.maximum(nearest, self.cfg.min_range, out=nearest)

    def read(self, x: float, y: float, theta: float, rng: np.random.Generator) -> np.ndarray:
        """Measured distances [m]: the cast plus noise and dropout drawn from rng."""
        dist = self.cast(x, y, theta)
        cfg = self.cfg
        if cfg.range_noise_std > 0:
            dist += rng.normal(0.0, cfg.range_noise_std, dist.shape)
            np.minimum(np.maximum(dist, cfg.min_range, out=dist), cfg.max_range, out=dist)
        if cfg.dropout > 0:
            dist[rng.random(dist.shape) < cfg.dropout] = cfg.max_range
        return dist


class Encoders:
    """Incremental encoders on both wheels.

    Counts are the floor of wheel angle x ticks_per_rev / 2 pi; the measured speed is the tick
    difference over the control period (so quantization shows), plus optional Gaussian noise.
    ``ticks_per_rev = 0`` means ideal: the exact angle difference over the period.
    """

    def __init__(self, cfg: EncoderConfig):
        self.cfg = cfg
        self._scale = cfg.ticks_per_rev / (2 * math.pi)
        self._last = (0.0, 0.0)
        self.ticks = (0, 0)

    def _count(self, angle_l: float, angle_r: float) -> tuple[float, float]:
        if not self.cfg.ticks_per_rev:
            return angle_l, angle_r
        self.ticks = (math.floor(angle_l * self._scale), math.floor(angle_r * self._scale))
        return self.ticks[0] / self._scale, self.ticks[1] / self._scale

    def reset(self, angle_l: float, angle_r: float) -> None:
        """Start counting from the given wheel angles."""
        self._last = self._count(angle_l, angle_r)

    def measure(
        self, angle_l: float, angle_r: float, dt: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        """Measured (left, right) wheel speeds [rad/s] over the period that just ended."""
        now = self._count(angle_l, angle_r)
        wl = (now[0] - self._last[0]) / dt
        wr = (now[1] - self._last[1]) / dt
        self._last = now
        if self.cfg.encoder_noise_std > 0:
            nl, nr = rng.normal(0.0, self.cfg.encoder_noise_std, 2)
            wl, wr = wl + float(nl), wr + float(nr)
        return wl, wr
