"""Actions must be real numbers (issue 16, item 5): every env refuses the rest, changing nothing.

``np.asarray(action, dtype=float)`` turned ``"0.5"`` into 0.5, ``True`` into 1.0 and a complex
action into its real part (with only a ``ComplexWarning``); each is now an ``InputTypeError``,
which is the ``ValueError`` the contract promises (and the ``TypeError`` Gymnasium raises).
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.envs.checks import InputTypeError

N = 2  # batched envs


def bad_actions(shape: tuple[int, ...]) -> dict[str, tuple[object, str]]:
    """Each refused type, with the words its message must contain."""
    ones = np.full(shape, 0.5)
    nested = ones.tolist()
    with_bool = [True] + nested[1:] if len(shape) == 1 else [[True, 0.5]] + nested[1:]
    return {
        "complex": (ones.astype(np.complex128) + 0.1j, "complex values"),
        "complex-no-imag": (ones.astype(np.complex64), "complex values"),
        "string": (np.full(shape, "0.5"), "string values"),
        "string-list": (np.full(shape, "0.5").tolist(), "string values"),
        "string-scalar": ("0.5", "string values"),
        "bytes": (np.full(shape, b"0.5"), "bytes values"),
        "bool": (np.ones(shape, dtype=bool), "bool values"),
        "bool-in-list": (with_bool, "must not hold bools"),
        "np.bool_-in-list": (
            [np.True_] + nested[1:] if len(shape) == 1 else [[np.True_, 0.5]] + nested[1:],
            "must not hold bools",
        ),
        "object": (ones.astype(object), "object values"),
        "none-in-list": (
            [None] + nested[1:] if len(shape) == 1 else [[None, 0.5]] + nested[1:],
            "object values",
        ),
        "ragged": ([[0.5], [0.5, 0.5]] if len(shape) == 2 else [[0.5], 0.5], "not an array"),
        "scalar": (0, "the scalar 0"),
    }


def single(env_id: str) -> gym.Env:
    env = gym.make(env_id, scene="clutter", preset="realistic").unwrapped
    env.reset(seed=11)
    return env


def step_single(env, action):
    obs, reward, terminated, truncated, info = env.step(action)
    return obs, reward, info["pose"], info["wheel_speeds"], info["encoder_ticks"]


def batched(env_id: str) -> gym.vector.VectorEnv:
    env = gym.make_vec(
        env_id,
        num_envs=N,
        vectorization_mode="vector_entry_point",
        scene="clutter",
        preset="realistic",
    )
    env.reset(seed=11)
    return env


def step_batched(env, action):
    obs, reward, terminated, truncated, info = env.step(action)
    return obs, reward, info["pose"], info["wheel_speeds"], info["encoder_ticks"]


def batched_ids() -> list[str]:
    """The ids that have a native batched env (``vector_entry_point``)."""
    return [i for i in diffdrive_env.ENV_IDS if gym.spec(i).vector_entry_point is not None]


CASES = [(env_id, "single") for env_id in diffdrive_env.ENV_IDS] + [
    (env_id, "batched") for env_id in batched_ids()
]


@pytest.mark.parametrize("env_id, kind", CASES, ids=[f"{i}-{k}" for i, k in CASES])
def test_every_non_real_action_is_refused_and_changes_nothing(env_id, kind):
    make, step = (single, step_single) if kind == "single" else (batched, step_batched)
    shape = (2,) if kind == "single" else (N, 2)
    env, twin = make(env_id), make(env_id)
    good = np.full(shape, 0.6)
    good[..., 1] = 0.3
    for x, y in zip(step(env, good), step(twin, good)):
        np.testing.assert_array_equal(x, y)
    for name, (action, words) in bad_actions(shape).items():
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no ComplexWarning either: refused before casting
            with pytest.raises(ValueError, match="real numbers") as caught:
                step(env, action)
        message = str(caught.value)
        assert isinstance(caught.value, InputTypeError) and isinstance(caught.value, TypeError)
        assert words in message, (name, message)
        assert f"shape {shape}" in message, (name, message)  # says what is allowed
        # and the rollout goes on as if the bad step had never been asked, bit for bit
        for x, y in zip(step(env, good), step(twin, good)):
            np.testing.assert_array_equal(x, y, err_msg=name)
    env.close()
    twin.close()


@pytest.mark.parametrize("kind", ["single", "batched"])
def test_real_numbers_of_every_numpy_kind_are_accepted_as_their_float(kind):
    """int, unsigned, float16/32/64 and Python ints step exactly like the float64 action."""
    make, step = (single, step_single) if kind == "single" else (batched, step_batched)
    shape = (2,) if kind == "single" else (N, 2)
    reference = make("DiffDrive-v0")
    ref = step(reference, np.ones(shape))
    for action in (
        np.ones(shape, np.int8),
        np.ones(shape, np.uint64),
        np.ones(shape, np.float16),
        np.ones(shape, np.float32),
        np.ones(shape, np.int64).tolist(),
    ):
        env = make("DiffDrive-v0")
        for x, y in zip(step(env, action), ref):
            np.testing.assert_array_equal(x, y)


def test_python_ints_beyond_int64_are_real_numbers_too():
    """numpy holds them as objects; they are numbers all the same, clipped like any other."""
    single = gym.make("DiffDrive-v0")
    single.reset(seed=0)
    assert single.step([2**70, 0])[4]["wheel_speeds_cmd"].tolist() == [15.7, 0.0]
    batched = gym.make_vec("DiffDrive-v0", num_envs=2, vectorization_mode="vector_entry_point")
    batched.reset(seed=0)
    commands = batched.step([[2**70, -(2**70)], [0, 0.5]])[4]["wheel_speeds_cmd"]
    assert commands.tolist() == [[15.7, -15.7], [0.0, 7.85]]
    with pytest.raises(InputTypeError, match="object values"):
        single.step([2**70, "a"])


def test_ints_beyond_float64_are_refused_as_values_with_nothing_changed():
    """10**400 has no float64: a ValueError (not Python's OverflowError) for an action and a
    start pose, in the single and the batched env, and the next step is as if it never came."""
    huge = 10**400
    single, fresh = gym.make("DiffDriveNav-v0"), gym.make("DiffDriveNav-v0")
    single.reset(seed=2)
    fresh.reset(seed=2)
    with pytest.raises(ValueError, match="beyond float64's range"):
        single.step([huge, 0])
    with pytest.raises(ValueError, match="beyond float64's range"):
        single.reset(options={"start_pose": [huge, 1.0, 0.0]})
    assert single.step([0.5, 0.5])[0].tolist() == fresh.step([0.5, 0.5])[0].tolist()
    batched = gym.make_vec("DiffDrive-v0", num_envs=2, vectorization_mode="vector_entry_point")
    batched.reset(seed=0)
    with pytest.raises(ValueError, match="beyond float64's range"):
        batched.step([[huge, 0], [0, 0]])
    with pytest.raises(ValueError, match="beyond float64's range"):
        batched.reset(options={"start_pose": [[huge, 1.0, 0.0]] * 2})
