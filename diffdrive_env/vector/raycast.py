"""The range cast of many sensors, compiled with numba where it is installed.

The same arithmetic as ``diffdrive_env.sim.sensors.cast_fans`` (the single env's numpy cast), in
the same order and without fused multiply-adds (numba's default, no ``fastmath``), so both give
the same bits; but a loop can skip what numpy has to compute for every edge and ray: an edge
that does not face the sensor is skipped for all its rays. numba is a dependency of the
project; where it cannot be imported, the numpy cast is used, with the same results, slower.
"""

from __future__ import annotations

import numpy as np

from diffdrive_env.sim.sensors import EdgeTable, cast_fans

try:
    import numba
except ImportError:  # pragma: no cover - exercised by test_raycast_without_numba
    numba = None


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
                if abs(u) < -cross:
                    inv_t = cross * inv_t_num
                    if inv_t > best[r]:
                        best[r] = inv_t
        for r in range(n):
            nearest = 1.0 / best[r]
            out[b, r] = nearest if nearest > min_range else min_range


_compiled = None if numba is None else numba.njit(cache=True, nogil=True)(_kernel)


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
