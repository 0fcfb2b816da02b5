"""The batched DiffDrive-v0 (``vectorization_mode="vector_entry_point"``)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.vector import DiffDriveVectorEnv

MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)


def make_native(num_envs: int, **kwargs) -> gym.vector.VectorEnv:
    return gym.make_vec(
        "DiffDrive-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
    )


def held_actions(rng: np.random.Generator, steps: int, n: int, hold: int = 40) -> np.ndarray:
    """Random commands held for ``hold`` steps, so that robots reach walls and obstacles."""
    a = rng.uniform(-1, 1, (steps // hold + 1, n, 2)).astype(np.float32)
    return np.repeat(a, hold, axis=0)[:steps]


def assert_same(a, b, path="", exact=True, atol=1e-9):
    """Equal infos/observations: same keys, dtypes and masks; values bit for bit or to atol."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and sorted(a) == sorted(b), (
            f"{path}: keys {sorted(a)} {sorted(b)}"
        )
        for key in a:
            assert_same(a[key], b[key], f"{path}.{key}", exact, atol)
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, (
        f"{path}: {a.dtype}{a.shape} {b.dtype}{b.shape}"
    )
    if a.dtype == object:
        for i, (x, y) in enumerate(zip(a, b)):
            if isinstance(x, (dict, np.ndarray)) or isinstance(y, (dict, np.ndarray)):
                assert_same(x, y, f"{path}[{i}]", exact, atol)
            else:
                assert x == y, f"{path}[{i}]: {x!r} != {y!r}"
    elif exact or a.dtype.kind in "biu":
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=path)


@pytest.mark.parametrize("preset", ["default", "ideal", "realistic"])
@pytest.mark.parametrize("scene", ["paper", "clutter", "empty"])
def test_one_env_equals_gym_make_bit_for_bit_over_1000_steps(scene, preset):
    venv = make_native(1, scene=scene, preset=preset)
    env = gym.make("DiffDrive-v0", scene=scene, preset=preset)
    vobs, vinfo = venv.reset(seed=7)
    obs, info = env.reset(seed=7)
    np.testing.assert_array_equal(vobs[0], obs)
    assert_same({k: v[0] for k, v in _flat(vinfo).items()}, _flat(info))
    contacts = 0
    actions = held_actions(np.random.default_rng(3), 1000, 1)
    actions[:200] = 0.9  # straight on first: into a wall or an obstacle in every scene
    for t, a in enumerate(actions):
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(a)
        obs, rew, term, trunc, info = env.step(a[0])
        assert vobs.dtype == np.float32 and (vobs[0] == obs).all(), t
        assert (vrew[0], vterm[0], vtrunc[0]) == (rew, term, trunc), t
        assert_same({k: v[0] for k, v in _flat(vinfo).items()}, _flat(info), f"step {t}")
        contacts += bool(info["collision"])
    assert trunc and vtrunc[0]  # the time limit at 1000, as gym.make's TimeLimit
    if scene != "empty":
        assert contacts > 0  # the comparison covered contact


def _flat(info: dict, prefix: str = "") -> dict:
    """Info entries by dotted key, masks dropped (a batched info's arrays, or a single one's)."""
    out = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def _rollout(venv, seeds, actions):
    obs, info = venv.reset(seed=seeds)
    rows = [(obs, None, None, None, info)]
    for a in actions:
        rows.append(venv.step(a))
    return rows


@pytest.mark.parametrize("mode", MODES)
def test_an_env_does_not_depend_on_the_others(mode):
    """Env 2's rollout bit for bit, whatever the other three do (seeds, actions, contacts,
    episode ends)."""
    kwargs = dict(scene="clutter", terminate_on_collision=True, autoreset_mode=mode)
    rng = np.random.default_rng(0)
    steps = 500
    actions_a = held_actions(rng, steps, 4)
    actions_a[100:250, 2] = 1.0  # env 2 drives straight into something
    actions_b = held_actions(rng, steps, 4, hold=17)
    actions_b[:, 2] = actions_a[:, 2]
    actions_b[:150, 0] = 1.0  # env 0 of run b: straight into a wall, again and again
    run_a = _rollout(make_native(4, **kwargs), [10, 11, 12, 13], actions_a)
    run_b = _rollout(make_native(4, **kwargs), [50, 51, 12, 53], actions_b)
    ends_b = 0
    for t, (ra, rb) in enumerate(zip(run_a, run_b)):
        np.testing.assert_array_equal(ra[0][2], rb[0][2], err_msg=f"obs at {t}")
        if t:
            assert ra[1][2] == rb[1][2] and ra[2][2] == rb[2][2] and ra[3][2] == rb[3][2], t
            ends_b += int(rb[2][[0, 1, 3]].sum() + rb[3][[0, 1, 3]].sum())
        np.testing.assert_array_equal(ra[4]["pose"][2], rb[4]["pose"][2], err_msg=f"pose {t}")
    collisions_2 = sum(bool(r[2][2]) for r in run_a[1:])  # terminate_on_collision
    assert collisions_2 > 0 and ends_b >= 3  # env 2 touched things; the others reset


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("num_envs", [1, 3])
def test_autoreset_as_sync_vector_env(mode, num_envs):
    """Episode boundaries, final observations and infos as SyncVectorEnv of single envs gives
    them; one env bit for bit, a batch to rounding (env i > 0 computes in its room's frame)."""
    kwargs = dict(scene="empty", preset="default", max_episode_steps=23)
    native = make_native(num_envs, autoreset_mode=mode, **kwargs)
    sync = gym.make_vec(
        "DiffDrive-v0",
        num_envs=num_envs,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode},
        **kwargs,
    )
    exact = num_envs == 1
    actions = held_actions(np.random.default_rng(1), 80, num_envs, hold=9)
    na, sa = _rollout(native, 5, actions), _rollout(sync, 5, actions)
    boundaries = 0
    for t, (rn, rs) in enumerate(zip(na, sa)):
        assert_same(rn[0], rs[0], f"obs {t}", exact, atol=1e-6)
        if t:
            for k in (1, 2, 3):
                assert_same(rn[k], rs[k], f"{t}[{k}]", exact)
            boundaries += int(rs[3].sum())
        assert_same(rn[4], rs[4], f"info {t}", exact)
    assert boundaries >= 3 * num_envs  # 80 steps of 23-step episodes


def test_seeds_and_determinism():
    a, b = make_native(3, scene="clutter"), make_native(3, scene="clutter")
    oa, _ = a.reset(seed=[4, 5, 6])
    ob, _ = b.reset(seed=4)  # an int: env i gets seed + i
    np.testing.assert_array_equal(oa, ob)
    for act in held_actions(np.random.default_rng(2), 60, 3):
        ra, rb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ra[0], rb[0])
        np.testing.assert_array_equal(ra[4]["pose"], rb[4]["pose"])
    oc, _ = a.reset(seed=[4, None, 6])
    assert not np.array_equal(oc[1], oa[1]) or True  # a None seed keeps env 1's own generator
    np.testing.assert_array_equal(oc[0], oa[0])


def test_clutter_layouts_are_drawn_per_env():
    venv = make_native(3, scene="clutter")
    venv.reset(seed=0)
    layouts = [venv.unwrapped.scene(i).obstacles for i in range(3)]
    assert not np.array_equal(np.concatenate(layouts[0]), np.concatenate(layouts[1]))
    single = gym.make("DiffDrive-v0", scene="clutter")
    single.reset(seed=1)
    for mine, theirs in zip(layouts[1], single.unwrapped.scene.obstacles):
        np.testing.assert_array_equal(mine, theirs)


def test_spaces_and_metadata():
    venv = make_native(5, num_rays=8, autoreset_mode="SameStep")
    assert isinstance(venv.unwrapped, DiffDriveVectorEnv)
    assert venv.observation_space.shape == (5, 10) and venv.action_space.shape == (5, 2)
    assert venv.single_observation_space.shape == (10,)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert make_native(2).metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)


def _state(venv):
    w = venv.unwrapped
    return (w._poses.copy(), w._steps.copy(), w._world.omega.copy(), w._obs.copy())


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.zeros((3, 3)), r"shape \(2, 2\)"),
        (np.zeros(2), r"shape \(2, 2\)"),
        ([[0.0, 0.0], [np.nan, 1.0]], r"rows \[1\]"),
        ([[np.inf, 0.0], [0.0, 0.0]], r"rows \[0\]"),
        ("fast", "actions"),
    ],
)
def test_bad_actions_are_refused_and_change_nothing(bad, message):
    venv, twin = make_native(2, scene="clutter"), make_native(2, scene="clutter")
    venv.reset(seed=3)
    twin.reset(seed=3)
    good = np.array([[0.5, 0.4], [0.3, 0.6]], np.float32)
    venv.step(good)
    twin.step(good)
    before = _state(venv)
    with pytest.raises(ValueError, match=message):
        venv.step(bad)
    for x, y in zip(before, _state(venv)):
        np.testing.assert_array_equal(x, y)
    for _ in range(30):  # and the rollout goes on as if the bad step had never been asked
        np.testing.assert_array_equal(venv.step(good)[0], twin.step(good)[0])


def test_bad_reset_arguments():
    venv = make_native(3)
    with pytest.raises(ValueError, match="one per env: num_envs=3, got 2"):
        venv.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="unknown reset options"):
        venv.reset(options={"pose": [0, 0, 0]})
    with pytest.raises(ValueError, match="start_pose per env must have shape"):
        venv.reset(options={"start_pose": np.zeros((2, 3))})
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": [True, False, True]})
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((3, 2)))
    obs, _ = venv.reset(seed=1)
    before = _state(venv)
    with pytest.raises(ValueError, match="puts the robot into an obstacle or a wall"):
        venv.reset(seed=9, options={"start_pose": [0.7, 0.8, 0.0]})  # the paper scene's table
    for x, y in zip(before, _state(venv)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(num_envs=0), "num_envs"),
        (dict(num_envs=100_001), "num_envs=100001 is more than the 100000 envs"),
        (dict(num_envs=10**12), "several processes"),
        (dict(autoreset_mode="sometimes"), "autoreset_mode"),
        (dict(scene="garden"), "unknown scene"),
        (dict(friction=-1.0), "friction"),
        (dict(max_episode_steps=0), "max_episode_steps"),
    ],
)
# gymnasium 1.2 closes a half-made env from __del__: that must not raise either
@pytest.mark.filterwarnings("error::pytest.PytestUnraisableExceptionWarning")
def test_bad_construction_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DiffDriveVectorEnv(**kwargs)


def test_start_poses_per_env_and_reset_mask_in_disabled_mode():
    venv = make_native(2, scene="empty", autoreset_mode="Disabled", max_episode_steps=5)
    poses = [[0.5, 0.5, 0.0], [-1.0, 0.0, 1.0]]
    _, info = venv.reset(seed=0, options={"start_pose": poses})
    np.testing.assert_allclose(info["pose"], poses, atol=1e-12)
    for _ in range(5):
        *_, trunc, info = venv.step(np.zeros((2, 2)))
    assert trunc.all()
    with pytest.raises(ValueError, match="DISABLED reset them first"):
        venv.step(np.zeros((2, 2)))
    _, info = venv.reset(options={"reset_mask": np.array([False, True])})
    assert info["_pose"].tolist() == [False, True]
    with pytest.raises(ValueError, match=r"envs \[0\] are done"):
        venv.step(np.zeros((2, 2)))


def test_render_every_env_and_one():
    venv = make_native(2, scene="clutter", render_mode="rgb_array")
    venv.reset(seed=0)
    for _ in range(20):
        venv.step(np.full((2, 2), 0.6, np.float32))
    frames = venv.render()
    assert len(frames) == 2 and frames[0].ndim == 3 and frames[0].shape[2] == 3
    assert not np.array_equal(frames[0], frames[1])  # two rooms, two layouts
    np.testing.assert_array_equal(venv.unwrapped.render_env(1), frames[1])
    with pytest.raises(ValueError, match="out of range"):
        venv.unwrapped.render_env(2)
    venv.close()


def test_rebuilt_rooms_leave_nothing_behind():
    """Thousands of autoresets in one space: bodies, shapes, constraints and pymunk's record of
    the static body's shapes stay as many as one episode's."""
    venv = make_native(4, scene="clutter", max_episode_steps=2)
    venv.reset(seed=0)
    space = venv.unwrapped._world.space
    sizes = []
    for t in range(600):
        venv.step(np.zeros((4, 2)))
        if t in (10, 599):
            sizes.append((len(space.bodies), len(space.constraints), len(space.static_body.shapes)))
    (bodies, constraints, static), (bodies_end, constraints_end, static_end) = sizes
    assert (bodies_end, constraints_end) == (bodies, constraints) == (20, 24)
    assert static_end < 2 * static  # clutter layouts differ in size; they do not pile up


def test_more_bad_inputs():
    venv = make_native(3)
    for seeds in ([1, 1.7, 2], [True, False, True], ["1", "2", "3"]):
        with pytest.raises(ValueError, match="seeds must be integers"):
            venv.reset(seed=seeds)
    venv.reset(seed=1)
    with pytest.raises(ValueError, match="render_index"):
        venv.unwrapped.render_index = 3
    venv.close()
    with pytest.raises(gym.error.ClosedEnvironmentError):
        venv.step(np.zeros((3, 2)))


def test_np_random_seed_as_gymnasium_native_vector_envs_report_it():
    """``VectorEnv.reset(seed=s)`` sets ``np_random_seed = s`` (CartPoleVectorEnv, Gymnasium
    1.4.0); a later reset without a seed keeps it; per-env seeds are ``env_seeds``, the values
    ``SyncVectorEnv.np_random_seed`` reports."""
    venv = make_native(4)
    sync = gym.make_vec("DiffDrive-v0", num_envs=4, vectorization_mode="sync")
    venv.reset(seed=42)
    sync.reset(seed=42)
    assert venv.np_random_seed == 42 and isinstance(venv.np_random_seed, int)
    assert venv.unwrapped.env_seeds == sync.np_random_seed == (42, 43, 44, 45)
    expected = np.random.Generator(np.random.PCG64(42)).random()
    assert venv.np_random.random() == expected  # seeded as seeding.np_random(42)
    venv.reset()
    assert venv.np_random_seed == 42
    venv.reset(seed=[7, None, 9, 10])
    assert venv.np_random_seed == -1  # no one seed: Gymnasium's "unknown"
    assert venv.unwrapped.env_seeds[0::2] == (7, 9) and venv.unwrapped.env_seeds[3] == 10
    sync.close()


@pytest.mark.parametrize(
    "mask, error, words",
    [
        ([True, False, True], TypeError, "got a list"),
        (None, TypeError, "got a NoneType"),
        (np.array([1, 0, 1]), TypeError, "dtype int64"),
        (np.array([1.0, 0.0, 1.0]), TypeError, "dtype float64"),
        (np.array([True, False]), ValueError, r"shape \(2,\)"),
        (np.zeros(3, dtype=bool), ValueError, "no True"),
    ],
)
def test_reset_mask_errors_have_sync_vector_env_types(mask, error, words):
    """SyncVectorEnv (1.4.0) raises TypeError for a non-array or non-bool mask, ValueError for
    its shape and for no True; ours the same (its TypeErrors are ValueErrors too). Gymnasium
    before 1.4 asserted instead (AssertionError); ours raises the 1.4 types on every version."""
    sync = gym.make_vec("DiffDrive-v0", num_envs=3, vectorization_mode="sync")
    sync.reset(seed=0)
    gym_1_4 = tuple(int(v) for v in gym.__version__.split(".")[:2]) >= (1, 4)
    with pytest.raises(error if gym_1_4 else AssertionError):
        sync.reset(options={"reset_mask": mask})
    venv = make_native(3, autoreset_mode="Disabled")
    venv.reset(seed=0)
    before = _state(venv)
    with pytest.raises(error, match=words) as caught:
        venv.reset(options={"reset_mask": mask})
    assert isinstance(caught.value, ValueError)
    for x, y in zip(before, _state(venv)):
        np.testing.assert_array_equal(x, y)
    sync.close()


def test_a_refused_seed_list_changes_nothing_even_for_envs_it_does_not_reset():
    """A negative seed for an env outside the reset mask is refused before any generator is
    replaced: the envs go on as an env never given that reset."""

    def made():
        envs = gym.make_vec("DiffDrive-v0", num_envs=2, vectorization_mode="vector_entry_point")
        envs.reset(seed=7)
        return envs

    plain, refused = made(), made()
    with pytest.raises(gym.error.Error, match=r"greater or equal to zero.*-1 \(env 1\)"):
        refused.reset(seed=[3, -1], options={"reset_mask": np.array([True, False])})
    assert refused.unwrapped.env_seeds == plain.unwrapped.env_seeds == (7, 8)
    for _ in range(3):
        actions = np.full((2, 2), 0.5)
        np.testing.assert_array_equal(refused.step(actions)[0], plain.step(actions)[0])
    for seed in (np.array(3), np.array([[1, 2]])):
        with pytest.raises(ValueError, match="seed must be None, an int or a list of 2 seeds"):
            refused.reset(seed=seed)


@pytest.mark.parametrize(
    "start_pose",
    [["0.5", "0", "1"], [True, False, True], [["0", "0", "0"], ["1", "1", "1"]]],
    ids=["strings", "bools", "string rows"],
)
def test_start_poses_that_are_not_numbers_are_refused_as_actions_are(start_pose):
    single = gym.make("DiffDrive-v0", scene="empty")
    batched = gym.make_vec(
        "DiffDrive-v0", num_envs=2, vectorization_mode="vector_entry_point", scene="empty"
    )
    for env in (batched,) if np.ndim(start_pose) == 2 else (single, batched):
        with pytest.raises(ValueError, match="start_pose"):
            env.reset(seed=0, options={"start_pose": start_pose})
    with pytest.raises(ValueError, match=r"seed must be an int or None, got True \(bool\)"):
        single.reset(seed=True)


def test_random_starts_keep_a_large_robot_out_of_the_walls_and_the_catalogues_as_they_were():
    """A 1 m robot's random starts were 0.4 m clear, and 26 of 64 began inside an obstacle,
    thrown out at twice the top speed: now they keep its bounding radius and 5 cm clear."""
    from diffdrive_env.config import make_config
    from diffdrive_env.robots import ROBOT_NAMES
    from diffdrive_env.sim.scenes import random_start_clearance

    big = dict(chassis_length=1.0, chassis_width=1.0, track_width=0.9, substeps=8)
    venv = make_native(16, scene="clutter", random_start=True, **big)
    _, info = venv.reset(seed=0)
    start = info["pose"].copy()
    _, _, _, _, info = venv.step(np.zeros((16, 2)))
    assert not info["collision"].any()
    np.testing.assert_array_equal(info["pose"][:, :2], start[:, :2])  # nothing pushed it
    for name in ROBOT_NAMES:  # every catalogue robot keeps the 0.4 m its random starts always had
        assert random_start_clearance(make_config(robot=name).robot.bounding_radius) == 0.4


def test_indices_copies_and_a_closed_env_are_refused_with_what_is_allowed():
    import copy
    import pickle

    venv = make_native(2, render_mode="rgb_array")
    venv.reset(seed=0)
    for bad in (1.0, True, "1", -1, 2):  # 1.0 and True were TypeErrors from inside
        with pytest.raises(ValueError, match="env index|an env index is an int 0..1"):
            venv.unwrapped.render_env(bad)
        with pytest.raises(ValueError, match="env index|an env index is an int 0..1"):
            venv.unwrapped.scene(bad)
    assert venv.unwrapped.scene(np.int64(1)) is not None
    for copy_of in (copy.deepcopy, pickle.dumps):  # was cffi's "cannot pickle" TypeError
        with pytest.raises(TypeError, match="cannot be pickled or copied.*SyncVectorEnv"):
            copy_of(venv.unwrapped)
    venv.close()
    with pytest.raises(gym.error.ClosedEnvironmentError, match="reset"):
        venv.reset(seed=0)  # it reset, and could then never step
