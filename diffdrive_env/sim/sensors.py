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


def fan_angles(cfg: RangeSensorConfig) -> np.ndarray:
    """The ray directions [rad] in the robot frame, right to left (0 = straight ahead)."""
    fov, n = cfg.field_of_view, cfg.num_rays
    if n == 1:
        return np.zeros(1)
    if fov >= 2 * math.pi:  # a full circle: the first and last ray would coincide
        return -math.pi + 2 * math.pi * np.arange(n) / n
    return np.linspace(-fov / 2, fov / 2, n)


class EdgeTable:
    """The static edges each of B sensors casts against, as (B, S) coefficient rows.

    Ray P + t D meets edge A + u E (u in [0, 1]) at t = (AP x E) / (D x E), with AP = A - P.
    Only an edge facing the sensor (AP x E < 0) can be hit first, and then only with D x E < 0
    and D x E <= AP x D <= 0, i.e. |2 AP x D - D x E| < -(D x E). Both cross products are
    linear in D, so they are products of per-edge coefficients and the ray components; the
    sensor position enters as a per-edge offset. Row b holds sensor b's own scene (a batch of
    robots each in its own room), padded with edges that never face any sensor, so the cost
    grows with the edges of one scene, not of every scene.
    """

    # A padding edge far away, pointing -x along y = 1e6: it faces away from every sensor in
    # the arena (AP x E > 0), so it is never hit and never divides by zero.
    _PAD = (1e6, 1e6, -1.0, 0.0)

    def __init__(self, batch: int, size: int):
        self.size = size
        self.ex = np.empty((batch, size))
        self.ey = np.empty((batch, size))
        self.u0 = np.empty((batch, size))
        self.u1 = np.empty((batch, size))
        self.k = np.empty((batch, size))
        for row in range(batch):
            self.set_row(row, (np.empty((0, 2)), np.empty((0, 2))))

    def set_row(self, row: int, edges: tuple[np.ndarray, np.ndarray]) -> None:
        """Put one sensor's edges (starts (S, 2), vectors (S, 2)) into row ``row``."""
        starts, vectors = edges
        count = len(starts)
        if count > self.size:
            raise ValueError(f"{count} edges do not fit an edge table of {self.size}")
        pad = self.size - count
        ax = np.concatenate([starts[:, 0], np.full(pad, self._PAD[0])])
        ay = np.concatenate([starts[:, 1], np.full(pad, self._PAD[1])])
        ex = np.concatenate([vectors[:, 0], np.full(pad, self._PAD[2])])
        ey = np.concatenate([vectors[:, 1], np.full(pad, self._PAD[3])])
        self.ex[row], self.ey[row] = ex, ey
        self.u0[row] = -2 * ay - ey  # 2 AP x D - D x E at P = 0, coefficient of D.x
        self.u1[row] = 2 * ax + ex  # ... and of D.y
        self.k[row] = ax * ey - ay * ex  # AP x E at P = 0


def cast_fans(
    table: EdgeTable,
    rays: tuple[np.ndarray, np.ndarray],
    px: np.ndarray,
    py: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    inv_max: float,
    min_range: float,
) -> np.ndarray:
    """Noise-free distances (B, n) along each sensor's fan, max range where nothing is hit.

    ``px, py`` are the sensors' positions and ``c, s`` the cosine and sine of their headings,
    each (B,); ``rays`` the fan's (cos, sin) in the robot frame. Elementwise arithmetic only
    (no matrix products), so that a batch of one and a batch of many give the same bits.
    """
    lx, ly = rays
    c, s = c[:, None], s[:, None]
    rx = c * lx - s * ly  # (B, n) world ray directions
    ry = s * lx + c * ly
    rx, ry = rx[:, None, :], ry[:, None, :]
    ex, ey = table.ex, table.ey
    px, py = px[:, None], py[:, None]
    cross_de = ey[:, :, None] * rx  # D x E, (B, S, n)
    cross_de -= ex[:, :, None] * ry
    u_test = (table.u0 + 2 * py)[:, :, None] * rx
    u_test += (table.u1 - 2 * px)[:, :, None] * ry
    t_num = table.k - (ey * px - ex * py)  # AP x E, (B, S)
    inv_t_num = (t_num < 0) / t_num  # 1 / (AP x E) on edges facing the sensor, else 0
    hit = np.abs(u_test, out=u_test) < np.negative(cross_de)
    inv_t = np.multiply(cross_de, inv_t_num[:, :, None], out=cross_de)  # 1/t, <= 0 if missed
    inv_t *= hit
    nearest = 1.0 / np.maximum(inv_t.max(axis=1), inv_max)
    return np.maximum(nearest, min_range, out=nearest)


def add_reading_noise(
    dist: np.ndarray, cfg: RangeSensorConfig, rng: np.random.Generator
) -> np.ndarray:
    """Measured distances [m] of one sensor: the cast plus noise and dropout drawn from rng."""
    if cfg.range_noise_std > 0:
        dist += rng.normal(0.0, cfg.range_noise_std, dist.shape)
        np.minimum(np.maximum(dist, cfg.min_range, out=dist), cfg.max_range, out=dist)
    if cfg.dropout > 0:
        dist[rng.random(dist.shape) < cfg.dropout] = cfg.max_range
    return dist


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
        self.angles = fan_angles(cfg)
        self._rays = (np.cos(self.angles), np.sin(self.angles))
        self._table = EdgeTable(1, len(edges[0]))
        self._table.set_row(0, edges)
        self._inv_max = 1.0 / cfg.max_range

    def origin(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """World position of the sensor for the robot pose (x, y, theta)."""
        return x + self.offset * math.cos(theta), y + self.offset * math.sin(theta)

    def cast(self, x: float, y: float, theta: float) -> np.ndarray:
        """Noise-free distances [m] along each ray, max_range where nothing is hit."""
        c, s = math.cos(theta), math.sin(theta)
        px, py = x + self.offset * c, y + self.offset * s
        one = np.array
        dist = cast_fans(
            self._table,
            self._rays,
            one((px,)),
            one((py,)),
            one((c,)),
            one((s,)),
            self._inv_max,
            self.cfg.min_range,
        )
        return dist[0]

    def read(self, x: float, y: float, theta: float, rng: np.random.Generator) -> np.ndarray:
        """Measured distances [m]: the cast plus noise and dropout drawn from rng."""
        return add_reading_noise(self.cast(x, y, theta), self.cfg, rng)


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
