"""DeadReckoning: info contract, transparency, drift in ideal and pinned cases, vector envs."""

import copy
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

from deduction import DeadReckoning, deduce


def test_odometry_info_and_drift_definition():
    env = DeadReckoning(gym.make("DiffDrive-v0", scene="clutter"))
    obs, info = env.reset(seed=2)
    assert info["drift_m"] == 0.0
    np.testing.assert_array_equal(info["odometry"]["pose"], info["pose"])
    rng = np.random.default_rng(0)
    for _ in range(300):
        obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, 2))
        odo = info["odometry"]
        expected = np.linalg.norm(odo["pose"][:2] - info["pose"][:2])
        assert info["drift_m"] == odo["position_error"] == pytest.approx(expected, abs=1e-12)
        assert odo["drift_ratio"] == pytest.approx(odo["position_error"] / odo["distance"])
        assert -np.pi < odo["heading_error"] <= np.pi
    traj = env.trajectory()
    assert len(traj) == 300
    assert odo["distance"] == pytest.approx(
        np.linalg.norm(np.diff(traj.true[:, :2], axis=0), axis=1).sum()
    )


@pytest.mark.parametrize("method", ["paper", "euler", "midpoint", "exact"])
def test_deduced_pose_equals_deduce_on_the_logged_speeds(method):
    env = DeadReckoning(gym.make("DiffDrive-v0"), method=method)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(200):
        env.step(rng.uniform(-1, 1, 2))
    traj = env.trajectory()
    poses = deduce(traj.wheel_speeds, traj.dt, 0.05, 0.2, method, traj.true[0])
    np.testing.assert_allclose(traj.deduced[:, :2], poses[:, :2], atol=1e-9)


def test_heading_stays_wrapped_over_many_turns_and_trajectory_repeats_info():
    env = DeadReckoning(gym.make("DiffDrive-v0", scene="empty"), method="exact")
    env.reset(seed=0, options={"start_pose": [0.0, 0.0, 3.0]})
    reported, true = [], []
    # spin in place: about 9 turns, crossing +-pi each time; 600 steps also outgrow the step
    # records' first two allocations (256, then 512 rows)
    for _ in range(600):
        *_, info = env.step([-1.0, 1.0])
        reported.append(info["odometry"]["pose"])
        true.append(info["pose"])
    traj = env.trajectory()
    np.testing.assert_array_equal(traj.true[1:], np.array(true))
    headings = traj.deduced[:, 2]
    assert np.all((headings > -np.pi) & (headings <= np.pi))
    assert np.count_nonzero(np.abs(np.diff(headings)) > np.pi) >= 4  # it did wrap, repeatedly
    np.testing.assert_array_equal(traj.deduced[1:], np.array(reported))
    poses = deduce(traj.wheel_speeds, traj.dt, 0.05, 0.2, "exact", traj.deduced[0])
    np.testing.assert_allclose(traj.deduced[:, :2], poses[:, :2], atol=1e-12)
    turn = np.angle(np.exp(1j * (traj.deduced[:, 2] - poses[:, 2])))
    np.testing.assert_allclose(turn, 0.0, atol=1e-9)


def test_wrapper_leaves_every_transition_identical():
    plain = gym.make("DiffDrive-v0", scene="clutter")
    wrapped = DeadReckoning(gym.make("DiffDrive-v0", scene="clutter"), method="exact")
    a_obs, a_info = plain.reset(seed=9)
    b_obs, b_info = wrapped.reset(seed=9)
    np.testing.assert_array_equal(a_obs, b_obs)
    rng = np.random.default_rng(2)
    for action in rng.uniform(-1.2, 1.2, (500, 2)):
        a = plain.step(action)
        b = wrapped.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        assert a[1:4] == b[1:4]
        for key, value in a[4].items():
            np.testing.assert_array_equal(value, b[4][key])
        assert set(b[4]) - set(a[4]) == {"odometry", "drift_m"}


def test_ideal_constant_commands_exact_drift_under_0_2_percent():
    env = DeadReckoning(gym.make("DiffDrive-v0", scene="empty", preset="ideal"), method="exact")
    env.reset(seed=0, options={"start_pose": [0.0, -1.5, 0.0]})
    for _ in range(1000):
        _, _, _, _, info = env.step(np.array([0.5, 0.6]))
        assert info["odometry"]["position_error"] <= 0.002 * info["odometry"]["distance"] + 1e-9
    assert info["odometry"]["distance"] > 20


def test_pinned_against_a_wall_drift_grows_by_metres():
    env = DeadReckoning(gym.make("DiffDrive-v0", scene="empty"))
    env.reset(seed=0, options={"start_pose": [2.0, 0.0, 0.0]})
    for _ in range(400):
        _, _, _, _, info = env.step(np.array([1.0, 1.0]))
    assert info["collision"]
    assert info["drift_m"] > 3.0
    assert info["odometry"]["distance"] < 1.0


def test_commanded_source_and_parameter_overrides():
    env = DeadReckoning(
        gym.make("DiffDrive-v0", scene="empty", preset="ideal"),
        source="commanded",
        wheel_radius=(0.05, 0.05),
        track_width=0.2,
    )
    env.reset(seed=0)
    for _ in range(10):
        _, _, _, _, info = env.step(np.array([0.5, 0.5]))
    # commands lead the motors: the deduced pose is ahead of the true one
    assert info["odometry"]["pose"][0] > info["pose"][0] + 0.01
    assert env.wheel_radius == (0.05, 0.05) and env.track_width == 0.2


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"method": "rk4"}, "unknown method"),
        ({"source": "gps"}, "unknown source"),
        ({"wheel_radius": -1.0}, "wheel_radius"),
        ({"track_width": 0.0}, "track_width"),
        # what the deduction would turn into NaN or inf, and what is not a length
        ({"track_width": 1e-320}, r"track_width must be finite and > 0 \[m\].*0.001 to 100 m"),
        ({"wheel_radius": 1e308}, r"wheel_radius must be finite and > 0 \[m\]"),
        ({"wheel_radius": True}, r"wheel_radius must be a number \[m\], got True \(bool\)"),
        ({"wheel_radius": [True, 0.05]}, r"wheel_radius \(left\) must be a number"),
        ({"wheel_radius": "0.05"}, r"wheel_radius must be a number \[m\], got '0.05' \(str\)"),
        ({"wheel_radius": 0.05 + 0j}, r"wheel_radius must be a number \[m\]"),
        ({"wheel_radius": [[0.05], [0.05]]}, r"a \(left, right\) pair, got shape \(2, 1\)"),
        ({"track_width": b"0.3"}, r"track_width must be a number \[m\], got b'0.3' \(bytes\)"),
        # an array holding the name is not the name
        ({"method": np.array(["exact"])}, "unknown method"),
        ({"source": np.array(["commanded"])}, "unknown source"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DeadReckoning(gym.make("DiffDrive-v0"), **kwargs)


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda env: pickle.loads(pickle.dumps(env))])
def test_a_copy_mid_episode_goes_on_as_the_original(clone):
    env = DeadReckoning(gym.make("DiffDrive-v0", scene="clutter"), method="midpoint")
    env.reset(seed=0)
    for _ in range(300):  # past the step records' first allocation
        env.step([0.5, 0.8])
    twin = clone(env)
    for _ in range(30):
        *_, info = env.step([0.9, 0.4])
        *_, twin_info = twin.step([0.9, 0.4])
        for key in ("pose", "position_error", "heading_error", "distance"):
            np.testing.assert_array_equal(twin_info["odometry"][key], info["odometry"][key])
    np.testing.assert_array_equal(twin.trajectory().deduced, env.trajectory().deduced)
    np.testing.assert_array_equal(info["odometry"]["pose"], env.trajectory().deduced[-1])


class _Retyped(gym.Wrapper):
    """Hands DeadReckoning the measured wheel speeds in another form."""

    def __init__(self, env, convert):
        super().__init__(env)
        self.convert = convert

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        info["wheel_speeds"] = self.convert(info["wheel_speeds"])
        return obs, info

    def step(self, action):
        *out, info = self.env.step(action)
        info["wheel_speeds"] = self.convert(info["wheel_speeds"])
        return (*out, info)


@pytest.mark.parametrize("source", ["measured", "commanded"])
def test_float32_speeds_beside_float64_commands(source):
    plain = DeadReckoning(gym.make("DiffDrive-v0"), source=source)
    float32 = _Retyped(gym.make("DiffDrive-v0"), lambda w: w.astype(np.float32))
    mixed = DeadReckoning(float32, source=source)
    for env in (plain, mixed):
        env.reset(seed=1)
        for _ in range(20):
            *_, info = env.step([0.7, 0.6])
        env.info = info
    expected = plain.info["odometry"]["pose"]
    if source == "measured":  # float32 speeds: the same steps, rounded first
        assert not np.array_equal(mixed.info["odometry"]["pose"], expected)
        np.testing.assert_allclose(mixed.info["odometry"]["pose"], expected, atol=1e-6)
    else:
        np.testing.assert_array_equal(mixed.info["odometry"]["pose"], expected)


def test_speeds_that_are_not_an_array_are_refused_with_what_is_needed():
    env = DeadReckoning(_Retyped(gym.make("DiffDrive-v0"), lambda w: w.tolist()))
    with pytest.raises(ValueError, match=r"info\['wheel_speeds'\] as a float32 or float64 array"):
        env.reset(seed=0)


class _BadAfterReset(gym.Wrapper):
    """Gives the env's ``info`` at reset, then ``wheel_speeds`` converted by ``convert``."""

    def __init__(self, env, convert):
        super().__init__(env)
        self.convert = convert

    def step(self, action):
        *out, info = self.env.step(action)
        info["wheel_speeds"] = self.convert(info["wheel_speeds"])
        return (*out, info)


# what the compiled step must not be handed (it trusts its arguments' types): each is refused
# with what is needed, and none reaches it
BAD_SPEEDS = {
    "list": lambda w: w.tolist(),
    "1": lambda w: w[:1],
    "1x2": lambda w: w[None],
    "2x2": lambda w: np.stack((w, w)),
    "0-d": lambda w: w[0],  # a float64 scalar: dtype float64, shape ()
    "int64": lambda w: w.astype(np.int64),  # 8 bytes an item, as float64
}


@pytest.mark.parametrize("convert", BAD_SPEEDS.values(), ids=BAD_SPEEDS.keys())
def test_speeds_that_turn_bad_mid_episode_are_refused_with_what_is_needed(convert):
    env = DeadReckoning(_BadAfterReset(gym.make("DiffDrive-v0"), convert))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"info\['wheel_speeds'\] as a float32 or float64 array"):
        env.step([0.5, 0.5])


@pytest.mark.parametrize(
    "convert",
    [lambda w: np.repeat(w, 2)[::2], lambda w: w[::-1][::-1].copy(order="F")],
    ids=["strided", "copy"],
)
def test_speeds_in_another_layout_give_the_same_numbers(convert):
    """Float64 speeds in a strided view or another memory order give the env's own deduction,
    bit for bit."""
    plain = DeadReckoning(gym.make("DiffDrive-v0"))
    other = DeadReckoning(_Retyped(gym.make("DiffDrive-v0"), convert))
    poses = []
    for env in (plain, other):
        env.reset(seed=3)
        poses.append([env.step([0.7, 0.4])[4]["odometry"]["pose"] for _ in range(30)])
    np.testing.assert_array_equal(poses[0], poses[1], strict=True)


def _runs(env, runs_compiled: bool, actions, seed: int = 2) -> list:
    """Every step's odometry and each episode's trajectory, with the compiled step or not."""
    env.reset(seed=seed)
    env._compiled = runs_compiled
    out = []
    for k, action in enumerate(actions):
        *_, terminated, truncated, info = env.step(action)
        out.append(info["odometry"])
        if terminated or truncated or k == len(actions) * 2 // 3:
            out.append(env.trajectory())
            env.reset(seed=k)
            env._compiled = runs_compiled
    return [*out, env.trajectory()]


def _assert_same(a_runs: list, b_runs: list) -> None:
    for a, b in zip(a_runs, b_runs, strict=True):
        if isinstance(a, dict):
            assert a.keys() == b.keys()
            for key in a:
                assert type(a[key]) is type(b[key])
                np.testing.assert_array_equal(a[key], b[key], strict=True)
        else:
            for field in ("t", "true", "deduced", "wheel_speeds", "wheel_speeds_cmd", "collision"):
                np.testing.assert_array_equal(getattr(a, field), getattr(b, field), strict=True)


@pytest.fixture
def wrapper_module():
    import deduction.wrapper as wrapper

    if not wrapper._compiled_step():
        pytest.skip("the compiled step does not run here")
    return wrapper


@pytest.mark.parametrize(
    "kwargs",
    [{"method": m} for m in ("paper", "euler", "midpoint", "exact")]
    + [{"source": "commanded", "error_model": "default"}],
    ids=lambda kw: "-".join(map(str, kw.values())),
)
def test_the_compiled_step_equals_the_python_step_to_the_bit(wrapper_module, kwargs):
    """The compiled step (deduction.wrapper._step_kernel) against the Python one it replaces
    where numba or deduction.pyhypot cannot run, over episodes with collisions and resets."""
    actions = np.random.default_rng(4).uniform(-0.2, 1.0, (600, 2))  # mostly ahead: walls
    runs = [
        _runs(DeadReckoning(gym.make("DiffDrive-v0", scene="clutter"), **kwargs), c, actions)
        for c in (True, False)
    ]
    _assert_same(*runs)
    trajectories = [r for r in runs[0] if not isinstance(r, dict)]
    assert len(trajectories) >= 2 and any(t.collision.any() for t in trajectories)
    assert any(r["position_error"] > 0 for r in runs[0] if isinstance(r, dict))


def test_a_creep_by_subnormal_distances_from_the_origin(wrapper_module):
    """A command of 1e-310 (inside the action space) moves the robot by subnormal distances,
    where CPython's hypot takes its last branch: the distance stays finite and equal."""
    actions = [[1e-310, 1e-310]] + [[0.5, 0.5]] * 50
    runs = []
    for runs_compiled in (True, False):
        env = DeadReckoning(gym.make("DiffDrive-v0", scene="empty"))
        env.reset(seed=0, options={"start_pose": [0.0, 0.0, 0.0]})
        env._compiled = runs_compiled
        runs.append([env.step(a)[4]["odometry"] for a in actions])
    _assert_same(*runs)
    assert all(np.isfinite(r["distance"]) and np.isfinite(r["position_error"]) for r in runs[0])
    assert runs[0][-1]["distance"] > 0.5


class _TurnedAround(gym.Env):
    """At rest at the origin, then reported turned to heading pi: a heading error of -pi."""

    observation_space = action_space = gym.spaces.Box(-1.0, 1.0, (2,))

    class robot:  # what DeadReckoning reads of the robot
        wheel_radius, track_width = 0.05, 0.2

    def reset(self, *, seed=None, options=None):
        return np.zeros(2), self._info(0.0, 0.0)

    def step(self, action):
        return np.zeros(2), 0.0, False, False, self._info(0.05, math.pi)

    def _info(self, t, heading):
        zeros = np.zeros(2)
        pose = np.array([0.0, 0.0, heading])
        return {"wheel_speeds": zeros, "wheel_speeds_cmd": zeros.copy(), "pose": pose, "t": t,
                "collision": False, "dt": 0.05}  # fmt: skip


@pytest.mark.parametrize("runs_compiled", [True, False])
def test_a_heading_error_of_minus_pi_is_wrapped_to_pi(wrapper_module, runs_compiled):
    env = DeadReckoning(_TurnedAround())
    env.reset()
    env._compiled = runs_compiled
    assert env.step([0.0, 0.0])[4]["odometry"]["heading_error"] == math.pi


def test_copies_get_writeable_arrays_of_their_own_and_a_fresh_process_compiles(
    wrapper_module, monkeypatch
):
    """A pickle with out-of-band buffers (protocol 5, as Ray's object store passes them) comes
    back with read-only arrays shared between loads; unpickled in a process that has not
    compiled the step yet, the wrapper compiles it."""
    env = DeadReckoning(gym.make("DiffDrive-v0"))
    env.reset(seed=1)
    for _ in range(30):
        env.step([0.6, 0.5])
    buffers = []
    blob = pickle.dumps(env, protocol=5, buffer_callback=buffers.append)
    monkeypatch.setattr(wrapper_module, "_step_entry", None)
    wrapper_module._compiled_step.cache_clear()
    a = pickle.loads(blob, buffers=buffers)
    b = pickle.loads(blob, buffers=buffers)
    for copy_ in (a, b):
        assert copy_._state.flags.writeable and copy_._log.flags.writeable
    assert not np.shares_memory(a._state, b._state)
    expected = env.step([0.3, 0.7])[4]["odometry"]
    for copy_ in (a, b):
        assert copy_.step([0.3, 0.7])[4]["odometry"]["distance"] == expected["distance"]


def test_a_pickle_of_the_state_before_the_path_length_moved_into_it_goes_on():
    """The wrapper once kept the true path's last point and length as attributes: a pickle of
    it goes on where it stopped."""
    env = DeadReckoning(gym.make("DiffDrive-v0"))
    env.reset(seed=1)
    for _ in range(30):
        env.step([0.6, 0.5])
    state = copy.deepcopy(env.__dict__)
    last_x, last_y, distance = state["_state"][8:].tolist()
    state["_state"] = state["_state"][:8].copy()
    state.update(_tx=last_x, _ty=last_y, _distance=distance)
    old = DeadReckoning.__new__(DeadReckoning)
    old.__setstate__(state)
    assert old._state.shape == (11,) and not hasattr(old, "_distance")
    _assert_same([env.step([0.3, 0.7])[4]["odometry"]], [old.step([0.3, 0.7])[4]["odometry"]])
    state["_state"] = state["_state"][:5]
    with pytest.raises(ValueError, match="pickled by another version"):
        DeadReckoning.__new__(DeadReckoning).__setstate__(state)


def test_reset_passes_seed_and_options_through():
    env = DeadReckoning(gym.make("DiffDrive-v0", scene="empty"))
    _, info = env.reset(seed=3, options={"start_pose": [1.0, 1.0, 1.0]})
    np.testing.assert_array_equal(info["odometry"]["pose"], [1.0, 1.0, 1.0])
    env.step(np.array([0.5, 0.5]))
    _, info = env.reset(seed=3, options={"start_pose": [-1.0, 0.0, 0.0]})
    assert info["drift_m"] == 0.0 and len(env.trajectory()) == 0


def test_works_in_gymnasium_vector_env_and_sb3_monitor():
    envs = gym.vector.SyncVectorEnv(
        [lambda: DeadReckoning(gym.make("DiffDrive-v0", scene="empty")) for _ in range(2)]
    )
    envs.reset(seed=[0, 1])
    for _ in range(5):
        _, _, _, _, info = envs.step(np.full((2, 2), 0.5))
    assert info["drift_m"].shape == (2,) and info["odometry"]["pose"].shape == (2, 3)
    why = "needs stable-baselines3: install the train extra, pip install -e '.[train]'"
    monitor = pytest.importorskip("stable_baselines3.common.monitor", reason=why)
    vec = pytest.importorskip("stable_baselines3.common.vec_env", reason=why)
    venv = vec.DummyVecEnv(
        [
            lambda: monitor.Monitor(
                DeadReckoning(gym.make("DiffDrive-v0", scene="empty", max_episode_steps=20)),
                info_keywords=("drift_m",),
            )
        ]
    )
    venv.reset()
    for _ in range(20):
        _, _, dones, infos = venv.step(np.array([[0.5, 0.6]]))
    assert dones[0] and "drift_m" in infos[0]["episode"]
