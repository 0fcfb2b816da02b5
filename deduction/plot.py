"""Pictures: true versus deduced trajectory over the scene (the paper's Fig. 5), with the
position error over time below it. matplotlib is imported lazily."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from deduction.metrics import drift_summary, position_errors
from deduction.trajectory import Trajectory

TRUE_COLOR = "#1e9640"
DEDUCED_COLOR = "#c828c8"
CONTACT_COLOR = "#dc1e1e"
EXTRA_COLORS = ("#1f5fd6", "#e07b00", "#333333", "#17a2b8")  # for ``extra`` paths, in order
# Where the paths coincide they must all stay visible: the true path is a wide light band
# underneath; the deduced path and the ``extra`` paths are drawn with the same width and
# interleaved dashes (path i is drawn in the i-th slot of a cycle of slots), so on a common
# stretch their colours alternate along the band instead of hiding one another.
TRUE_WIDTH, PATH_WIDTH, DASH = 6.0, 1.8, 3.5  # [pt]; DASH in line widths (matplotlib scales)


def _contact_spans(collision: np.ndarray, t: np.ndarray) -> list[tuple[float, float]]:
    """(start, end) times of the runs of consecutive contact steps."""
    spans, start = [], None
    for k, c in enumerate(collision):
        if c and start is None:
            start = t[k]
        if not c and start is not None:
            spans.append((start, t[k]))
            start = None
    if start is not None:
        spans.append((start, t[len(collision)]))
    return spans


def plot_trajectory(
    traj: Trajectory,
    path: str | Path | None = None,
    title: str | None = None,
    extra: dict[str, np.ndarray] | None = None,
) -> Any:
    """Draw true vs deduced paths over the scene outline and the position error over time.

    Collisions are marked on the true path (red) and shaded in the error plot, so a reader sees
    where and why the deduced path leaves the true one. ``extra`` adds more deduced paths
    (name -> (N+1, 3) poses), e.g. other integration methods, to both plots. Where paths
    coincide all stay visible: the true path is a wide light band underneath, the deduced and
    extra paths have interleaved dashes of their own colours, and the end markers nest (square,
    ring, small marks). The title's second line adds "N control periods" unless ``title``
    already says so. Saves a PNG when ``path`` is given; returns the matplotlib Figure.

    Raises:
        ValueError: if an ``extra`` path's shape differs from the trajectory's poses.
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.patches import Polygon, Rectangle

    fig, (ax, ax_err) = plt.subplots(
        2, 1, figsize=(7.5, 10), gridspec_kw={"height_ratios": [3, 1.1]}, layout="constrained"
    )
    if traj.bounds is not None:
        x0, y0, x1, y1 = traj.bounds
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, lw=3, ec="#46464e"))
    for poly in traj.obstacles:
        ax.add_patch(Polygon(poly, closed=True, fc="#96785a", ec="#5f4b37", alpha=0.8))

    true, ded = traj.true, traj.deduced
    paths = {f"deduced ({traj.method}, {traj.source} wheel speeds)": (ded, DEDUCED_COLOR)}
    for i, (name, poses) in enumerate((extra or {}).items()):
        poses = np.asarray(poses, dtype=np.float64)
        if poses.shape != true.shape:
            raise ValueError(
                f"extra[{name!r}] must have shape {true.shape} like the trajectory's poses, "
                f"got {poses.shape}"
            )
        paths[name] = (poses, EXTRA_COLORS[i % len(EXTRA_COLORS)])
    ax.plot(
        true[:, 0],
        true[:, 1],
        color=TRUE_COLOR,
        alpha=0.4,
        lw=TRUE_WIDTH,
        solid_capstyle="round",
        solid_joinstyle="round",
        zorder=2,
        label="true (physics)",
    )
    slots = len(paths)
    for i, (name, (poses, color)) in enumerate(paths.items()):
        ax.plot(
            poses[:, 0],
            poses[:, 1],
            color=color,
            lw=PATH_WIDTH,
            linestyle=(i * DASH, (DASH, (slots - 1) * DASH)),
            dash_capstyle="butt",
            zorder=3 + i / slots,
            label=name,
        )
    hits = np.flatnonzero(traj.collision) + 1
    if len(hits):
        ax.scatter(
            true[hits, 0],
            true[hits, 1],
            s=10,
            color=CONTACT_COLOR,
            zorder=6.5,  # above the true end: a pinned robot ends where it touches
            label=f"contact ({len(hits)} steps)",
        )
    # End markers nest when the ends coincide: a large light square (true), a ring inside it
    # (deduced), small filled marks inside the ring (extra paths).
    ax.scatter(*true[0, :2], marker="o", s=70, color="black", zorder=6, label="start")
    ax.scatter(
        *true[-1, :2],
        marker="s",
        s=220,
        fc="#bfe3c8",
        ec=TRUE_COLOR,
        lw=1.5,
        zorder=6,
        label="true end",
    )
    for i, (name, (poses, color)) in enumerate(paths.items()):
        if i == 0:
            style = {"marker": "o", "s": 100, "fc": "none", "ec": color, "lw": 2.2}
        else:
            style = {"marker": "Dv^P"[(i - 1) % 4], "s": 28, "color": color, "lw": 0}
        ax.scatter(
            *poses[-1, :2],
            zorder=7 + i,
            label="deduced end" if i == 0 else f"{name} end",
            **style,
        )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if traj.bounds is not None:
        pad = 0.2
        xy = np.concatenate([true[:, :2], *(poses[:, :2] for poses, _ in paths.values())])
        lo_x = min(traj.bounds[0], xy[:, 0].min()) - pad
        hi_x = max(traj.bounds[2], xy[:, 0].max()) + pad
        lo_y = min(traj.bounds[1], xy[:, 1].min()) - pad
        hi_y = max(traj.bounds[3], xy[:, 1].max()) + pad
        ax.set_xlim(lo_x, hi_x)
        ax.set_ylim(lo_y, hi_y)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=3, fontsize=8)
    m = drift_summary(true, ded)
    heading = title or "True vs deduced trajectory"
    periods = f"{len(traj)} control periods"
    ax.set_title(
        f"{heading}\n{'' if periods in heading else periods + ', '}"
        f"path {m['path_length_m']:.1f} m, "
        f"final drift {m['final_drift_m']:.3f} m ({m['final_drift_pct']:.2f} %), "
        f"ATE {m['ate_m']:.3f} m",
        fontsize=10,
    )

    for i, (name, (poses, color)) in enumerate(paths.items()):
        ax_err.plot(
            traj.t,
            position_errors(true, poses),
            color=color,
            lw=1.4,
            ls="-" if i == 0 else (i * DASH, (DASH, (slots - 1) * DASH)),
            label=f"deduced ({traj.method})" if i == 0 else name,
        )
    for a, b in _contact_spans(traj.collision, traj.t):
        ax_err.axvspan(a, b, color=CONTACT_COLOR, alpha=0.25, lw=0)
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel("position error [m]")
    ax_err.set_xlim(traj.t[0], traj.t[-1])
    ax_err.set_ylim(bottom=0)
    ax_err.grid(alpha=0.3)
    if len(paths) > 1:
        ax_err.legend(loc="best", fontsize=8)
    if traj.collision.any():
        ax_err.text(
            0.01,
            0.92,
            "shaded: in contact with an obstacle",
            transform=ax_err.transAxes,
            fontsize=8,
            color=CONTACT_COLOR,
            va="top",
        )
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
