"""The ``Trajectory`` record of one episode: true and deduced poses with the wheel data."""

from __future__ import annotations

import re
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from deduction.kinematics import check_method, check_source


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
        for name in _ARRAYS:
            value = getattr(self, name)
            if not isinstance(value, np.ndarray):
                raise ValueError(
                    f"Trajectory.{name} must be a numpy array, got a {type(value).__name__}"
                )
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
        # what the analyses read as a mask and as time (0/1 ints would index, not mask)
        if self.collision.dtype != np.bool_:
            raise ValueError(
                f"Trajectory.collision must be a bool array, got dtype {self.collision.dtype}"
            )
        bad = np.flatnonzero(~np.isfinite(self.t[1:]) | ~(np.diff(self.t) > 0)) + 1
        if not np.isfinite(self.t[0]) or len(bad):
            k = int(bad[0]) if len(bad) else 0
            raise ValueError(
                f"Trajectory.t must be finite and increasing: t[{k}] is {float(self.t[k])!r}"
                + (f" after t[{k - 1}] = {float(self.t[k - 1])!r}" if k else "")
            )
        check_method(self.method)
        check_source(self.source)

    def __len__(self) -> int:
        return len(self.wheel_speeds)

    @property
    def dt(self) -> np.ndarray:
        """(N,) length of each step [s]."""
        return np.diff(self.t)

    def save(self, path: str | Path) -> None:
        """Write to a compressed .npz archive at exactly ``path`` (no suffix added: numpy's
        savez would write ``run.traj.npz`` for ``run.traj``); ``Trajectory.load`` reads it."""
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
        with open(path, "wb") as f:
            np.savez_compressed(f, **arrays, **meta, **obstacles)

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by ``save``.

        Raises:
            ValueError: naming the file, if it is not an ``.npz`` archive (a text file, a
                pickle: nothing is ever unpickled), a key is missing or unknown, an array has
                the wrong shape or dtype, ``method`` or ``source`` is unknown, or a time, pose
                or wheel speed is not finite.
        """
        if not Path(path).is_file():
            what = "is not a file" if Path(path).exists() else "no such file"
            raise ValueError(f"{path}: {what} (a Trajectory file is written by save)")
        if not zipfile.is_zipfile(path):
            raise ValueError(
                f"{path}: not a Trajectory file (an .npz archive written by Trajectory.save)"
            )
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (ValueError, OSError, zipfile.BadZipFile, EOFError, zlib.error) as e:
            raise ValueError(f"{path}: not a readable Trajectory file: {e}") from None
        try:
            return cls(**_fields(arrays))
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None


_ARRAYS = ("t", "true", "deduced", "wheel_speeds", "wheel_speeds_cmd", "collision")
_META = ("wheel_radius", "track_width", "method", "source")
_OBSTACLE = re.compile(r"obstacle_(0|[1-9][0-9]*)")


def _fields(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The keyword arguments of ``Trajectory`` from a saved file's arrays, each checked."""
    missing = [k for k in (*_ARRAYS, *_META) if k not in arrays]
    unknown = sorted(
        k
        for k in arrays
        if k not in (*_ARRAYS, *_META, "bounds") and _OBSTACLE.fullmatch(k) is None
    )
    if missing or unknown:
        raise ValueError(
            f"not a Trajectory file: missing keys {missing}, unknown keys {unknown}; a file of "
            f"Trajectory.save has {list(_ARRAYS + _META)}, optionally 'bounds' and "
            "'obstacle_0', 'obstacle_1', ..."
        )
    for name in _ARRAYS[:5]:
        kind = arrays[name].dtype.kind
        if kind not in "iuf":
            raise ValueError(f"{name} must hold real numbers, got dtype {arrays[name].dtype}")
        bad = ~np.isfinite(arrays[name].reshape(len(arrays[name]), -1)).all(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{name} must be finite: row {k} is {np.atleast_1d(arrays[name][k]).tolist()} "
                f"({int(bad.sum())} non-finite rows)"
            )
    if arrays["collision"].dtype != np.bool_:
        raise ValueError(f"collision must be bools, got dtype {arrays['collision'].dtype}")
    radius = _reals(arrays["wheel_radius"], "wheel_radius", (2,))
    track = _reals(arrays["track_width"], "track_width", ())
    method, source = str(_text(arrays["method"], "method")), _text(arrays["source"], "source")
    check_method(method)
    check_source(source)
    obstacles = sorted((int(k.split("_")[1]), k) for k in arrays if k.startswith("obstacle_"))
    if [i for i, _ in obstacles] != list(range(len(obstacles))):
        raise ValueError(f"obstacles must be obstacle_0 .. obstacle_{len(obstacles) - 1}")
    return {
        **{k: arrays[k] for k in _ARRAYS},
        "wheel_radius": (float(radius[0]), float(radius[1])),
        "track_width": float(track),
        "method": method,
        "source": source,
        "bounds": (
            tuple(float(b) for b in _reals(arrays["bounds"], "bounds", (4,)))
            if "bounds" in arrays
            else None
        ),
        "obstacles": tuple(_polygon(arrays[k], k) for _, k in obstacles),
    }


def _reals(value: np.ndarray, name: str, shape: tuple[int, ...]) -> np.ndarray:
    if value.dtype.kind not in "iuf" or value.shape != shape or not np.isfinite(value).all():
        raise ValueError(
            f"{name} must be {'a number' if not shape else f'{shape[0]} numbers'} (finite), "
            f"got {value.tolist()!r:.80} (dtype {value.dtype}, shape {value.shape})"
        )
    return value


def _text(value: np.ndarray, name: str) -> str:
    if value.dtype.kind != "U" or value.shape != ():
        raise ValueError(f"{name} must be a string, got {value!r:.80}")
    return str(value)


def _polygon(value: np.ndarray, name: str) -> np.ndarray:
    if value.dtype.kind not in "iuf" or value.ndim != 2 or value.shape[1] != 2:
        raise ValueError(f"{name} must be a polygon of shape (k, 2), got shape {value.shape}")
    if not np.isfinite(value).all():
        raise ValueError(f"{name} must be finite, got {value.tolist()!r:.80}")
    return value
