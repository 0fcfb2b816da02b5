"""Sensors: the front range fan (batched ray casting) and the wheel encoders."""

from __future__ import annotations

import math

import numpy as np

from diffdrive_env.config import EncoderConfig, RangeSensorConfig
from diffdrive_env.sim.draws import GeneratorDraws
from diffdrive_env.sim.raycast import EdgeTable, cast_many, cast_with, kernel_arrays

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the kernel runs uncompiled
    numba = None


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
    """The ray directions [rad] in the robot frame, right to left (0 = straight ahead): the
    configured ``ray_angles``, or a fan evenly spread over the field of view."""
    if cfg.ray_angles is not None:
        return np.array(cfg.ray_angles)
    fov, n = cfg.field_of_view, cfg.num_rays
    if n == 1:
        return np.zeros(1)
    if fov >= 2 * math.pi:  # a full circle: the first and last ray would coincide
        return -math.pi + 2 * math.pi * np.arange(n) / n
    return np.linspace(-fov / 2, fov / 2, n)


_NO_DRAWS = np.zeros((1, 0))


def draw_range_noise(
    cfg: RangeSensorConfig,
    rngs: list[np.random.Generator],
    n: int,
    draws: GeneratorDraws | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The draws of one reading of B sensors with n rays: standard normals (B, n) of the
    range noise, then uniforms (B, n) of the dropout, sensor b's from ``rngs[b]`` in that
    order, written in place (the draws and the generator's state after them are those of
    ``rng.normal(0, std, n)`` and ``rng.random(n)``); an array with no columns for a noise or
    dropout that is off (nothing drawn for it). With ``draws`` (the caller's, kept across
    steps) several sensors' draws are made in one compiled pass, the same bits."""
    noisy, dropping = cfg.range_noise_std > 0, cfg.dropout > 0
    if len(rngs) == 1:  # one sensor (the single env): the same draws, fewer calls
        rng = rngs[0]
        normals = rng.standard_normal((1, n)) if noisy else _NO_DRAWS
        return normals, rng.random((1, n)) if dropping else _NO_DRAWS
    normals = np.empty((len(rngs), n if noisy else 0))
    uniforms = np.empty((len(rngs), n if dropping else 0))
    if (noisy or dropping) and draws is not None and draws.fill(rngs, normals, uniforms):
        return normals, uniforms
    for b, rng in enumerate(rngs):
        if noisy:
            rng.standard_normal(out=normals[b])
        if dropping:
            rng.random(out=uniforms[b])
    return normals, uniforms


def _noise_kernel(dist, normals, uniforms, std, min_range, max_range, dropout):  # pragma: no cover
    """The measured distances, in place: plus the noise (if drawn), clipped to the sensor's
    range, then max_range where a uniform is under the dropout (if drawn). The noise is
    0 + std z, numpy's ``normal(0, std)`` from the standard normal z, to the bit."""
    for b in range(dist.shape[0]):
        for r in range(dist.shape[1]):
            d = dist[b, r]
            if normals.shape[1]:
                d = min(max(d + (0.0 + std * normals[b, r]), min_range), max_range)
            if uniforms.shape[1] and uniforms[b, r] < dropout:
                d = max_range
            dist[b, r] = d


_apply_noise = (
    _noise_kernel if numba is None else numba.njit(cache=True, nogil=True)(_noise_kernel)
)


def apply_range_noise(
    dist: np.ndarray, draws: tuple[np.ndarray, np.ndarray], cfg: RangeSensorConfig
) -> np.ndarray:
    """Measured distances [m] of B sensors, in place: the casts ``dist`` (B, n) with
    ``draw_range_noise``'s draws applied."""
    _apply_noise(dist, *draws, cfg.range_noise_std, cfg.min_range, cfg.max_range, cfg.dropout)
    return dist


def add_noise_many(
    dist: np.ndarray,
    cfg: RangeSensorConfig,
    rngs: list[np.random.Generator],
    draws: GeneratorDraws | None = None,
) -> np.ndarray:
    """Measured distances [m] of B sensors, in place: the casts ``dist`` (B, n) plus noise and
    dropout, sensor b's drawn from ``rngs[b]`` (normals, then uniforms, n of each; with
    ``draws``, in one compiled pass)."""
    return apply_range_noise(dist, draw_range_noise(cfg, rngs, dist.shape[1], draws), cfg)


def add_reading_noise(
    dist: np.ndarray, cfg: RangeSensorConfig, rng: np.random.Generator
) -> np.ndarray:
    """Measured distances [m] of one sensor: the cast plus noise and dropout drawn from rng."""
    return add_noise_many(dist[None, :], cfg, [rng])[0]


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
        # The sensor's (px, py, cos, sin) as the batch of one the cast takes, written in place.
        self._state = np.zeros(4)
        self._views = tuple(self._state[i : i + 1] for i in range(4))
        self._kernel = kernel_arrays(self._table, self._rays)  # None: the numpy cast

    def origin(self, x: float, y: float, theta: float) -> tuple[float, float]:
        """World position of the sensor for the robot pose (x, y, theta)."""
        return x + self.offset * math.cos(theta), y + self.offset * math.sin(theta)

    def cast(self, x: float, y: float, theta: float) -> np.ndarray:
        """Noise-free distances [m] along each ray, max_range where nothing is hit."""
        c, s = math.cos(theta), math.sin(theta)
        state = self._state
        state[0], state[1], state[2], state[3] = x + self.offset * c, y + self.offset * s, c, s
        if self._kernel is None:
            args = (*self._views, self._inv_max, self.cfg.min_range)
            dist = cast_many(self._table, self._rays, *args)
        else:
            dist = np.empty((1, len(self.angles)))
            cast_with(self._kernel, *self._views, self._inv_max, self.cfg.min_range, dist)
        return dist[0]

    def read(self, x: float, y: float, theta: float, rng: np.random.Generator) -> np.ndarray:
        """Measured distances [m]: the cast plus noise and dropout drawn from rng."""
        return add_reading_noise(self.cast(x, y, theta), self.cfg, rng)


def _count_kernel(angles, last, scale, dt, counts, measured):  # pragma: no cover - compiled
    """Counts (floor of angle x scale; scale 0: the exact angles) and measured speeds of every
    wheel, ``last`` moved on to the angles counted now."""
    for i in range(angles.shape[0]):
        for w in range(2):
            if scale > 0:
                counted = math.floor(angles[i, w] * scale)
                counts[i, w] = counted
                now = counted / scale
            else:
                now = angles[i, w]
            measured[i, w] = (now - last[i, w]) / dt
            last[i, w] = now


_count = _count_kernel if numba is None else numba.njit(cache=True, nogil=True)(_count_kernel)


class Encoders:
    """Incremental encoders on both wheels of ``num_envs`` robots.

    Counts are the floor of wheel angle x ticks_per_rev / 2 pi; the measured speed is the tick
    difference over the control period (so quantization shows), plus optional Gaussian noise
    (robot ``i``'s standard deviation ``noise_std[i]``, drawn from its own generator).
    ``ticks_per_rev = 0`` means ideal: the exact angle difference over the period.
    """

    def __init__(self, cfg: EncoderConfig, num_envs: int = 1):
        self.cfg = cfg
        self._scale = cfg.ticks_per_rev / (2 * math.pi)
        self.last = np.zeros((num_envs, 2))  # [rad] counted angles at the last measurement
        self.counts = np.zeros((num_envs, 2), dtype=np.int64)  # cumulative ticks
        self.noise_std = np.full(num_envs, cfg.encoder_noise_std)
        self._noisy = bool((self.noise_std > 0).any())

    @property
    def ticks(self) -> tuple[int, int]:
        """Robot 0's cumulative (left, right) ticks."""
        return int(self.counts[0, 0]), int(self.counts[0, 1])

    def reset(self, i: int = 0, noise_std: float | None = None) -> None:
        """Start counting robot ``i`` from wheel angles of zero."""
        self.last[i] = 0.0
        self.counts[i] = 0
        if noise_std is not None:
            self.noise_std[i] = noise_std
            self._noisy = bool((self.noise_std > 0).any())

    def measure_many(
        self, angles: np.ndarray, dt: float, rngs: list, stepped: np.ndarray
    ) -> np.ndarray:
        """(N, 2) measured wheel speeds [rad/s] over the period that just ended, from the wheel
        angles (N, 2); only the robots ``stepped`` draw their noise."""
        measured = np.empty_like(self.last)
        _count(angles, self.last, self._scale, dt, self.counts, measured)
        if self._noisy:
            for i in np.flatnonzero((self.noise_std > 0) & stepped).tolist():
                measured[i] += rngs[i].normal(0.0, self.noise_std[i], 2)
        return measured

    def measure(
        self, angle_l: float, angle_r: float, dt: float, rng: np.random.Generator
    ) -> tuple[float, float]:
        """Robot 0's measured (left, right) wheel speeds [rad/s] (a single robot's encoders)."""
        angles = np.array([[angle_l, angle_r]])
        measured = self.measure_many(angles, dt, [rng], np.ones(1, dtype=bool))
        return float(measured[0, 0]), float(measured[0, 1])
