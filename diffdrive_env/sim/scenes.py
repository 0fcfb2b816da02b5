"""Obstacle scenes inside the walled 6 m x 6 m arena.

A scene is pure geometry: convex obstacle polygons and a start pose. The world turns it into
pymunk shapes and the range sensor into segments. ``clutter`` draws from the reset's generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; the fill runs uncompiled
    numba = None

ARENA_BOUNDS = (-3.0, -3.0, 3.0, 3.0)  # [m] (xmin, ymin, xmax, ymax) inside the walls
WALL_THICKNESS = 0.2  # [m]
SCENES = ("paper", "clutter", "empty")


@dataclass(frozen=True)
class Scene:
    """Convex obstacles (each a (k, 2) array of counter-clockwise vertices [m]) and a start."""

    name: str
    obstacles: tuple[np.ndarray, ...]
    start_pose: tuple[float, float, float]


def box(cx: float, cy: float, w: float, h: float, angle: float = 0.0) -> np.ndarray:
    """A w x h rectangle centred at (cx, cy), rotated by angle [rad]; CCW vertices."""
    corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
    c, s = math.cos(angle), math.sin(angle)
    return corners @ np.array([[c, s], [-s, c]]) + (cx, cy)


def regular_polygon(cx: float, cy: float, radius: float, sides: int = 8) -> np.ndarray:
    """A round obstacle (pillar, bin) as a regular polygon circumscribing the circle."""
    a = np.arange(sides) * 2 * math.pi / sides
    rr = radius / math.cos(math.pi / sides)
    return np.stack([cx + rr * np.cos(a), cy + rr * np.sin(a)], axis=1)


def wall_boxes() -> list[np.ndarray]:
    """The four walls, outside ARENA_BOUNDS."""
    x0, y0, x1, y1 = ARENA_BOUNDS
    t = WALL_THICKNESS
    w, h = x1 - x0 + 2 * t, y1 - y0 + 2 * t
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    return [
        box(cx, y0 - t / 2, w, t),
        box(cx, y1 + t / 2, w, t),
        box(x0 - t / 2, cy, t, h),
        box(x1 + t / 2, cy, t, h),
    ]


def paper_scene() -> Scene:
    """A fixed furnished room in the spirit of LabVIEW's robotics starter scene."""
    obstacles = (
        box(0.7, 0.8, 1.2, 0.7, 0.0),  # table
        box(0.7, 1.45, 0.35, 0.35),  # chair behind the table
        box(-2.1, 2.55, 1.5, 0.8),  # sofa against the far wall
        box(2.75, -0.5, 0.5, 2.0),  # bookshelf against the right wall
        box(-1.0, -0.6, 0.5, 0.5, math.radians(30)),  # crate
        box(1.4, -1.9, 0.7, 0.45, math.radians(-15)),  # low cabinet
        regular_polygon(-0.5, 1.6, 0.22),  # pillar
        regular_polygon(-2.4, -0.3, 0.18),  # waste bin
        box(2.2, 2.4, 0.9, 0.9, math.radians(45)),  # armchair in the corner
    )
    return Scene("paper", obstacles, (-2.2, -2.2, math.pi / 4))


def empty_scene() -> Scene:
    """Walls only; starts at the centre facing +x."""
    return Scene("empty", (), (0.0, 0.0, 0.0))


def distance_to_polygon_numpy(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each point (n, 2) to a convex CCW polygon; 0 inside (the numpy reference
    of the compiled ``_distance_to_polygon``)."""
    a = poly
    b = np.concatenate((poly[1:], poly[:1]))  # the next vertex (np.roll's values, cheaper)
    e = b - a  # (k, 2)
    ap = points[:, None, :] - a[None]  # (n, k, 2)
    t = np.minimum(np.maximum((ap * e).sum(-1) / (e * e).sum(-1), 0.0), 1.0)
    nearest = a[None] + t[..., None] * e[None]
    gap = points[:, None, :] - nearest
    d = np.sqrt((gap * gap).sum(-1)).min(axis=1)  # np.linalg.norm's own sum of squares
    inside = (e[None, :, 0] * ap[..., 1] - e[None, :, 1] * ap[..., 0] >= 0).all(axis=1)
    return np.where(inside, 0.0, d)


def _polygon_kernel(points, poly, out):  # pragma: no cover - compiled
    """``distance_to_polygon_numpy``'s arithmetic, point by point and edge by edge, in the
    same order (the same bits)."""
    k = poly.shape[0]
    for i in range(points.shape[0]):
        px, py = points[i, 0], points[i, 1]
        best = math.inf
        inside = True
        for j in range(k):
            ax, ay = poly[j, 0], poly[j, 1]
            nxt = j + 1 if j + 1 < k else 0
            ex, ey = poly[nxt, 0] - ax, poly[nxt, 1] - ay
            apx, apy = px - ax, py - ay
            t = min(max((apx * ex + apy * ey) / (ex * ex + ey * ey), 0.0), 1.0)
            gx, gy = px - (ax + t * ex), py - (ay + t * ey)
            d = math.sqrt(gx * gx + gy * gy)
            if d < best:
                best = d
            if not ex * apy - ey * apx >= 0:
                inside = False
        out[i] = 0.0 if inside else best


def _clear_kernel(cells, vertices, ends, clearance, free):  # pragma: no cover - compiled
    """``free`` (n,) off for the cells (n, 2) nearer than ``clearance`` to any polygon (their
    CCW vertices one after the other, polygon p's ending at ``ends[p]``). Only cells within a
    polygon's bounding box grown by ``clearance`` can be that near; the others are not
    measured, as in numpy."""
    start = 0
    one = np.empty(1)
    for p in range(ends.shape[0]):
        poly = vertices[start : ends[p]]
        start = ends[p]
        lo_x, lo_y = poly[:, 0].min() - clearance, poly[:, 1].min() - clearance
        hi_x, hi_y = poly[:, 0].max() + clearance, poly[:, 1].max() + clearance
        for i in range(cells.shape[0]):
            x, y = cells[i, 0], cells[i, 1]
            if free[i] and lo_x <= x <= hi_x and lo_y <= y <= hi_y:
                _polygon_kernel(cells[i : i + 1], poly, one)
                free[i] = one[0] >= clearance


if numba is None:  # pragma: no cover - numba is a dependency
    _polygon, _clear = _polygon_kernel, _clear_kernel
else:
    _polygon_kernel = numba.njit(cache=True, nogil=True)(_polygon_kernel)
    _polygon = _polygon_kernel
    _clear = numba.njit(cache=True, nogil=True)(_clear_kernel)


def _distance_to_polygon(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each point (n, 2) to a convex CCW polygon; 0 inside."""
    out = np.empty(len(points))
    points = np.ascontiguousarray(points, dtype=np.float64)
    _polygon(points, np.ascontiguousarray(poly, dtype=np.float64), out)
    return out


RANDOM_START_CLEARANCE = 0.4  # [m] from walls and obstacles: what random starts keep at least
RANDOM_START_MARGIN = 0.05  # [m] beyond a robot's bounding radius, for larger robots


def random_start_clearance(robot_radius: float) -> float:
    """How far a random start keeps from walls and obstacles [m]: 0.4 m, or the robot's
    bounding radius and 5 cm where that is more, so that no heading puts it into a wall."""
    return max(RANDOM_START_CLEARANCE, robot_radius + RANDOM_START_MARGIN)


def free_space_grid(
    obstacles: tuple[np.ndarray, ...], clearance: float, resolution: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres (h, w, 2) and a mask of cells where a disc of radius clearance fits."""
    x0, y0, x1, y1 = ARENA_BOUNDS
    xs = np.arange(x0 + resolution / 2, x1, resolution)
    ys = np.arange(y0 + resolution / 2, y1, resolution)
    centres = np.stack(np.meshgrid(xs, ys), axis=-1)
    flat = centres.reshape(-1, 2)
    free = (
        (flat[:, 0] - x0 >= clearance)
        & (x1 - flat[:, 0] >= clearance)
        & (flat[:, 1] - y0 >= clearance)
        & (y1 - flat[:, 1] >= clearance)
    )
    if obstacles:
        vertices = np.concatenate(obstacles).astype(np.float64)
        ends = np.cumsum([len(p) for p in obstacles])
        _clear(flat, vertices, ends, clearance, free)
    return centres, free.reshape(centres.shape[:2])


def _fill_kernel(free, i0, j0, reach):  # pragma: no cover - compiled
    """Mark in ``reach`` every free cell 4-connected to (i0, j0), breadth first."""
    h, w = free.shape
    queue = np.empty(h * w, np.int64)
    reach[i0, j0] = True
    queue[0], head, tail = i0 * w + j0, 0, 1
    while head < tail:
        i, j = divmod(queue[head], w)
        head += 1
        for ni, nj in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
            if 0 <= ni < h and 0 <= nj < w and free[ni, nj] and not reach[ni, nj]:
                reach[ni, nj] = True
                queue[tail] = ni * w + nj
                tail += 1


_fill = _fill_kernel if numba is None else numba.njit(cache=True, nogil=True)(_fill_kernel)


def reachable(free: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Cells of the free mask connected (4-neighbourhood) to the start cell."""
    reach = np.zeros_like(free)
    if free[start]:
        _fill(np.ascontiguousarray(free), int(start[0]), int(start[1]), reach)
    return reach


def clutter_scene(rng: np.random.Generator, robot_radius: float) -> Scene:
    """Random boxes and pillars drawn from rng, never on the start, start connected to open space.

    The start is drawn first; obstacles keep clear of it; a draw is kept only when the start's
    connected free area (for a disc of the robot's radius) is at least half of all free area.
    """
    x0, y0, x1, y1 = ARENA_BOUNDS
    margin = robot_radius + 0.2
    for _ in range(100):
        sx, sy = rng.uniform((x0 + margin, y0 + margin), (x1 - margin, y1 - margin))
        heading = float(rng.uniform(-math.pi, math.pi))
        start = np.array([[sx, sy]])
        obstacles: list[np.ndarray] = []
        wanted = int(rng.integers(8, 15))
        for _ in range(20 * wanted):
            if len(obstacles) == wanted:
                break
            cx, cy = rng.uniform((x0, y0), (x1, y1))
            if rng.random() < 0.6:
                w, h = rng.uniform(0.2, 0.7, size=2)
                poly = box(cx, cy, w, h, float(rng.uniform(0, math.pi)))
            else:
                poly = regular_polygon(cx, cy, float(rng.uniform(0.1, 0.35)))
            if _distance_to_polygon(start, poly)[0] >= robot_radius + 0.4:
                obstacles.append(poly)
        centres, free = free_space_grid(tuple(obstacles), robot_radius)
        res = centres[0, 1, 0] - centres[0, 0, 0]
        cell = (int((sy - y0) / res), int((sx - x0) / res))
        if free.sum() and reachable(free, cell).sum() >= 0.5 * free.sum():
            return Scene("clutter", tuple(obstacles), (float(sx), float(sy), heading))
    raise RuntimeError("could not draw a connected clutter scene in 100 tries")  # pragma: no cover


def build_scene(name: str, rng: np.random.Generator, robot_radius: float) -> Scene:
    """The scene called name; clutter draws its layout and start from rng."""
    if name == "paper":
        return paper_scene()
    if name == "empty":
        return empty_scene()
    if name == "clutter":
        return clutter_scene(rng, robot_radius)
    raise ValueError(f"unknown scene {name!r}; allowed: {list(SCENES)}")


def grid_distances(free: np.ndarray, source: tuple[int, int], resolution: float) -> np.ndarray:
    """Shortest path lengths [m] from the source cell to every cell through free cells, moving
    to the 8 neighbours (diagonals cost sqrt(2) cells); inf where unreachable.

    Used as the shortest path of SPL (Anderson et al. 2018) on the free-space grid.
    """
    h, w = free.shape
    dist = np.full((h + 2, w + 2), np.inf)
    inner = dist[1:-1, 1:-1]
    inner[source] = 0.0
    blocked = ~free
    steps = [(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]
    costs = [resolution * math.hypot(dy, dx) for dy, dx in steps]
    while True:
        best = inner.copy()
        for (dy, dx), cost in zip(steps, costs):
            np.minimum(best, dist[1 + dy : h + 1 + dy, 1 + dx : w + 1 + dx] + cost, out=best)
        best[blocked] = np.inf
        best[source] = 0.0
        if np.array_equal(best, inner):
            return best
        inner[...] = best
