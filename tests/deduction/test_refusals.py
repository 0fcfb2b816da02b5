"""What the deduction library refuses rather than answer wrongly: inputs that would come back
as NaN or inf, masks that would index, files it writes but could not read back (each case one
an adversary's probe found taken)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import deduction as D
import diffdrive_env  # noqa: F401  (registers the ids)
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


# -- the wrappers' inputs: info as another wrapper between the env and them may leave it ------
class _Alters:
    """Passes the env through, with ``info[key]`` replaced by ``change(info[key])`` at the
    ``at``-th step."""

    def __init__(self, env, key, change, at):
        super().__init__(env)
        self.key, self.change, self.at, self.steps = key, change, at, 0

    def step(self, action):
        out = self.env.step(action)
        self.steps += 1
        if self.steps == self.at:
            out[4][self.key] = self.change(out[4][self.key])
        return out


class _Altered(_Alters, gym.Wrapper):
    """``_Alters`` for a single env."""


class _AlteredVector(_Alters, gym.vector.VectorWrapper):
    """``_Alters`` for a vector env."""


def _nan_first(value):
    value = value.astype(np.float64)
    value.flat[0] = np.nan
    return value


@pytest.mark.parametrize("key", ["wheel_speeds", "wheel_speeds_cmd", "pose"])
@pytest.mark.parametrize("error_model", [None, "default"])
def test_deadreckoning_refuses_a_step_that_is_not_finite_and_changes_nothing(key, error_model):
    env = D.DeadReckoning(
        _Altered(gym.make("DiffDrive-v0", scene="empty"), key, _nan_first, at=4),
        error_model=error_model,
    )
    env.reset(seed=0)
    for _ in range(3):
        env.step([0.8, 0.5])
    before = (env._rows, env._state.copy(), env._cov.copy(), env._prev)
    match = rf"finite wheel speeds, pose and time, got info\['{key}'\]"
    with pytest.raises(ValueError, match=match):
        env.step([0.8, 0.5])
    assert env._rows == before[0] and env._prev == before[3]
    np.testing.assert_array_equal(env._state, before[1])
    np.testing.assert_array_equal(env._cov, before[2])
    info = env.step([0.8, 0.5])[4]  # and it goes on, one step short
    assert np.isfinite(info["odometry"]["pose"]).all() and len(env.trajectory().t) == 5


def _make_vector(key, change, at, n=3, error_model=None):
    env = gym.make_vec("DiffDrive-v0", num_envs=n, vectorization_mode="vector_entry_point")
    return D.DeadReckoningVector(_AlteredVector(env, key, change, at), error_model=error_model)


@pytest.mark.parametrize(
    "key, change, match",
    [
        ("wheel_speeds", lambda v: v[:1].copy(), r"\[.wheel_speeds.\] .*\(3, 2\).*\(1, 2\)"),
        ("pose", lambda v: v[:, :2].copy(), r"\['pose'\] .* shape \(3, 3\).*\(3, 2\)"),
        ("wheel_speeds_cmd", lambda v: v.astype(int), r"float32 or float64 .*int64"),
        ("wheel_speeds", lambda v: v.tolist(), r"shape \(3, 2\) .*got \[\["),
        ("t", lambda v: 0.5, r"\['t'\] .* shape \(3,\) .*got 0.5"),
        ("collision", lambda v: v.astype(int), r"\['collision'\] as a bool array"),
        ("pose", _nan_first, r"finite times, poses and wheel speeds, got for env 0"),
        ("wheel_speeds", _nan_first, r"for env 0: t .* wheel_speeds \[nan"),
    ],
)  # fmt: skip
@pytest.mark.parametrize("error_model", [None, "default"])
def test_deadreckoningvector_refuses_info_it_cannot_read_and_changes_nothing(
    key, change, match, error_model
):
    """The compiled step trusts the shapes it is given: a short array was read beyond its end
    (poses of 1e302 and NaN); a float32 or int array was numba's TypingError after a history row
    had been taken."""
    env = _make_vector(key, change, at=3, error_model=error_model)
    env.reset(seed=0)
    for _ in range(2):
        env.step(np.full((3, 2), 0.6))
    before = (env._g, env._pose.copy(), env._distance.copy(), env._cov.copy())
    with pytest.raises(ValueError, match=match):
        env.step(np.full((3, 2), 0.6))
    assert env._g == before[0]
    for was, now in zip(before[1:], (env._pose, env._distance, env._cov)):
        np.testing.assert_array_equal(now, was)
    for _ in range(2):
        info = env.step(np.full((3, 2), 0.6))[4]
    assert np.isfinite(info["odometry"]["pose"]).all()
    trajectory = env.trajectory(0)  # no row of the refused step in it
    assert len(trajectory.t) == 5 and np.isfinite(trajectory.deduced).all()


def test_deadreckoningvector_takes_float32_info_as_float64():
    def run(change):
        env = _make_vector("wheel_speeds", change, at=2)
        env.reset(seed=0)
        return [env.step(np.full((3, 2), 0.6))[4]["odometry"]["pose"] for _ in range(3)]

    to32 = run(lambda v: v.astype(np.float32))
    rounded = run(lambda v: v.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(to32, rounded)


def test_deadreckoning_over_deadreckoning_is_refused_at_construction():
    """It raised an AssertionError at the first reset (after the inner wrapper's), and under
    python -O the outer paper odometry silently replaced the inner exact one."""
    inner = D.DeadReckoning(gym.make("DiffDrive-v0"), method="exact")
    with pytest.raises(ValueError, match="wrapped in DeadReckoning already"):
        D.DeadReckoning(gym.wrappers.RecordEpisodeStatistics(inner))
