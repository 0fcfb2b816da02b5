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
    (name -> (N+1, 3) poses), e.g. other integration methods. Saves a PNG when ``path`` is
    given; returns the matplotlib Figure.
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
    ax.plot(true[:, 0], true[:, 1], color=TRUE_COLOR, lw=2, label="true (physics)")
    ax.plot(
        ded[:, 0],
        ded[:, 1],
        color=DEDUCED_COLOR,
        lw=1.6,
        ls="--",
        label=f"deduced ({traj.method}, {traj.source} wheel speeds)",
    )
    for name, poses in (extra or {}).items():
        ax.plot(poses[:, 0], poses[:, 1], lw=1.2, ls=":", label=name)
    hits = np.flatnonzero(traj.collision) + 1
    if len(hits):
        ax.scatter(
            true[hits, 0],
            true[hits, 1],
            s=10,
            color=CONTACT_COLOR,
            zorder=5,
            label=f"contact ({len(hits)} steps)",
        )
    ax.scatter(*true[0, :2], marker="o", s=60, color="black", zorder=6, label="start")
    ax.scatter(*true[-1, :2], marker="s", s=50, color=TRUE_COLOR, zorder=6, label="true end")
    ax.scatter(*ded[-1, :2], marker="s", s=50, color=DEDUCED_COLOR, zorder=6, label="deduced end")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if traj.bounds is not None:
        pad = 0.2
        lo_x = min(traj.bounds[0], ded[:, 0].min()) - pad
        hi_x = max(traj.bounds[2], ded[:, 0].max()) + pad
        lo_y = min(traj.bounds[1], ded[:, 1].min()) - pad
        hi_y = max(traj.bounds[3], ded[:, 1].max()) + pad
        ax.set_xlim(lo_x, hi_x)
        ax.set_ylim(lo_y, hi_y)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=3, fontsize=8)
    m = drift_summary(true, ded)
    heading = title or "True vs deduced trajectory"
    ax.set_title(
        f"{heading}\n{len(traj)} control periods, path {m['path_length_m']:.1f} m, "
        f"final drift {m['final_drift_m']:.3f} m ({m['final_drift_pct']:.2f} %), "
        f"ATE {m['ate_m']:.3f} m",
        fontsize=10,
    )

    err = position_errors(true, ded)
    ax_err.plot(traj.t, err, color=DEDUCED_COLOR, lw=1.4)
    for a, b in _contact_spans(traj.collision, traj.t):
        ax_err.axvspan(a, b, color=CONTACT_COLOR, alpha=0.25, lw=0)
    ax_err.set_xlabel("t [s]")
    ax_err.set_ylabel("position error [m]")
    ax_err.set_xlim(traj.t[0], traj.t[-1])
    ax_err.set_ylim(bottom=0)
    ax_err.grid(alpha=0.3)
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
