"""The ``Trajectory`` record of one episode: true and deduced poses with the wheel data."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Trajectory:
    """One episode as numpy arrays (N steps).

    Attributes:
        t: (N+1,) simulated time [s].
        true: (N+1, 3) true poses [x, y, theta] from physics.
        deduced: (N+1, 3) poses deduced from the wheel speeds.
        wheel_speeds: (N, 2) measured (left, right) wheel speeds [rad/s].
        wheel_speeds_cmd: (N, 2) commanded wheel speeds [rad/s].
        collision: (N,) contact during each step.
        wheel_radius: (left, right) radii the deduction used [m].
        track_width: track width the deduction used [m].
        method: the integration method.
        source: ``measured`` or ``commanded`` wheel speeds.
        bounds: arena (xmin, ymin, xmax, ymax) for pictures, if known.
        obstacles: obstacle polygons for pictures, if known.
    """

    t: np.ndarray
    true: np.ndarray
    deduced: np.ndarray
    wheel_speeds: np.ndarray
    wheel_speeds_cmd: np.ndarray
    collision: np.ndarray
    wheel_radius: tuple[float, float] = (0.05, 0.05)
    track_width: float = 0.2
    method: str = "paper"
    source: str = "measured"
    bounds: tuple[float, float, float, float] | None = None
    obstacles: tuple[np.ndarray, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        n = len(self.wheel_speeds)
        shapes = {
            "t": (self.t.shape, (n + 1,)),
            "true": (self.true.shape, (n + 1, 3)),
            "deduced": (self.deduced.shape, (n + 1, 3)),
            "wheel_speeds": (self.wheel_speeds.shape, (n, 2)),
            "wheel_speeds_cmd": (self.wheel_speeds_cmd.shape, (n, 2)),
            "collision": (self.collision.shape, (n,)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise ValueError(f"Trajectory.{name} must have shape {want}, got {got}")

    def __len__(self) -> int:
        return len(self.wheel_speeds)

    @property
    def dt(self) -> np.ndarray:
        """(N,) length of each step [s]."""
        return np.diff(self.t)

    def save(self, path: str | Path) -> None:
        """Write to a compressed .npz file (``Trajectory.load`` reads it back)."""
        arrays: dict[str, Any] = {
            k: getattr(self, k)
            for k in ("t", "true", "deduced", "wheel_speeds", "wheel_speeds_cmd", "collision")
        }
        meta = {
            "wheel_radius": np.array(self.wheel_radius),
            "track_width": np.array(self.track_width),
            "method": np.array(self.method),
            "source": np.array(self.source),
        }
        if self.bounds is not None:
            meta["bounds"] = np.array(self.bounds)
        obstacles = {f"obstacle_{i}": p for i, p in enumerate(self.obstacles)}
        np.savez_compressed(path, **arrays, **meta, **obstacles)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by ``save``."""
        with np.load(path) as data:
            obstacles = tuple(
                data[k]
                for k in sorted(
                    (k for k in data if k.startswith("obstacle_")),
                    key=lambda k: int(k.split("_")[1]),
                )
            )
            return cls(
                t=data["t"],
                true=data["true"],
                deduced=data["deduced"],
                wheel_speeds=data["wheel_speeds"],
                wheel_speeds_cmd=data["wheel_speeds_cmd"],
                collision=data["collision"],
                wheel_radius=tuple(float(r) for r in data["wheel_radius"]),
                track_width=float(data["track_width"]),
                method=str(data["method"]),
                source=str(data["source"]),
                bounds=tuple(float(b) for b in data["bounds"]) if "bounds" in data else None,
                obstacles=obstacles,
            )
