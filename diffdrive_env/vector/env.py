"""DiffDrive-v0 batched: N robots in one process, stepped together (a native VectorEnv)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from deduction.checks import integer
from diffdrive_env.config import EnvConfig, make_config, solver_iterations
from diffdrive_env.envs.checks import InputTypeError, check_actions, shown
from diffdrive_env.envs.core import (
    CommandDelay,
    add_masks,
    drop_row,
    env_info,
    observation_bounds,
    robot_info,
    step_info,
    write_observations,
)
from diffdrive_env.envs.diffdrive import (
    check_scene_and_render_mode,
    draw_episode,
    own_keywords,
    renderer_for,
    validate_pose,
)
from diffdrive_env.sim.draws import GeneratorDraws
from diffdrive_env.sim.raycast import EdgeTable, cast_many
from diffdrive_env.sim.scenes import (
    ARENA_BOUNDS,
    free_space_grid,
    random_start_clearance,
    wall_boxes,
)
from diffdrive_env.sim.sensors import Encoders, RangeSensor, add_noise_many, fan_angles
from diffdrive_env.sim.world import SENSOR_SETBACK, World
from diffdrive_env.tasks import EpisodeStart, RoamTask, StepInput, Task
from diffdrive_env.vector.batch_world import BatchWorld

_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)


# Every env is a room of one pymunk space in this process: memory and reset time grow with the
# count (about 50 kB and 2 ms an env), and a count far beyond any use would exhaust memory
# before the refusal of an allocation said why.
MAX_ENVS = 100_000


class DiffDriveVectorEnv(VectorEnv):
    """
    ## Description

    ``num_envs`` copies of ``DiffDrive-v0`` stepped together in one process: one pymunk space
    holds every robot, each in its own copy of its scene (``clutter`` layouts drawn per env from
    its seed); motors, traction targets, encoders, rewards and the range cast run as numpy over
    all robots. Each env is ``DiffDrive-v0`` as documented there: same spaces (batched), same
    keyword arguments, same ``info`` keys (as arrays, Gymnasium's vector convention with
    ``_key`` masks). Made by::

        gym.make_vec("DiffDrive-v0", num_envs=64, vectorization_mode="vector_entry_point",
                     scene="clutter", preset="realistic", autoreset_mode="SameStep")

    ## Equality with the single env

    ``num_envs=1`` gives the same numbers as ``gym.make("DiffDrive-v0")`` with the same seed,
    bit for bit. In a batch, env ``i``'s rollout does not depend on what the other envs do
    (their seeds, actions, contacts or resets), bit for bit. Env ``i`` of a batch of more than
    one computes in coordinates shifted to its room (and orders simultaneous contacts by a
    spatial hash), so it equals a single env only to rounding: the same physics, not the same
    bits (see ``diffdrive_env/vector/batch_world.py``).

    ## Autoreset

    ``metadata["autoreset_mode"]``: ``NEXT_STEP`` (default, Gymnasium's), ``SAME_STEP``
    (``final_obs`` and ``final_info`` in ``info``) or ``DISABLED`` (reset done envs with
    ``reset(options={"reset_mask": mask})``), exactly as ``SyncVectorEnv`` does them.
    Episodes are truncated after ``max_episode_steps`` (1000, from the registration);
    ``None`` means no time limit (unlike ``gym.make``'s ``max_episode_steps=None``, which
    keeps the registered 1000).

    ## Arguments

    ``num_envs``, ``max_episode_steps``, ``autoreset_mode``, ``render_mode``, ``scene``,
    ``preset``, ``robot`` and every config override ``gym.make("DiffDrive-v0", ...)`` takes;
    and, for training, ``random_start=True``: every episode starts at a random free pose of its
    scene (0.4 m clear, any heading) drawn from the env's generator, instead of the scene's
    start.
    ``reset(seed=int | list, options={"start_pose": [x, y, theta] or (N, 3)})``.
    ``max_episode_steps`` and ``random_start`` can be set between steps (validated).

    ## Seeds and errors, as Gymnasium's vector envs

    ``np_random_seed`` is the int seed of the last ``reset(seed=int)``, as native Gymnasium
    vector envs report it (-1 after a list of seeds); ``env_seeds`` holds each env's seed, what
    ``SyncVectorEnv.np_random_seed`` reports. Actions must be a ``(num_envs, 2)`` array of real
    numbers, ``options["reset_mask"]`` a numpy bool array: other types raise
    ``InputTypeError``, the ``TypeError`` SyncVectorEnv raises and a ``ValueError`` too; a
    wrong shape raises ``ValueError``. A refused call changes nothing.
    ``render()`` returns every env's frame (a tuple, as ``SyncVectorEnv``); ``render_env(i)``
    one env's.
    """

    metadata = {
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }
    reward_terms = RoamTask.reward_terms
    env_id = "DiffDrive-v0"

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = 1000,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        scene: str = "paper",
        preset: str = "default",
        random_start: bool = False,
        **overrides: Any,
    ):
        num_envs = integer(num_envs, "num_envs", 1)
        if num_envs > MAX_ENVS:
            raise ValueError(
                f"num_envs={num_envs} is more than the {MAX_ENVS} envs one batched env holds: "
                "each is a room of this process's one pymunk space (10,000 take about half a "
                "gigabyte and 20 s to reset); run larger batches in several processes"
            )
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"unknown autoreset_mode {autoreset_mode!r}; allowed: {[m.value for m in _MODES]}"
            ) from None
        check_scene_and_render_mode(scene, render_mode, self.metadata["render_modes"])
        self.config: EnvConfig = make_config(preset, _env_keywords=own_keywords(self), **overrides)
        if self.config.sensor.sensor_kind != "fan":
            raise ValueError(
                f"sensor_kind={self.config.sensor.sensor_kind!r}: the batched env casts the fan "
                "only (sensor_kind='fan'); run the swept sensor (the DaNI ids) in the single "
                "env, batched by gymnasium.make_vec(..., vectorization_mode='sync' or 'async')"
            )
        self.num_envs = int(num_envs)
        self.task: Task = self._make_task(self.config, overrides)
        self.max_episode_steps = max_episode_steps  # validated by the property's setter
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.render_mode = render_mode
        self.scene_name = scene
        self.preset = preset
        self.robot_name = overrides.get("robot", "dani")
        self.random_start = random_start
        self.arena_bounds = ARENA_BOUNDS

        cfg = self.config
        self.single_action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        low, high = observation_bounds(cfg.sensor.num_rays, self.task)
        self.single_observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)

        N = self.num_envs
        self._dt = cfg.sim.dt
        self._max_speed = cfg.robot.max_wheel_speed
        self._world = BatchWorld(
            N, cfg.sim.dt, cfg.sim.substeps, cfg.sim.traction_model, solver_iterations(cfg)
        )
        angles = fan_angles(cfg.sensor)
        self._rays = (np.cos(angles), np.sin(angles))
        self._table = EdgeTable(N, 4)
        self._rngs: list[np.random.Generator | None] = [None] * N
        self._noise_draws = GeneratorDraws()  # the range noise of all robots in one pass
        self._seeds: list[int | None] = [None] * N
        self._steps = np.zeros(N, dtype=np.int64)
        self._poses = np.zeros((N, 3))
        self._encoders = Encoders(cfg.encoder, N)
        self._command_delay = CommandDelay(N)
        self._sensor_offset = np.zeros(N)
        self._done = np.zeros(N, dtype=bool)
        self._started = False
        self._renderer: Any = None
        self._trails: list[list[tuple[float, float]]] = [[] for _ in range(N)]
        self._render_index = 0

    def _make_task(self, config: EnvConfig, overrides: dict[str, Any]) -> Task:
        RoamTask.check_overrides(overrides, self.env_id)
        return RoamTask(self.num_envs, config)

    @property
    def max_episode_steps(self) -> int | None:
        """Steps after which an episode is truncated (``None``: never); settable between
        steps (``set_attr`` of the SB3 adapter), taking effect at the next step."""
        return self._max_episode_steps

    @max_episode_steps.setter
    def max_episode_steps(self, value: int | None) -> None:
        self._max_episode_steps = None if value is None else integer(value, "max_episode_steps", 1)

    @property
    def random_start(self) -> bool:
        """Whether episodes start at a random free pose; settable, used from the next reset."""
        return self._random_start

    @random_start.setter
    def random_start(self, value: bool) -> None:
        if isinstance(value, np.bool_):
            value = bool(value)
        if not isinstance(value, bool):
            raise ValueError(f"random_start must be True or False, got {value!r}")
        self._random_start = value

    # -- reset --------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]``).

        ``seed``: ``None``, an int (env ``i`` gets ``seed + i``) or one seed (or None) per env.
        ``options``: ``start_pose`` ([x, y, theta] for every env, or one row per env) and
        ``reset_mask`` ((N,) bool).
        """
        if self.closed:
            raise gym.error.ClosedEnvironmentError("reset() called after close()")
        N = self.num_envs
        seeds = self._check_seeds(seed)
        options = dict(options or {}) if options is None or isinstance(options, dict) else options
        if not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {options!r}")
        unknown = set(options) - {"start_pose", "reset_mask"}
        if unknown:
            raise ValueError(
                f"unknown reset options {sorted(unknown)}; allowed: ['reset_mask', 'start_pose']"
            )
        mask = np.ones(N, dtype=bool)  # no reset_mask (an explicit None is refused)
        if "reset_mask" in options:
            mask = self._check_mask(options["reset_mask"])
        if not self._started and not mask.all():
            raise ValueError("the first reset must reset every env (no reset_mask)")
        starts = self._check_starts(options.get("start_pose"))
        slots = [i for i in range(N) if mask[i]]
        rngs, used = list(self._rngs), list(self._seeds)
        for i in slots:
            if seeds[i] is not None or rngs[i] is None:
                rngs[i], used[i] = seeding.np_random(seeds[i])  # refuses a negative seed
        episodes = self._draw(slots, rngs, starts)  # raises before anything changed
        self._rngs, self._seeds = rngs, used
        self._seed_vector_rng(seed)
        self._install(episodes)
        self._started = True
        self._done[mask] = False
        obs = self._reset_obs_all()
        info: dict[str, Any] = {}
        self._add_reset_info(info, slots)
        if self.render_mode == "human":
            self.render()
        return obs.copy(), info

    def _check_mask(self, mask: Any) -> np.ndarray:
        """``options["reset_mask"]`` checked as ``SyncVectorEnv`` checks it (the same exception
        types: ``InputTypeError`` is the ``TypeError`` it raises and a ``ValueError``)."""
        N = self.num_envs
        want = f"a numpy bool array of shape ({N},) with at least one True"
        if not isinstance(mask, np.ndarray):
            raise InputTypeError(
                f"options['reset_mask'] must be {want}, got a {type(mask).__name__}: {mask!r:.80}"
            )
        if mask.shape != (N,):
            raise ValueError(f"options['reset_mask'] must be {want}, got shape {mask.shape}")
        if mask.dtype != np.bool_:
            raise InputTypeError(
                f"options['reset_mask'] must be {want}, got dtype {mask.dtype}: "
                f"{mask.tolist()!r:.80}"
            )
        if not mask.any():
            raise ValueError(
                f"options['reset_mask'] must be {want}, got no True: {mask.tolist()!r:.80}"
            )
        return mask

    def _seed_vector_rng(self, seed: Any) -> None:
        """``np_random_seed`` and ``np_random`` as Gymnasium's native vector envs set them
        (``VectorEnv.reset``, e.g. ``CartPoleVectorEnv``): an int seed is reported as given
        (env ``i``'s own generator is seeded with ``seed + i``); a list of per-env seeds has no
        one seed, so it is reported as -1 (Gymnasium's "unknown") and ``np_random`` is seeded
        from the list; ``None`` keeps the last. The envs never draw from ``np_random``."""
        if seed is None:
            return
        if isinstance(seed, (int, np.integer)):
            super().reset(seed=int(seed))
            return
        entropy = [int(s) for s in seed if s is not None]
        if not entropy:  # [None, None, ...] seeds nothing, as None
            return
        self._np_random = np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy)))
        self._np_random_seed = -1

    @property
    def env_seeds(self) -> tuple[int | None, ...]:
        """The seed of each env's generator (as ``SyncVectorEnv.np_random_seed`` reports them):
        ``seed + i`` after ``reset(seed=seed)``, the list's entries after ``reset(seed=list)``;
        an env first reset without a seed has the random seed its generator was drawn with."""
        return tuple(self._seeds)

    def _check_seeds(self, seed: Any) -> list[int | None]:
        """Each env's seed (None: keep its generator), every entry checked before anything
        changes; a negative one is refused as Gymnasium's ``seeding.np_random`` refuses it."""
        N = self.num_envs
        if seed is None:
            return [None] * N
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seeds: list[int | None] = [int(seed) + i for i in range(N)]
        elif isinstance(seed, (list, tuple)) or (isinstance(seed, np.ndarray) and seed.ndim == 1):
            if len(seed) != N:
                raise ValueError(
                    f"a list of seeds must have one per env: num_envs={N}, got {len(seed)}"
                )
            bad = [
                s
                for s in seed
                if s is not None
                and (isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)))
            ]
            if bad:
                raise ValueError(
                    f"seeds must be integers or None, got {shown(bad)} in {shown(seed)}"
                )
            seeds = [None if s is None else int(s) for s in seed]
        else:
            raise ValueError(f"seed must be None, an int or a list of {N} seeds, got {shown(seed)}")
        negative = [(i, s) for i, s in enumerate(seeds) if s is not None and s < 0]
        if negative:
            i, s = negative[0]
            raise gym.error.Error(
                f"Seed must be greater or equal to zero, actual value: {s} (env {i}); nothing "
                "was reset"
            )
        return seeds

    def _check_starts(self, start_pose: Any) -> list[Any]:
        N = self.num_envs
        if start_pose is None:
            return [None] * N
        arr = check_actions(start_pose, (N, 3), "start_pose ([x, y, theta], or one per env)")
        if arr.ndim == 2:
            if arr.shape != (N, 3):
                raise ValueError(f"start_pose per env must have shape ({N}, 3), got {arr.shape}")
            return [validate_pose(row) for row in arr]
        pose = validate_pose(arr)
        return [pose] * N

    def _draw(self, slots: list[int], rngs: list, starts: list) -> list[tuple]:
        """Each resetting env's episode, drawn from its own generator; start poses checked."""
        saved = [rngs[i].bit_generator.state for i in slots]
        episodes = []
        try:
            for i in slots:
                cfg, scene, floor, start = draw_episode(
                    self.config, self.scene_name, rngs[i], starts[i]
                )
                if starts[i] is not None:  # a user pose: refused here if it is in a wall
                    World(cfg, scene, start, floor)
                elif self.random_start:
                    start = _free_pose(scene, rngs[i], cfg.robot.bounding_radius)
                episodes.append((i, cfg, scene, floor, start))
        except BaseException:
            for i, state in zip(slots, saved):
                rngs[i].bit_generator.state = state
            raise
        return episodes

    def _install(self, episodes: list[tuple]) -> None:
        world = self._world
        world.build_many(episodes)
        size = max(len(world.rooms[i].edges[0]) for i, *_ in episodes)
        if size > self._table.size:  # a room with more edges than any before: grow the table
            self._table = EdgeTable(self.num_envs, size)
            for room_i, room in enumerate(world.rooms):
                if room is not None and room_i not in {e[0] for e in episodes}:
                    self._table.set_row(room_i, room.edges)
        poses = world.poses()
        for i, cfg, *_ in episodes:
            self._table.set_row(i, world.rooms[i].edges)
            self._steps[i] = 0
            self._poses[i] = poses[i]
            self._encoders.reset(i, cfg.encoder.encoder_noise_std)
            self._command_delay.reset(i, cfg.robot.command_delay)
            self._sensor_offset[i] = cfg.robot.chassis_length / 2 - SENSOR_SETBACK
            self._trails[i] = [tuple(poses[i, :2])] if self.render_mode else []
        for i, cfg, scene, *_ in episodes:  # after every world is built: the task's draws
            pose = tuple(float(v) for v in poses[i])
            self.task.reset(i, EpisodeStart(pose, scene, cfg, self._rngs[i]))
        self._reset_slots = [e[0] for e in episodes]

    def _reset_obs_all(self) -> np.ndarray:
        """Observations after a reset: fresh envs read their sensor, the others keep theirs."""
        if not hasattr(self, "_obs"):
            self._obs = np.zeros((self.num_envs, *self.single_observation_space.shape), np.float32)
        slots = self._reset_slots
        self._observe(np.array(slots), np.zeros((len(slots), 2)))
        return self._obs

    def _add_reset_info(self, info: dict[str, Any], slots: list[int]) -> None:
        """The reset ``info`` of the envs ``slots`` into ``info``, replacing what their rows
        held (an autoreset's step info): the single env's reset info, row by row."""
        N = self.num_envs
        at_reset = np.zeros(N, dtype=bool)
        at_reset[slots] = True
        zero = np.zeros((N, 2))
        rewards = {term: np.zeros(N) for term in self.task.reward_terms}
        batch = step_info(
            self.task, self._poses, zero, zero, self._encoders.counts, np.zeros(N, bool),
            rewards, self._steps * self._dt, self._dt, at_reset,
        )  # fmt: skip
        for i in slots:
            row = env_info(batch, i)
            room = self._world.rooms[i]
            row["robot"] = robot_info(room.cfg, room.floor)
            for key in [k for k in info if not k.startswith("_")]:
                if key not in row and "_" + key in info:  # the replaced step's: gone for i
                    drop_row(info, key, i)
            self._add_info(info, row, i)

    # -- step ---------------------------------------------------------------------------------
    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if self.closed:
            raise gym.error.ClosedEnvironmentError("step() called after close()")
        if not self._started:
            raise gym.error.ResetNeeded("step() called before reset(): call envs.reset() first")
        N = self.num_envs
        act = self._check_actions(actions)
        mode = self.autoreset_mode
        resetting = self._done.copy() if mode == AutoresetMode.NEXT_STEP else np.zeros(N, bool)
        if mode == AutoresetMode.DISABLED and self._done.any():
            raise ValueError(
                f"envs {np.flatnonzero(self._done).tolist()} are done: with autoreset_mode "
                "DISABLED reset them first (reset(options={'reset_mask': mask}))"
            )
        a = np.minimum(np.maximum(act, -1.0), 1.0)
        a[resetting] = 0.0
        cmd = a * self._max_speed
        motors = self._command_delay.apply(cmd)  # cmd itself without a delay
        motors[resetting] = 0.0  # as before: a resetting env's last period is idle
        world = self._world
        prev = self._poses.copy()
        collision = world.step(motors)
        self._steps += 1
        pose = world.last_poses()
        self._poses[:] = pose
        stepped = np.flatnonzero(~resetting)
        measured = self._encoders.measure_many(world.wheel_angle, self._dt, self._rngs, ~resetting)
        t = self._steps * self._dt
        step = StepInput(prev, pose, a, collision, measured, t)
        rewards, reward, terminated = self.task.step(stepped, step)
        if self.max_episode_steps is None:
            truncated = np.zeros(N, dtype=bool)
        else:
            truncated = self._steps >= self.max_episode_steps
        self._observe(stepped, measured[stepped])
        if self.render_mode:
            for i in range(N):
                self._trails[i].append((float(pose[i, 0]), float(pose[i, 1])))
        info = step_info(
            self.task, pose, measured, cmd, self._encoders.counts, collision, rewards, t,
            self._dt, np.zeros(N, dtype=bool),
        )  # fmt: skip
        add_masks(info, np.ones(N, dtype=bool))

        if mode == AutoresetMode.SAME_STEP:
            done = terminated | truncated
            if done.any():
                final_info: dict[str, Any] = {}
                final_obs = np.full(N, None, dtype=object)
                for i in np.flatnonzero(done):
                    final_obs[i] = self._obs[i].copy()
                    self._add_info(final_info, env_info(info, i), i)
                slots = np.flatnonzero(done).tolist()
                self._reset_envs(slots, info)
                info["final_obs"], info["_final_obs"] = final_obs, done.copy()
                info["final_info"], info["_final_info"] = final_info, done.copy()
        elif resetting.any():
            slots = np.flatnonzero(resetting).tolist()
            reward = np.where(resetting, 0.0, reward)
            terminated = terminated & ~resetting
            truncated = truncated & ~resetting
            self._reset_envs(slots, info)
        self._done = terminated | truncated
        if self.render_mode == "human":
            self.render()
        return self._obs.copy(), np.asarray(reward, dtype=np.float64), terminated, truncated, info

    def _check_actions(self, actions: Any) -> np.ndarray:
        N = self.num_envs
        act = check_actions(actions, (N, 2), "actions (num_envs, (left, right))")
        if act.shape != (N, 2):
            raise ValueError(
                f"actions must have shape ({N}, 2) = (num_envs, (left, right)), got shape "
                f"{act.shape}"
            )
        finite = np.isfinite(act).all(axis=1)
        if not finite.all():
            rows = np.flatnonzero(~finite).tolist()
            raise ValueError(
                f"actions must be finite: rows {rows} are not ({act[rows].tolist()}); no env "
                "was stepped"
            )
        return act

    def _reset_envs(self, slots: list[int], info: dict[str, Any]) -> None:
        """Autoreset: new episodes for ``slots``; their obs and info become the reset's."""
        episodes = self._draw(slots, self._rngs, [None] * self.num_envs)
        self._install(episodes)
        self._reset_obs_all()
        self._add_reset_info(info, slots)

    def _observe(self, slots: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """Write the observations of ``slots`` (range fan, wheel speeds, the task's entries)
        into ``self._obs``."""
        if len(slots) == 0:  # every env is being reset this step
            return self._obs
        cfg = self.config.sensor
        pose = self._poses[slots]
        th = pose[:, 2]
        c, s = np.cos(th), np.sin(th)
        offset = self._sensor_offset[slots]
        px, py = pose[:, 0] + offset * c, pose[:, 1] + offset * s
        table = self._table if len(slots) == self.num_envs else _rows(self._table, slots)
        dist = cast_many(table, self._rays, px, py, c, s, 1.0 / cfg.max_range, cfg.min_range)
        add_noise_many(dist, cfg, [self._rngs[i] for i in slots.tolist()], self._noise_draws)
        write_observations(self._obs, slots, dist, measured, self.config, self.task)
        return self._obs

    def _env_index(self, i: Any) -> int:
        """``i`` as an env index 0..num_envs-1, or a ``ValueError`` that says so."""
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise ValueError(f"an env index is an int 0..{self.num_envs - 1}, got {shown(i)}")
        if not 0 <= i < self.num_envs:
            raise ValueError(f"env index {i} out of range 0..{self.num_envs - 1}")
        return int(i)

    def __getstate__(self) -> None:
        raise TypeError(
            f"{type(self).__name__} cannot be pickled or copied: its rooms live in one pymunk "
            "space, whose C state has no copy; make a new one with the same seed, or use "
            "SyncVectorEnv (vectorization_mode='sync') of single envs, which copy"
        )

    def scene(self, i: int) -> Any:
        """Env ``i``'s scene of its current episode (geometry in its own room's frame)."""
        if not self._started:
            raise gym.error.ResetNeeded("scenes exist after reset(): call envs.reset() first")
        i = self._env_index(i)
        return self._world.rooms[i].scene

    # -- rendering ----------------------------------------------------------------------------
    def render_view(self, i: int) -> Any:
        """What a picture of env ``i`` shows now, in its room's frame
        (``diffdrive_env.rendering.RenderView``)."""
        from diffdrive_env.rendering import RenderView

        room = self._world.rooms[i]
        pose = tuple(float(v) for v in self._poses[i])
        return RenderView(
            scene_name=self.scene_name,
            preset=self.preset,
            floor=room.floor,
            walls=wall_boxes(),
            obstacles=room.scene.obstacles,
            pose=pose,
            robot=room.cfg.robot,
            actual_track=room.robot.actual_track,
            sensor=RangeSensor(room.cfg.sensor, room.edges, float(self._sensor_offset[i])),
            touching=bool(self._world.contacts[i] > 0),
            trail=self._trails[i] or [pose[:2]],
            t=float(self._steps[i] * self._dt),
            goals=self.task.goals_view(i),
            robot_name=self.robot_name,
        )

    @property
    def render_index(self) -> int:
        """The env ``render_mode="human"`` shows (0 unless set)."""
        return self._render_index

    @render_index.setter
    def render_index(self, i: int) -> None:
        if (
            isinstance(i, bool)
            or not isinstance(i, (int, np.integer))
            or not 0 <= i < self.num_envs
        ):
            raise ValueError(f"render_index must be an env index 0..{self.num_envs - 1}, got {i!r}")
        self._render_index = int(i)

    def render_env(self, i: int) -> np.ndarray | None:
        """Env ``i``'s frame (``rgb_array``), or show it (``human``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode: pass render_mode='rgb_array'")
            return None
        if self.closed:
            raise gym.error.ClosedEnvironmentError("render() called after close()")
        if not self._started:
            raise gym.error.ResetNeeded("render() called before reset(): call envs.reset() first")
        i = self._env_index(i)
        self._renderer = renderer_for(self._renderer, self.render_mode, "pygame")
        return self._renderer.draw(self.render_view(i))

    def render(self) -> tuple[np.ndarray | None, ...] | None:
        """Every env's frame (``rgb_array``), as ``SyncVectorEnv``; ``human`` shows one env,
        ``render_index`` (0 unless set)."""
        if self.render_mode == "human":
            self.render_env(self.render_index)
            return None
        if self.render_mode is None:
            return self.render_env(0)
        return tuple(self.render_env(i) for i in range(self.num_envs))

    def close_extras(self, **kwargs: Any) -> None:
        # getattr: gymnasium 1.2's VectorEnv.__del__ closes an env whose __init__ raised
        if getattr(self, "_renderer", None) is not None:
            self._renderer.close()
            self._renderer = None


def _free_pose(
    scene: Any, rng: np.random.Generator, robot_radius: float
) -> tuple[float, float, float]:
    """A random start: a free cell of the scene (``random_start_clearance`` clear), any
    heading, from ``rng``."""
    clearance = random_start_clearance(robot_radius)
    centres, free = free_space_grid(scene.obstacles, clearance)
    cells = centres[free]
    if not len(cells):
        raise ValueError(
            f"random_start: no place in this scene is {clearance:.2f} m clear of walls and "
            f"obstacles, which a robot of bounding radius {robot_radius:.2f} m needs at any "
            "heading; choose a smaller robot, another scene or start poses of your own"
        )
    x, y = cells[rng.integers(len(cells))]
    return float(x), float(y), float(rng.uniform(-math.pi, math.pi))


def _rows(table: EdgeTable, slots: np.ndarray) -> EdgeTable:
    """The rows ``slots`` of an edge table, as a table of their own."""
    part = EdgeTable.__new__(EdgeTable)
    part.size = table.size
    for name in ("ex", "ey", "u0", "u1", "k"):
        setattr(part, name, getattr(table, name)[slots])
    return part
