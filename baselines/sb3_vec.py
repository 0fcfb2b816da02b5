"""stable-baselines3 on the batched env: Gymnasium vector envs behind SB3's ``VecEnv``.

    from baselines.sb3_vec import make_sb3_vec_env
    venv = make_sb3_vec_env(num_envs=16, scene="clutter")
    PPO("MlpPolicy", venv).learn(100_000)

SB3's ``VecEnv`` semantics: a done env is reset in the same step, the observation returned is
the new episode's first, and ``infos[i]["terminal_observation"]`` holds the last one of the
episode that ended (``infos[i]["TimeLimit.truncated"]`` whether the time limit ended it). That
is Gymnasium's ``SAME_STEP`` autoreset mode, so the adapter asks the vector env for it and
refuses a vector env in another mode. Several vector envs (say one per scene) are concatenated
into one ``VecEnv``.

``infos[i]`` at the end of an episode is that episode's last ``info``, as the single env's
(every key it documents: ``collision``, ``t``, ``dt``, ``drift_m`` under ``DeadReckoningVector``,
``goals_hit`` of the nav env, ...), plus SB3's two keys, so ``VecMonitor(venv,
info_keywords=("collision", "drift_m"))`` logs them; ``reset_infos[i]`` is env ``i``'s latest
reset ``info``, as ``DummyVecEnv`` keeps it. Other steps' ``infos`` are empty: building N dicts a
step would cost more than the batching saves (use the Gymnasium vector env for those).

``set_attr`` as ``DummyVecEnv``'s (which sets on each env's outermost wrapper): a name the
batched env does not have is kept per env by the adapter, and ``get_attr`` returns it; of the
batched env's own attributes, those in ``SETTABLE`` are set on it when the indices cover all its
envs (its envs share them), and the others are refused with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

import diffdrive_env  # noqa: F401  (registers the ids)
from diffdrive_env.envs.checks import check_actions
from diffdrive_env.vector.env import env_info

# The batched env's attributes that may be changed after construction (validated by it).
SETTABLE = ("max_episode_steps", "random_start", "render_index")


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
        # set_attr's names of the user's, per env (before super().__init__, which reads attrs)
        self._own_attrs: list[dict[str, Any]] = [{} for _ in range(int(self._bounds[-1]))]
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
            try:
                obs, info = env.reset(
                    seed=None if all(s is None for s in seeds) else list(seeds),
                    options=dict(options[0]) or None,
                )
            except ValueError as e:  # a start pose in one group's wall is known only there
                done = f"; envs 0..{lo - 1} were reset already" if lo else ""
                raise ValueError(f"envs {lo}..{hi - 1}: {e}{done}") from None
            for i in range(hi - lo):
                self.reset_infos[lo + i] = env_info(info, i)
            parts.append(obs)
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(parts)

    def step_async(self, actions: np.ndarray) -> None:
        shape = (self.num_envs, *self.action_space.shape)
        act = check_actions(actions, shape, "actions (num_envs, (left, right))")
        if act.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got shape {act.shape}")
        finite = np.isfinite(act.reshape(self.num_envs, -1)).all(axis=1)
        if not finite.all():  # here, not in a batched env's step after the ones before it
            rows = np.flatnonzero(~finite).tolist()
            raise ValueError(
                f"actions must be finite: rows {rows} are not ({act[rows].tolist()}); no env "
                "was stepped"
            )
        self._actions = act

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs_parts, rew_parts, done_parts = [], [], []
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for k, env in enumerate(self.vector_envs):
            lo, hi = self._bounds[k], self._bounds[k + 1]
            obs, reward, terminated, truncated, info = env.step(self._actions[lo:hi])
            done = terminated | truncated
            for i in np.flatnonzero(done).tolist():
                infos[lo + i] = {
                    **env_info(info["final_info"], i),
                    "terminal_observation": info["final_obs"][i],
                    "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                }
                self.reset_infos[lo + i] = env_info(info, i)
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
        """Per index: the value ``set_attr`` gave that env, else the attribute of the vector env
        holding it (shared by its envs)."""
        out = []
        for i, (env, _) in zip(self._get_indices(indices), self._where(indices)):
            own = self._own_attrs[i]
            out.append(own[attr_name] if attr_name in own else getattr(env.unwrapped, attr_name))
        return out

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set ``attr_name`` for the envs of ``indices`` (all by default).

        Raises:
            AttributeError: for an attribute of the batched env that cannot be changed (not
                in ``SETTABLE``), or one shared by envs of which ``indices`` names only some.
            ValueError: from the batched env, for a bad value of a settable attribute.
        """
        chosen = self._get_indices(indices)
        targets = self._where(indices)
        shared = [env for env, _ in targets if hasattr(env.unwrapped, attr_name)]
        if not shared:  # a name of the user's: kept per env, as on DummyVecEnv's wrappers
            for i in chosen:
                self._own_attrs[i][attr_name] = value
            return
        if attr_name not in SETTABLE:
            raise AttributeError(
                f"{attr_name!r} is an attribute of the batched env fixed at construction (it "
                f"sizes or configures the simulation of all its envs); make a new env to change "
                f"it. Settable: {', '.join(SETTABLE)}"
            )
        for k in range(len(self.vector_envs)):
            lo, hi = int(self._bounds[k]), int(self._bounds[k + 1])
            touched = {i for i in chosen if lo <= i < hi}
            if touched and touched != set(range(lo, hi)):
                raise AttributeError(
                    f"{attr_name!r} is shared by envs {lo}..{hi - 1} (one batched env): set it "
                    f"for all of them or for none, not only {sorted(touched)}"
                )
        for env in dict.fromkeys(shared):  # each vector env once, in order
            setattr(env.unwrapped, attr_name, value)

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
    groups = num_envs if isinstance(num_envs, dict) else {kwargs.pop("scene", None): num_envs}
    envs = [
        gym.make_vec(
            env_id,
            num_envs=n,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP,
            **({} if scene is None else {"scene": scene}),  # None: the id's default scene
            **kwargs,
        )
        for scene, n in groups.items()
    ]
    return VectorEnvAdapter(envs)
