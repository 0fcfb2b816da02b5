"""The range cast of a batch of sensors (one for the single env, N for the batched one).

``cast_fans`` is the numpy reference; ``cast_many`` runs the same arithmetic compiled with numba,
in the same order and without fused multiply-adds (numba's default, no ``fastmath``), so both give
the same bits (tests/sim/test_raycast.py); but a loop can skip what numpy has to compute for every
edge and ray: an edge that does not face the sensor is skipped for all its rays. numba is a
dependency of the project; where it cannot be imported, the numpy cast is used, with the same
results, slower.
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; cast_fans is the same cast
    numba = None


class EdgeTable:
    """The static edges each of B sensors casts against, as (B, S) coefficient rows.

    Ray P + t D meets edge A + u E (u in [0, 1]) at t = (AP x E) / (D x E), with AP = A - P.
    Only an edge facing the sensor (AP x E < 0) can be hit first, and then only with D x E < 0
    and D x E <= AP x D <= 0, i.e. |2 AP x D - D x E| <= -(D x E): closed edges, so that a ray
    through the vertex two edges share (a corner of the arena) hits them. Both cross products are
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
    hit = np.abs(u_test, out=u_test) <= np.negative(cross_de)
    inv_t = np.multiply(cross_de, inv_t_num[:, :, None], out=cross_de)  # 1/t, <= 0 if missed
    inv_t *= hit
    nearest = 1.0 / np.maximum(inv_t.max(axis=1), inv_max)
    return np.maximum(nearest, min_range, out=nearest)


def _kernel(ex, ey, u0, u1, kk, lx, ly, px, py, c, s, inv_max, min_range, out):  # pragma: no cover
    batch, size = ex.shape
    n = lx.shape[0]
    rx = np.empty(n)
    ry = np.empty(n)
    best = np.empty(n)
    for b in range(batch):
        cb, sb, pxb, pyb = c[b], s[b], px[b], py[b]
        for r in range(n):
            rx[r] = cb * lx[r] - sb * ly[r]
            ry[r] = sb * lx[r] + cb * ly[r]
            best[r] = inv_max
        two_px, two_py = 2 * pxb, 2 * pyb
        for j in range(size):
            exj, eyj = ex[b, j], ey[b, j]
            t_num = kk[b, j] - (eyj * pxb - exj * pyb)
            if not t_num < 0:  # faces away: never hit first
                continue
            inv_t_num = 1.0 / t_num
            a0 = u0[b, j] + two_py
            a1 = u1[b, j] - two_px
            for r in range(n):
                cross = eyj * rx[r] - exj * ry[r]
                u = a0 * rx[r] + a1 * ry[r]
                if abs(u) <= -cross:
                    inv_t = cross * inv_t_num
                    if inv_t > best[r]:
                        best[r] = inv_t
        for r in range(n):
            nearest = 1.0 / best[r]
            out[b, r] = nearest if nearest > min_range else min_range


_compiled = None if numba is None else numba.njit(cache=True, nogil=True)(_kernel)


def kernel_arrays(table: EdgeTable, rays: tuple[np.ndarray, np.ndarray]) -> tuple | None:
    """The compiled cast's leading arguments for ``table`` and ``rays``, for a caller that
    casts the same table many times (``cast_with``); None where numba is missing."""
    if _compiled is None:
        return None
    return (table.ex, table.ey, table.u0, table.u1, table.k, rays[0], rays[1])


def cast_with(
    arrays: tuple,
    px: np.ndarray,
    py: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    inv_max: float,
    min_range: float,
    out: np.ndarray,
) -> None:
    """``cast_many`` compiled, into ``out`` (B, n), with ``kernel_arrays``'s arrays and
    contiguous (B,) sensor states: no checks, no copies (the single env's hot path)."""
    _compiled(*arrays, px, py, c, s, inv_max, min_range, out)


def cast_many(
    table: EdgeTable,
    rays: tuple[np.ndarray, np.ndarray],
    px: np.ndarray,
    py: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    inv_max: float,
    min_range: float,
    compiled: bool = True,
) -> np.ndarray:
    """``cast_fans``'s distances (B, n), compiled unless numba is missing or ``compiled=False``."""
    if _compiled is None or not compiled:
        return cast_fans(table, rays, px, py, c, s, inv_max, min_range)
    out = np.empty((len(px), len(rays[0])))
    _compiled(
        table.ex, table.ey, table.u0, table.u1, table.k, rays[0], rays[1],
        np.ascontiguousarray(px), np.ascontiguousarray(py), np.ascontiguousarray(c),
        np.ascontiguousarray(s), inv_max, min_range, out,
    )  # fmt: skip
    return out
