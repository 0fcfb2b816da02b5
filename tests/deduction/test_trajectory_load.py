"""Trajectory.load: a file of Trajectory.save round-trips; anything else is a clear ValueError
naming the file and what is wrong (issue 21)."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from deduction import DeadReckoning, Trajectory


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    env = DeadReckoning(gym.make("DiffDrive-v0", scene="clutter"), method="midpoint")
    env.reset(seed=2)
    for _ in range(40):
        env.step(np.array([0.7, 0.5]))
    traj = env.trajectory()
    path = tmp_path_factory.mktemp("traj") / "run.npz"
    traj.save(path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    return traj, path, arrays


def test_round_trip_is_exact(saved):
    traj, path, _ = saved
    back = Trajectory.load(path)
    for name in ("t", "true", "deduced", "wheel_speeds", "wheel_speeds_cmd", "collision"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name))
    assert (back.wheel_radius, back.track_width, back.method, back.source, back.bounds) == (
        traj.wheel_radius,
        traj.track_width,
        "midpoint",
        "measured",
        traj.bounds,
    )
    assert len(back.obstacles) == len(traj.obstacles) > 0


def _write(tmp_path, arrays, **changes):
    out = {**arrays, **changes}
    for key in [k for k, v in changes.items() if v is None]:
        del out[key]
    path = tmp_path / "changed.npz"
    np.savez(path, **out)
    return path


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"t": None}, r"missing keys \['t'\], unknown keys \[\]"),
        ({"method": None, "source": None}, r"missing keys \['method', 'source'\]"),
        ({"speed": np.zeros(3)}, r"unknown keys \['speed'\]"),
        ({"obstacle_x": np.zeros((3, 2))}, r"unknown keys \['obstacle_x'\]"),
        ({"obstacle_01": np.zeros((3, 2))}, r"unknown keys \['obstacle_01'\]"),
        ({"wheel_radius": np.array([0.05, 0.05, 0.05])}, r"wheel_radius must be 2 numbers"),
        ({"wheel_radius": np.array(["a", "b"])}, r"wheel_radius must be 2 numbers"),
        ({"track_width": np.array([0.2, 0.2])}, r"track_width must be a number"),
        ({"track_width": np.array(np.nan)}, r"track_width must be a number \(finite\)"),
        ({"bounds": np.zeros(3)}, r"bounds must be 4 numbers"),
        ({"method": np.array("bogus")}, r"unknown method 'bogus'; allowed: \['paper'"),
        ({"source": np.array("guessed")}, r"unknown source 'guessed'"),
        ({"method": np.array(3)}, r"method must be a string"),
        ({"t": np.zeros(5)}, r"Trajectory.t must have shape \(41,\), got \(5,\)"),
        ({"collision": np.zeros(40)}, r"collision must be bools, got dtype float64"),
        ({"deduced": np.full((41, 3), "x")}, r"deduced must hold real numbers, got dtype <U1"),
        ({"obstacle_0": np.zeros((3, 3))}, r"obstacle_0 must be a polygon of shape \(k, 2\)"),
    ],
)
def test_a_changed_file_is_a_clear_error(saved, tmp_path, changes, match):
    _, _, arrays = saved
    path = _write(tmp_path, arrays, **changes)
    with pytest.raises(ValueError, match=match) as caught:
        Trajectory.load(path)
    assert str(caught.value).startswith(f"{path}: ")


@pytest.mark.parametrize("name", ["t", "true", "deduced", "wheel_speeds", "wheel_speeds_cmd"])
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_values_are_refused_naming_the_row(saved, tmp_path, name, bad):
    _, _, arrays = saved
    value = arrays[name].astype(np.float64)
    value[7] = bad
    with pytest.raises(ValueError, match=rf"{name} must be finite: row 7 is \[.*{bad}"):
        Trajectory.load(_write(tmp_path, arrays, **{name: value}))


@pytest.mark.parametrize("kind", ["text", "pickle", "npy", "empty", "truncated"])
def test_foreign_files_say_what_a_trajectory_file_is(saved, tmp_path, kind):
    """numpy said "contains pickled data ... load it unsafely", nudging towards allow_pickle."""
    _, path, _ = saved
    other = tmp_path / f"foreign.{kind}"
    if kind == "text":
        other.write_text("0 1 2 0 0 0 0 1\n")
    elif kind == "pickle":
        other.write_bytes(pickle.dumps({"t": [0.0]}))
    elif kind == "npy":
        np.save(other, np.zeros(3))  # the name ends in .npy already: written as named
    elif kind == "empty":
        other.write_bytes(b"")
    else:
        other.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ValueError, match=rf"^{other}: not a") as caught:
        Trajectory.load(other)
    assert "pickle" not in str(caught.value)[len(str(other)) :]


def test_save_writes_the_name_given_and_load_says_what_is_missing_or_corrupt(saved, tmp_path):
    """save("run.traj") wrote run.traj.npz, which load("run.traj") then called not a
    Trajectory file; a missing file was "not a Trajectory file" too, and a corrupted one
    zlib's error."""
    traj = saved[0]
    traj.save(tmp_path / "run.traj")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.traj"]
    assert len(Trajectory.load(tmp_path / "run.traj").t) == len(traj.t)
    with pytest.raises(ValueError, match="missing.npz: no such file"):
        Trajectory.load(tmp_path / "missing.npz")
    with pytest.raises(ValueError, match="is not a file"):
        Trajectory.load(tmp_path)
    data = bytearray((tmp_path / "run.traj").read_bytes())
    for start in range(100, len(data) - 200, 97):  # damage inside the compressed members
        damaged = bytearray(data)
        damaged[start : start + 60] = bytes(reversed(damaged[start : start + 60]))
        (tmp_path / "bad.npz").write_bytes(bytes(damaged))
        try:
            Trajectory.load(tmp_path / "bad.npz")
        except ValueError as e:
            assert "bad.npz" in str(e)
