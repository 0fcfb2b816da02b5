"""What the deduction library refuses rather than answer wrongly: inputs that would come back
as NaN or inf, masks that would index, files it writes but could not read back (each case one
an adversary's probe found taken)."""

from __future__ import annotations

import numpy as np
import pytest

import deduction as D
from deduction.trajectory import Trajectory


def _trajectory(**changes) -> Trajectory:
    speeds = np.ones((5, 2)) * [5.0, 6.0]
    poses = D.deduce(speeds, 0.1, 0.05, 0.2)
    fields = dict(
        t=np.arange(6) * 0.1, true=poses, deduced=poses + 0.01, wheel_speeds=speeds,
        wheel_speeds_cmd=speeds, collision=np.zeros(5, bool),
    )  # fmt: skip
    return Trajectory(**{**fields, **changes})


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"collision": np.array([0, 0, 1, 0, 0])}, "collision must be a bool array"),
        ({"t": np.array([0, 0.1, np.nan, 0.3, 0.4, 0.5])}, r"t\[2\] is nan"),
        ({"t": np.array([0, 0.1, 0.2, 0.2, 0.4, 0.5])}, r"t\[3\] is 0.2 after t\[2\] = 0.2"),
        ({"method": "rk4"}, "unknown method 'rk4'"),
        ({"source": "foo"}, "unknown source 'foo'"),
        ({"t": list(np.arange(6) * 0.1)}, "Trajectory.t must be a numpy array, got a list"),
    ],
)
def test_a_trajectory_refuses_what_its_analyses_would_misread(changes, match):
    _trajectory()  # the unchanged one is fine
    with pytest.raises(ValueError, match=match):
        _trajectory(**changes)


@pytest.mark.parametrize(
    "args, match",
    [
        (((0, 0, 0), (1.0, 2.0), 1.0, 1.0, 5e-324), r"track_width must be finite and > 0 \[m\]"),
        (((0, 0, 0), (10, 10), 0.5, 1000.0, 0.2), r"allowed: 0.001 to 100 m"),
        (((0, 0, 0), (1e308, 1e308), 1.0, 1.0, 0.2), "overflows float64"),
        (((0, 0, True), (1.0, 2.0), 0.1, 0.05, 0.2), "pose must be 3 numbers"),
        (((0, 0, 0), (1.0, 2.0), 0.1, 10**400, 0.2), "an int of 1329 bits"),
    ],
)
def test_step_pose_refuses_what_would_come_back_nan_or_inf(args, match):
    with pytest.raises(ValueError, match=match):
        D.step_pose(*args)


@pytest.mark.parametrize(
    "args, match",
    [
        (([[1e308, 1e308]], 1.0, 1.0, 0.2), "overflows float64"),
        (([[10.0, 10.0]], 1e306, 100.0, 0.2), "overflows float64"),
        (([[True, False]], 0.1, 0.05, 0.2), "wheel_speeds must be real numbers .* bool values"),
        (([[1.0, 2.0]], "0.1", 0.05, 0.2), "dt must be real numbers"),
        (([[1 + 5j, 2]], 0.1, 0.05, 0.2), "wheel_speeds must be real numbers .* complex128"),
    ],
)
def test_deduce_refuses_what_would_come_back_nan_or_inf(args, match):
    with np.errstate(all="ignore"), pytest.raises(ValueError, match=match):  # numpy's overflow
        D.deduce(*args)


def test_metrics_refuse_positions_whose_errors_would_overflow_and_bad_kinds():
    far = np.zeros((2, 3))
    far[:, 0] = 1e160
    with pytest.raises(ValueError, match=r"positions must be within \+-1e\+09 m"):
        D.ate(np.zeros((2, 3)), far)
    with pytest.raises(ValueError, match="complex128"):
        D.ate(np.zeros((2, 3)) + 5j, np.zeros((2, 3)))
    for bad in (None, np.zeros((3, 4)), np.zeros(3)):
        with pytest.raises(ValueError, match="poses must"):
            D.path_length(bad)


def test_rpe_has_no_zero_length_segment_and_takes_any_stride():
    path = np.c_[np.arange(5.0), np.zeros(5), np.zeros(5)]
    shifted = path + [0, 0.1, 0]
    # a length below the rounding of the distance so far: only the first start has a segment
    assert D.rpe(path, shifted, 5e-324) == {
        "translation_pct": 0.0,
        "rotation_deg_per_m": 0.0,
        "segments": 1,
    }
    far = np.r_[[[0.0, 0, 0]], np.c_[1e7 + np.arange(10.0) * 1e-3, np.zeros(10), np.zeros(10)]]
    result = D.rpe(far, far + [0, 0.01, 0], 1e-10)
    assert np.isfinite(result["translation_pct"]) and result["segments"] >= 1
    assert D.rpe(path, path, 1.0, 2**63)["segments"] == 1


def test_save_tum_refuses_what_load_tum_would_and_never_compresses(tmp_path):
    poses = [[0, 0, 0], [1, 0, 0]]
    # two times np.round keeps apart but printf prints alike
    with pytest.raises(ValueError, match="t must increase"):
        D.save_tum(tmp_path / "a.tum", [0.0007492945, 0.0007492954999999001], poses)
    with pytest.raises(ValueError, match=r"beyond \+-1e\+10 s"):
        D.save_tum(tmp_path / "b.tum", [1.7e10, 1.7e10 + 1], poses)
    D.save_tum(tmp_path / "c.tum.gz", [0.0, 1.0], poses)  # plain text whatever the name
    assert (tmp_path / "c.tum.gz").read_text().startswith("# timestamp")
    t, back = D.load_tum(tmp_path / "c.tum.gz")
    np.testing.assert_array_equal(t, [0.0, 1.0])


def test_calibrate_refuses_an_empty_trajectory_and_what_is_not_one():
    empty = Trajectory(
        np.zeros(1), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((0, 2)), np.zeros((0, 2)),
        np.zeros(0, bool),
    )  # fmt: skip
    with pytest.raises(ValueError, match="calibrate needs at least 10 steps, got 0"):
        D.calibrate(empty)
    with pytest.raises(ValueError, match="needs a deduction.Trajectory .* got a str without t"):
        D.calibrate("run.npz")
