"""stable-baselines3 on the batched env: Gymnasium vector envs behind SB3's ``VecEnv``.

    from baselines.sb3_vec import make_sb3_vec_env
    venv = make_sb3_vec_env(num_envs=16, scene="clutter")
    PPO("MlpPolicy", venv).learn(100_000)

SB3's ``VecEnv`` semantics: a done env is reset in the same step, the observation returned is
the new episode's first, and ``infos[i]["terminal_observation"]`` holds the last one of the
episode that ended (``infos[i]["TimeLimit.truncated"]`` whether the time limit ended it). That
is Gymnasium's ``SAME_STEP`` autoreset mode, so the adapter asks the vector env for it and
refuses a vector env in another mode. Several vector envs (say one per scene) are concatenated
into one ``VecEnv``. ``infos`` carries only what SB3 reads (the two keys above, at episode
ends), not the env's per-step info arrays: building N dicts a step would cost more than the
batching saves. Use the Gymnasium vector env directly when you need those.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import diffdrive_env  # noqa: F401  (registers the ids)


class VectorEnvAdapter(VecEnv):
    """One SB3 ``VecEnv`` over Gymnasium vector envs in ``SAME_STEP`` mode (same spaces)."""

    def __init__(self, vector_envs: gym.vector.VectorEnv | Sequence[gym.vector.VectorEnv]):
        envs = [vector_envs] if isinstance(vector_envs, gym.vector.VectorEnv) else list(vector_envs)
        if not envs:
            raise ValueError("VectorEnvAdapter needs at least one vector env")
        for env in envs:
            if not isinstance(env, gym.vector.VectorEnv):
                raise ValueError(f"not a gymnasium.vector.VectorEnv: {env!r}")
            mode = env.metadata.get("autoreset_mode")
            if mode != AutoresetMode.SAME_STEP:
                raise ValueError(
                    f"SB3 resets a done env in the same step: make the vector env with "
                    f"autoreset_mode=AutoresetMode.SAME_STEP (this one has {mode!r})"
                )
            if (env.single_observation_space, env.single_action_space) != (
                envs[0].single_observation_space,
                envs[0].single_action_space,
            ):
                raise ValueError("all vector envs must have the same single spaces")
        self.vector_envs = envs
        self._bounds = np.cumsum([0] + [env.num_envs for env in envs])
        super().__init__(
            int(self._bounds[-1]), envs[0].single_observation_space, envs[0].single_action_space
        )
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        parts = []
        for k, env in enumerate(self.vector_envs):
            lo, hi = self._bounds[k], self._bounds[k + 1]
            seeds, options = self._seeds[lo:hi], self._options[lo:hi]
            if any(o != options[0] for o in options):
                raise ValueError(
                    "the envs of one batched env reset with the same options: set_options() "
                    f"per env differs within envs {lo}..{hi - 1}"
                )
            obs, _ = env.reset(
                seed=None if all(s is None for s in seeds) else list(seeds),
                options=dict(options[0]) or None,
            )
            parts.append(obs)
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(parts)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs_parts, rew_parts, done_parts = [], [], []
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for k, env in enumerate(self.vector_envs):
            lo, hi = self._bounds[k], self._bounds[k + 1]
            obs, reward, terminated, truncated, info = env.step(self._actions[lo:hi])
            done = terminated | truncated
            for i in np.flatnonzero(done).tolist():
                infos[lo + i] = {
                    "terminal_observation": info["final_obs"][i],
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                }
            obs_parts.append(obs)
            rew_parts.append(reward)
            done_parts.append(done)
        return (
            np.concatenate(obs_parts),
            np.concatenate(rew_parts).astype(np.float32),
            np.concatenate(done_parts),
            infos,
        )

    def close(self) -> None:
        for env in self.vector_envs:
            env.close()

    def _where(self, indices: Any) -> list[tuple[gym.vector.VectorEnv, int]]:
        out = []
        for i in self._get_indices(indices):
            k = int(np.searchsorted(self._bounds, i, side="right") - 1)
            out.append((self.vector_envs[k], i - int(self._bounds[k])))
        return out

    def get_images(self) -> list[Any]:
        """Every env's frame (vector envs made with ``render_mode="rgb_array"``)."""
        frames: list[Any] = []
        for env in self.vector_envs:
            if env.render_mode != "rgb_array":
                raise ValueError(
                    f"get_images needs render_mode='rgb_array', the vector env has "
                    f"{env.render_mode!r}"
                )
            frames.extend(env.render())
        return frames

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """The attribute of the vector env holding each index (it is shared by its envs)."""
        return [getattr(env.unwrapped, attr_name) for env, _ in self._where(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        raise AttributeError("the batched envs' attributes are shared; set them on the vector env")

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list:
        """Calls the method once on each vector env holding an index (its envs share it), and
        gives its result for each of those indices."""
        results: dict[int, Any] = {}
        out = []
        for env, _ in self._where(indices):
            if id(env) not in results:
                results[id(env)] = getattr(env.unwrapped, method_name)(*args, **kwargs)
            out.append(results[id(env)])
        return out

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]


def make_sb3_vec_env(
    num_envs: int | dict[str, int] = 4, env_id: str = "DiffDrive-v0", **kwargs: Any
) -> VectorEnvAdapter:
    """The native batched env as an SB3 ``VecEnv``.

    ``num_envs`` an int, or a dict of scene -> number of envs (one native vector env each, in
    that order), e.g. ``{"clutter": 12, "paper": 4}``; ``kwargs`` go to every ``make_vec``.
    """
    if isinstance(num_envs, dict) and "scene" in kwargs:
        raise ValueError(
            "give the scenes as the keys of num_envs (e.g. {'clutter': 12, 'paper': 4}) or as "
            "scene=..., not both"
        )
    groups = num_envs if isinstance(num_envs, dict) else {kwargs.pop("scene", "paper"): num_envs}
    envs = [
        gym.make_vec(
            env_id,
            num_envs=n,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP,
            scene=scene,
            **kwargs,
        )
        for scene, n in groups.items()
    ]
    return VectorEnvAdapter(envs)
