"""Shortest-path distance to a goal around the obstacles, on a grid: the nav task's geodesic
progress (``DiffDriveNav-v0``'s ``progress_distance="geodesic"``).

The free space is ``scenes.free_space_grid``'s: the cells where a disc of ``clearance`` fits
between the walls and the obstacles. Dijkstra's algorithm from the goal over 16 neighbours
(the 8 adjacent cells and the 8 a knight's move away, each step its Euclidean length) gives the
distance of every free cell along free cells; a 16-neighbour grid path is at most about 2.7 %
longer than the straight line, and is the straight line along its 16 directions.

Cells outside the free space (the robot's centre reaches them: contacts push) get the distance
of the free cell beside them (up, down, left or right) plus a cell, and paths never go on from
them: the field rises one cell into the obstacles' margins and cannot cut through them. Deeper
cells, and cells the goal cannot reach, stay ``inf``. ``at`` interpolates between the free
cells around a point, and between the finite blocked ones only where no free one is finite.

This is a reward's potential, not the benchmark's path length: SPL's shortest path is
``baselines.geodesic``'s exact one.
"""

from __future__ import annotations

import functools
import heapq
import math

import numpy as np

from diffdrive_env.sim.scenes import free_space_grid

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; Dijkstra runs uncompiled
    numba = None

RESOLUTION = 0.05  # [m] cell side
# (di, dj) of the 16 neighbours; a knight's move passes the two cells it straddles, a
# diagonal the two it cuts the corner of
_MOVES = np.array(
    [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)]
    + [(1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1)],
    dtype=np.int64,
)


def _passes(di: int, dj: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """The two cells a move of (di, dj) sweeps past, as offsets from its start."""
    if abs(di) == 1 and abs(dj) == 1:
        return (di, 0), (0, dj)
    if abs(di) == 2:  # (2, 1): past (1, 0) and (1, 1)
        return (di // 2, 0), (di // 2, dj)
    if abs(dj) == 2:
        return (0, dj // 2), (di, dj // 2)
    return (di, dj), (di, dj)  # an adjacent cell passes only itself


_PASSES = np.array([_passes(int(di), int(dj)) for di, dj in _MOVES], dtype=np.int64)


def _dijkstra_kernel(free, seeds, seed_values, moves, passes, lengths, out):  # pragma: no cover
    """Fill ``out`` (inf on entry) with the distance from the seed cells along the grid."""
    h, w = free.shape
    heap = [(0.0, 0)]
    heap.pop()
    for k in range(len(seeds)):
        i, j = seeds[k, 0], seeds[k, 1]
        if seed_values[k] < out[i, j]:
            out[i, j] = seed_values[k]
            heapq.heappush(heap, (seed_values[k], i * w + j))
    while heap:
        d, cell = heapq.heappop(heap)
        i, j = cell // w, cell % w
        if d > out[i, j]:
            continue
        if not free[i, j]:  # a blocked cell ends its path: none goes on through an obstacle
            continue
        for m in range(len(moves)):
            ni, nj = i + moves[m, 0], j + moves[m, 1]
            if ni < 0 or ni >= h or nj < 0 or nj >= w:
                continue
            if free[ni, nj]:  # into free space only past a free cell of the two it sweeps
                ok = False
                for p in range(2):
                    pi, pj = i + passes[m, p, 0], j + passes[m, p, 1]
                    if free[pi, pj]:
                        ok = True
                if not ok:
                    continue
            elif m >= 4:  # into a blocked cell only from a free one beside it (no corner cut)
                continue
            nd = d + lengths[m]
            if nd < out[ni, nj]:
                out[ni, nj] = nd
                heapq.heappush(heap, (nd, ni * w + nj))


_dijkstra = (
    _dijkstra_kernel if numba is None else numba.njit(cache=True, nogil=True)(_dijkstra_kernel)
)


def _at_kernel(field, free, ox, oy, resolution, x, y):  # pragma: no cover - compiled
    """DistanceField.at's interpolation (the arena's cells start at ``(ox, oy)``)."""
    h, w = field.shape
    fy = min(max((y - oy) / resolution, 0.0), h - 1.0)
    fx = min(max((x - ox) / resolution, 0.0), w - 1.0)
    i, j = min(int(fy), h - 2), min(int(fx), w - 2)
    fy, fx = fy - i, fx - j
    for cells_free in (True, False):  # the free cells first; blocked ones where none is finite
        total = weight = 0.0
        for di in range(2):
            wy = fy if di else 1.0 - fy
            for dj in range(2):
                wx = fx if dj else 1.0 - fx
                value = field[i + di, j + dj]
                if free[i + di, j + dj] == cells_free and value < math.inf and wx * wy > 0.0:
                    total += wx * wy * value
                    weight += wx * wy
        if weight > 0.0:
            return total / weight
    return math.nan


_at = _at_kernel if numba is None else numba.njit(cache=True, nogil=True)(_at_kernel)


class DistanceField:
    """The free space of one scene for a robot of ``clearance`` [m], and distance fields on it.

    Args:
        obstacles: the scene's convex obstacles (CCW (k, 2) vertex arrays [m]).
        clearance: the radius of the disc that must fit in a free cell [m].
        resolution: the cell side [m].
    """

    def __init__(self, obstacles, clearance: float, resolution: float = RESOLUTION) -> None:
        centres, self.free = free_space_grid(tuple(obstacles), clearance, resolution)
        self.origin = tuple(centres[0, 0].tolist())  # the centre of cell (0, 0): (x, y)
        self.resolution = resolution
        self._lengths = resolution * np.hypot(_MOVES[:, 0], _MOVES[:, 1])

    @staticmethod
    def of(obstacles, clearance: float) -> DistanceField:
        """The free space of ``obstacles`` at the default resolution, kept for the scenes that
        come back (a fixed room resets to the same obstacles every episode)."""
        key = tuple(np.asarray(poly, dtype=np.float64).tobytes() for poly in obstacles)
        return _cached(key, tuple(np.asarray(p).shape[0] for p in obstacles), float(clearance))

    def to(self, goal, clear_radius: float = 0.0) -> np.ndarray:
        """The distance [m] from every cell (rows along y, columns along x) to ``goal`` (x, y):
        straight-line for the four cells around the goal and every cell within
        ``clear_radius`` of it (a disc the caller knows holds no obstacle), then along the
        grid."""
        gx, gy = float(goal[0]), float(goal[1])
        h, w = self.free.shape
        i0, j0 = self._corner(gx, gy)
        reach = math.ceil(clear_radius / self.resolution)
        rows = np.arange(max(i0 - reach, 0), min(i0 + reach + 2, h))
        cols = np.arange(max(j0 - reach, 0), min(j0 + reach + 2, w))
        cells = np.stack(np.meshgrid(rows, cols, indexing="ij"), axis=-1).reshape(-1, 2)
        values = np.hypot(
            self.origin[0] + cells[:, 1] * self.resolution - gx,
            self.origin[1] + cells[:, 0] * self.resolution - gy,
        )
        around = ((cells[:, 0] - i0) // 2 == 0) & ((cells[:, 1] - j0) // 2 == 0)
        keep = around | (values <= clear_radius)
        out = np.full(self.free.shape, np.inf)
        seeds = np.ascontiguousarray(cells[keep], dtype=np.int64)
        free = self.free.copy()
        free[seeds[:, 0], seeds[:, 1]] = True  # in sight of the goal: paths start from them
        _dijkstra(free, seeds, values[keep], _MOVES, _PASSES, self._lengths, out)
        return out

    def _corner(self, x: float, y: float) -> tuple[int, int]:
        """The (row, column) of the cell centre at or below-left of (x, y)."""
        return (
            math.floor((y - self.origin[1]) / self.resolution),
            math.floor((x - self.origin[0]) / self.resolution),
        )

    def at(self, field: np.ndarray, x: float, y: float) -> float:
        """``field`` at (x, y), interpolated bilinearly between the four cell centres around it
        (those that are finite, reweighted); ``nan`` where none is."""
        ox, oy = self.origin
        return _at(field, self.free, ox, oy, self.resolution, float(x), float(y))


@functools.lru_cache(maxsize=16)
def _cached(key: tuple[bytes, ...], sizes: tuple[int, ...], clearance: float) -> DistanceField:
    obstacles = [np.frombuffer(b, dtype=np.float64).reshape(k, 2) for b, k in zip(key, sizes)]
    return DistanceField(obstacles, clearance)
