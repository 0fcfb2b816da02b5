"""deduction.covariance and its calibration, against finite differences, Monte Carlo of the
wheel error model, tabulated chi-square quantiles and scipy, and the simulated default robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from deduction.covariance import (
    ERROR_MODELS,
    WheelErrorModel,
    chi2_quantile,
    covariance_along,
    nees,
    nees_along,
    nees_bounds,
    propagate,
    step_jacobians,
)
from deduction.error_calibration import calibrate_error_model
from deduction.kinematics import METHODS, deduce, step_pose
from deduction.trajectory import Trajectory

L = 0.2  # [m] track width of the tests
MODEL = WheelErrorModel(k_left=2e-5, k_right=4e-5, floor=1e-8, encoder=3e-7, k_accel=0.05)


def _travels(n: int, seed: int = 0) -> np.ndarray:
    """(n, 2) wheel travels [m] of a curvy run: forward 1-3 cm per period, turning both ways."""
    rng = np.random.default_rng(seed)
    base = np.repeat(rng.uniform(0.01, 0.03, (n // 5 + 1, 1)), 5, axis=0)[:n]
    turn = np.repeat(rng.uniform(-0.008, 0.008, (n // 5 + 1, 1)), 5, axis=0)[:n]
    return np.hstack([base - turn, base + turn])


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "travel", [(0.02, 0.03), (0.03, 0.01), (0.02, 0.02 + 1e-12), (-0.01, 0.02)]
)
def test_jacobians_match_finite_differences(method, travel):
    pose, h = np.array([0.3, -0.2, 0.7]), 1e-5  # larger h: exact near dtheta = 0 cancels

    def step(p, d):  # radius 1 m and dt 1 s: wheel speeds equal travels
        return np.array(step_pose(tuple(p), tuple(d), 1.0, 1.0, L, method))

    f, g = step_jacobians(np.array([pose[2]]), *(np.array([t]) for t in travel), L, method)
    d = np.array(travel)
    for j in range(3):
        dp = np.eye(3)[j] * h
        np.testing.assert_allclose(
            f[0][:, j], (step(pose + dp, d) - step(pose - dp, d)) / (2 * h), atol=1e-8
        )
    for j in range(2):
        dd = np.eye(2)[j] * h
        np.testing.assert_allclose(
            g[0][:, j], (step(pose, d + dd) - step(pose, d - dd)) / (2 * h), atol=1e-7
        )


def _simulate(travels: np.ndarray, model: WheelErrorModel, samples: int, method: str):
    """Errors (samples, 3) of the pose deduced from ``travels`` against truths whose travels
    differ by the model's errors, integrated by this test's own loop (not deduction's)."""
    rng = np.random.default_rng(1)
    n = len(travels)
    prev = np.vstack([[0.0, 0.0], travels[:-1]])
    var = np.column_stack(
        [
            k * np.abs(travels[:, i])
            + model.floor
            + model.k_accel * (travels[:, i] - prev[:, i]) ** 2
            for i, k in enumerate((model.k_left, model.k_right))
        ]
    )
    residual = rng.normal(0, math.sqrt(model.encoder), (samples, n + 1, 2))
    residual[:, 0] = 0.0  # the wheel angles are zero at the start
    error = rng.normal(0, 1, (samples, n, 2)) * np.sqrt(var) + np.diff(residual, axis=1)

    def integrate(d):  # d: (samples, n, 2) wheel travels -> (samples, 3) final poses
        x = np.zeros((len(d), 3))
        for k in range(n):
            s, dth = d[:, k].mean(axis=1), (d[:, k, 1] - d[:, k, 0]) / L
            heading = {"paper": x[:, 2] + dth, "euler": x[:, 2]}.get(method, x[:, 2] + dth / 2)
            x += np.column_stack([s * np.cos(heading), s * np.sin(heading), dth])
        return x

    deduced = integrate(travels[None])
    return deduced - integrate(travels[None] - error)


@pytest.mark.parametrize("method", ["paper", "euler", "midpoint"])
def test_covariance_matches_monte_carlo(method):
    travels = _travels(40)
    errors = _simulate(travels, MODEL, 20_000, method)
    traj = _trajectory(travels, method)
    p = covariance_along(traj, MODEL)[-1]
    sample = np.cov(errors.T)
    # whitened: the sample covariance in the model's metric is the identity to sampling error
    w = np.linalg.inv(np.linalg.cholesky(p))
    np.testing.assert_allclose(w @ sample @ w.T, np.eye(3), atol=0.04)
    assert np.mean(nees(errors, np.broadcast_to(p, (len(errors), 3, 3)))) == pytest.approx(
        3, rel=0.03
    )


def _trajectory(travels: np.ndarray, method: str, true: np.ndarray | None = None) -> Trajectory:
    n = len(travels)
    deduced = deduce(travels, 1.0, 1.0, L, method)
    return Trajectory(
        t=np.arange(n + 1.0),
        true=deduced if true is None else true,
        deduced=deduced,
        wheel_speeds=travels,
        wheel_speeds_cmd=travels,
        collision=np.zeros(n, dtype=bool),
        wheel_radius=(1.0, 1.0),
        track_width=L,
        method=method,
    )


@pytest.mark.parametrize("method", METHODS)
def test_batched_propagate_equals_covariance_along(method):
    """N robots in one call (each its own parameters) against each robot's recorded run."""
    runs = [_travels(30, seed) for seed in range(3)]
    models = [MODEL, WheelErrorModel(1e-4, 0.0), WheelErrorModel(0.0, 0.0, 1e-7, 0.0, 0.2)]
    params = np.array([m.as_array() for m in models])
    poses = np.array([deduce(r, 1.0, 1.0, L, method) for r in runs])
    state, prev = np.zeros((3, 5, 5)), (np.zeros(3), np.zeros(3))
    for k in range(30):
        d = (np.array([r[k, 0] for r in runs]), np.array([r[k, 1] for r in runs]))
        state = propagate(state, poses[:, k, 2], d, prev, L, params, method)
        prev = d
    for i, run in enumerate(runs):
        expected = covariance_along(_trajectory(run, method), models[i])[-1]
        np.testing.assert_allclose(state[i, :3, :3], expected, rtol=1e-9, atol=1e-18)


def test_nees_closed_form_wrap_and_singular():
    p = np.diag([4.0, 1.0, 0.01])
    assert nees(np.array([2.0, 1.0, 0.1]), p) == pytest.approx(1 + 1 + 1)
    assert math.isnan(nees(np.zeros(3), np.zeros((3, 3))))
    traj = _trajectory(_travels(10), "paper")
    wrapped = traj.deduced.copy()
    wrapped[:, 2] += 2 * math.pi  # deduced and true differ by a full turn only
    values = nees_along(_trajectory(_travels(10), "paper", true=wrapped), MODEL)
    # two wheels' errors span two of the three dimensions after the first step: P singular
    assert np.isnan(values[:2]).all() and np.allclose(values[2:], 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="error must be"):
        nees(np.zeros(2), np.eye(3))


# chi-square quantiles (p, dof) -> value, from the standard tables (Abramowitz & Stegun 26.8)
TABLE = [
    (0.025, 30, 16.791),
    (0.975, 30, 46.979),
    (0.025, 60, 40.482),
    (0.975, 60, 83.298),
    (0.025, 100, 74.222),
    (0.975, 100, 129.561),
]


@pytest.mark.parametrize(("p", "dof", "value"), TABLE)
def test_chi2_quantile_against_table(p, dof, value):
    assert chi2_quantile(p, dof) == pytest.approx(value, rel=5e-3)


def test_chi2_quantile_against_scipy_and_bounds():
    chi2 = pytest.importorskip("scipy.stats").chi2
    for dof in (30, 45, 60, 120, 300, 3000):
        for p in (0.025, 0.05, 0.5, 0.95, 0.975):
            assert chi2_quantile(p, dof) == pytest.approx(chi2.ppf(p, dof), rel=5e-3)
    low, high = nees_bounds(20)
    assert (low, high) == pytest.approx(
        (chi2.ppf(0.025, 60) / 20, chi2.ppf(0.975, 60) / 20), rel=5e-3
    )
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="runs"):
            nees_bounds(bad)


def test_error_model_checks():
    with pytest.raises(ValueError, match=r"k_left must be in \[0, 1e\+06\]"):
        WheelErrorModel(-1e-5, 1e-5)
    with pytest.raises(ValueError, match="would not grow"):
        WheelErrorModel(0.0, 0.0, encoder=1e-6)
    for name in ("k_left", "k_right", "floor", "encoder", "k_accel"):  # NaN covariances before
        with pytest.raises(ValueError, match=rf"{name} must be in \[0, 1e\+06\]"):
            WheelErrorModel(**{"k_left": 1e-5, "k_right": 1e-5, name: 1e308})
    # the largest accepted values keep the covariance finite over a long run
    gym = pytest.importorskip("gymnasium")
    import diffdrive_env  # noqa: F401  (registers the ids)
    from deduction import DeadReckoning

    largest = WheelErrorModel(1e6, 1e6, floor=1e6, encoder=1e6, k_accel=1e6)
    env = DeadReckoning(gym.make("DiffDrive-v0", scene="empty"), error_model=largest)
    env.reset(seed=0)
    for _ in range(1000):
        info = env.step([1.0, -0.7])[4]
    assert np.isfinite(info["odometry"]["covariance"]).all()


def test_calibration_recovers_a_known_model():
    """Runs whose true travels differ from the measured ones by draws of a known model: the
    maximum-likelihood fit finds its parameters within three standard errors."""
    truth = WheelErrorModel(k_left=1e-4, k_right=2e-4, floor=0.0, encoder=2e-7, k_accel=0.1)
    trajs = []
    for seed in range(60):
        travels = _travels(60, seed)
        error = _simulate_one(travels, truth, seed)
        true = deduce(travels - error, 1.0, 1.0, L, "paper")
        trajs.append(_trajectory(travels, "paper", true=true))
    fit = calibrate_error_model(trajs, window=60, fit_floor=False)
    got, std = fit.model.as_array(), np.array(fit.std)
    for i in (0, 1, 3, 4):
        assert abs(got[i] - truth.as_array()[i]) < 3 * std[i], (i, got[i], std[i])
    assert fit.mean_nees == pytest.approx(3.0, rel=1e-6)


def _simulate_one(travels, model, seed):
    rng = np.random.default_rng(seed)
    prev = np.vstack([[0.0, 0.0], travels[:-1]])
    k = np.array([model.k_left, model.k_right])
    var = k * np.abs(travels) + model.floor + model.k_accel * (travels - prev) ** 2
    residual = rng.normal(0, math.sqrt(model.encoder), (len(travels) + 1, 2))
    residual[0] = 0.0
    return rng.normal(0, 1, travels.shape) * np.sqrt(var) + np.diff(residual, axis=0)


@pytest.fixture(scope="module")
def dev_runs():
    pytest.importorskip("gymnasium")
    from baselines.benchmark.splits import EVAL_SEED_BASE
    from benchmarks.calibrate_error_model import drive

    return lambda **kw: [drive(EVAL_SEED_BASE + k, **kw) for k in range(20)]


def _mean_final_nees(trajs, robot="default"):
    return float(np.mean([nees_along(t, ERROR_MODELS[robot])[-1] for t in trajs]))


@pytest.mark.parametrize(
    "robot",
    [
        "default",
        pytest.param("turtlebot3_burger", marks=pytest.mark.slow),
        pytest.param("turtlebot3_waffle_pi", marks=pytest.mark.slow),
    ],
)
def test_calibrated_robot_consistent_over_dev_split(dev_runs, robot):
    """A calibrated model (fitted on training seeds) on 20 dev seeds: the mean NEES at the
    runs' end lies in its 95 % chi2 interval."""
    trajs = dev_runs() if robot == "default" else dev_runs(robot=robot)
    assert not any(t.collision.any() for t in trajs)  # odometry error, not contact
    low, high = nees_bounds(len(trajs))
    assert low < _mean_final_nees(trajs, robot) < high


@pytest.mark.parametrize(
    "slip",
    [
        pytest.param({"friction": 0.15}, id="friction"),
        pytest.param({"wheel_radius_error": (0.01, -0.01)}, id="radii", marks=pytest.mark.slow),
    ],
)
def test_injected_slip_leaves_the_bounds(dev_runs, slip):
    trajs = dev_runs(**slip)
    assert _mean_final_nees(trajs) > nees_bounds(len(trajs))[1]


@pytest.mark.parametrize("method", METHODS)
def test_compiled_step_equals_propagate(method):
    from deduction.covariance_kernel import advance_covariance

    rng = np.random.default_rng(2)
    params = np.array([MODEL.as_array(), ERROR_MODELS["default"].as_array()])
    state, ref, prev = np.zeros((2, 5, 5)), np.zeros((2, 5, 5)), np.zeros((2, 2))
    for k in range(40):
        theta, d = rng.uniform(-3, 3, 2), rng.uniform(-0.01, 0.03, (2, 2))
        if k % 7 == 0:
            d[:, 1] = d[:, 0]  # straight: exact's tiny-turn branch
        ref = propagate(ref, theta, (d[:, 0], d[:, 1]), (prev[:, 0], prev[:, 1]), L, params, method)
        advance_covariance(state, theta, d, prev, np.full(2, 1 / L), params, METHODS.index(method))
        prev = d
    np.testing.assert_allclose(state, ref, rtol=1e-12, atol=1e-15 * np.abs(ref).max())


def _drive_env(env, steps=60):
    from benchmarks.calibrate_error_model import smooth_random_drive

    _, info = env.reset(seed=3)
    infos = [info]
    for action in smooth_random_drive(3, steps):
        infos.append(env.step(action)[-1])
    return infos


@pytest.mark.parametrize("method", ["paper", "exact"])
def test_wrapper_reports_the_offline_covariance(method):
    gym = pytest.importorskip("gymnasium")
    import diffdrive_env  # noqa: F401
    from deduction import DeadReckoning

    env = DeadReckoning(
        gym.make("DiffDrive-v0", scene="empty"), method=method, error_model="default"
    )
    infos = _drive_env(env)
    offline = covariance_along(env.trajectory(), ERROR_MODELS["default"])
    online = np.array([i["odometry"]["covariance"] for i in infos])
    np.testing.assert_allclose(online, offline, rtol=1e-9, atol=1e-20)
    assert not online[0].any()
    plain = DeadReckoning(gym.make("DiffDrive-v0", scene="empty"), method=method)
    assert "covariance" not in _drive_env(plain, 3)[-1]["odometry"]
    with pytest.raises(ValueError, match="error_model must be"):
        DeadReckoning(gym.make("DiffDrive-v0"), error_model="dani")


def test_vector_wrapper_reports_each_envs_covariance():
    gym = pytest.importorskip("gymnasium")
    import diffdrive_env  # noqa: F401
    from deduction import DeadReckoningVector

    models = [ERROR_MODELS["default"], MODEL]
    venv = DeadReckoningVector(
        gym.make_vec("DiffDrive-v0", num_envs=2, vectorization_mode="sync", scene="empty"),
        error_model=models,
    )
    _, info = venv.reset(seed=[3, 4])
    assert info["odometry"]["covariance"].shape == (2, 3, 3)
    for action in np.random.default_rng(0).uniform(0.1, 0.6, (40, 2, 2)):
        *_, info = venv.step(action)
    for i, model in enumerate(models):
        expected = covariance_along(venv.trajectory(i), model)[-1]
        np.testing.assert_allclose(info["odometry"]["covariance"][i], expected, rtol=1e-9)
    with pytest.raises(ValueError, match="one per env"):
        DeadReckoningVector(
            gym.make_vec("DiffDrive-v0", num_envs=2, vectorization_mode="sync"),
            error_model=models[:1],
        )


def test_final_nees_equals_nees_along():
    from deduction.covariance import final_nees

    for method in METHODS:
        travels = _travels(50, 5)
        true = deduce(travels - _simulate_one(travels, MODEL, 5), 1.0, 1.0, L, method)
        traj = _trajectory(travels, method, true=true)
        assert final_nees(traj, MODEL) == pytest.approx(nees_along(traj, MODEL)[-1], rel=1e-9)
    assert math.isnan(final_nees(_trajectory(_travels(1), "paper"), MODEL))


def test_nav_env_reports_the_covariance_of_its_own_odometry():
    gym = pytest.importorskip("gymnasium")
    import diffdrive_env  # noqa: F401
    from deduction import DeadReckoning

    nav = gym.make("DiffDriveNav-v0", scene="empty", odometry_error_model="default")
    env = DeadReckoning(nav, method="midpoint", error_model="default")  # the nav env's method
    infos = _drive_env(env, 40)
    assert not infos[0]["odometry_covariance"].any()
    for info in infos[1:]:
        np.testing.assert_allclose(info["odometry_pose"], info["odometry"]["pose"], rtol=1e-12)
        np.testing.assert_allclose(
            info["odometry_covariance"], info["odometry"]["covariance"], rtol=1e-12, atol=1e-24
        )
    venv = gym.make_vec(
        "DiffDriveNav-v0", num_envs=3, vectorization_mode="vector_entry_point",
        odometry_error_model=MODEL,
    )  # fmt: skip
    venv.reset(seed=0)
    *_, info = venv.step(np.full((3, 2), 0.5))
    *_, info = venv.step(np.full((3, 2), 0.5))
    assert info["odometry_covariance"].shape == (3, 3, 3) and info["odometry_covariance"].any()
    assert "odometry_covariance" not in gym.make("DiffDriveNav-v0").reset(seed=0)[1]
    with pytest.raises(ValueError, match="odometry_error_model"):
        gym.make("DiffDriveNav-v0", odometry_error_model="dani")
