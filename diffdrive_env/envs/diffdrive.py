"""DiffDrive-v0: roam a room with a two-wheeled differential-drive robot, judged by its wheels."""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from diffdrive_env.config import EnvConfig, make_config, solver_iterations
from diffdrive_env.envs.checks import check_actions, shown
from diffdrive_env.envs.core import (
    CommandDelay,
    observation_bounds,
    robot_info,
    row_info,
    sensor_obs_size,
    write_observations,
)
from diffdrive_env.sim.fleet import FloorPatch, draw_command_delay, draw_floor, draw_robot
from diffdrive_env.sim.robot import Robot
from diffdrive_env.sim.scenes import ARENA_BOUNDS, SCENES, Scene, build_scene
from diffdrive_env.sim.sensors import Encoders, add_noise_many
from diffdrive_env.sim.sweep import SweptSensor
from diffdrive_env.sim.world import World
from diffdrive_env.tasks import EpisodeStart, RoamTask, StepInput, Task
from diffdrive_env.tasks.base import ONE_ROW

_ONE = np.ones(1, dtype=bool)
_FRESH = np.ones(1, dtype=bool)
_STEPPED = np.zeros(1, dtype=bool)
_FLOATS = (np.dtype(np.float32), np.dtype(np.float64))  # actions taken as they are


class DiffDriveEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    A DaNI-like differential-drive robot (two motored wheels, a caster, a front range sensor)
    roams a walled 6 m x 6 m room with obstacles, simulated with pymunk rigid-body physics:
    motors with a time constant and a torque limit, traction limited by friction (the robot slips
    when commands demand more), real collisions. It reproduces the testbed of Shen (2020),
    *Trajectory deduction model based on motor motion control of wheeled robot*: the controller is
    a black box and the trajectory deduced from the wheel speeds in ``info`` (see the
    ``deduction`` package) is compared with the true one.

    ## Action Space

    ``Box(-1, 1, (2,), float32)``: (left, right) wheel speed commands as a fraction of
    ``max_wheel_speed`` (15.7 rad/s). Out-of-range values are clipped; a wrong shape or a
    non-finite value raises ``ValueError``, and so does anything but real numbers (ints or
    floats): complex, string, bool and object arrays, and lists holding bools, are refused
    with ``InputTypeError`` (a ``ValueError`` and a ``TypeError``) before anything changes.

    ## Observation Space

    ``Box(float32)`` of shape ``(num_rays + 2,)``:

    | Num          | Observation                                   | Min | Max |
    |--------------|-----------------------------------------------|-----|-----|
    | 0..n-1       | range reading / max_range, rays right to left | 0   | 1   |
    | n            | measured left wheel speed / max_wheel_speed   | -1  | 1   |
    | n+1          | measured right wheel speed / max_wheel_speed  | -1  | 1   |

    A range of 1 means nothing within ``max_range`` (3 m). Ray 0 points 90 degrees to the right.
    With ``sensor_kind="swept"`` (the id ``DiffDrive-DaNI-v0``) DaNI's swept ultrasonic ranger
    replaces the fan: ``(2 num_bins + 2,)`` entries, every bin's latest cone reading /
    max_range, then the bins' ages, then the wheel speeds (``diffdrive_env.sim.sweep``).

    ## Rewards

    A weighted sum of named terms, each in ``info["rewards"]``: ``progress`` (metres driven along
    the heading x ``progress_weight``), ``collision`` (``-collision_penalty`` per period in
    contact), ``spin`` (``-spin_penalty`` x radians turned), ``jerk`` (``-jerk_penalty`` x squared
    change of the normalised command).

    ## Starting State

    ``reset(options={"start_pose": [x, y, theta]})`` places the robot (a pose outside the arena or
    inside an obstacle is a ``ValueError``). Otherwise the scene chooses: ``paper`` starts in the
    lower left corner facing the room, ``empty`` at the centre facing +x, ``clutter`` at a free
    random pose drawn from the seed together with the obstacles.

    ## Episode End

    Truncation after 1000 steps (50 s) by the registered ``TimeLimit``. Collisions terminate the
    episode only with ``terminate_on_collision=True``.

    ## Arguments

    >>> import gymnasium as gym
    >>> import diffdrive_env
    >>> env = gym.make("DiffDrive-v0", scene="empty", preset="ideal", friction=2.0)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, info["pose"].tolist()
    ((34,), [0.0, 0.0, 0.0])

    | Argument      | Default     | Meaning                                                     |
    |---------------|-------------|-------------------------------------------------------------|
    | ``scene``     | ``"paper"`` | ``"paper"``, ``"clutter"`` or ``"empty"``                   |
    | ``preset``    | ``"default"``| ``"default"`` (DaNI-like) or ``"ideal"`` (no slip, no noise)|
    | ``robot``     | ``"dani"``  | a catalogue robot (``diffdrive_env.robots``):               |
    |               |             | ``"turtlebot3_burger"``, ``"turtlebot3_waffle_pi"``,        |
    |               |             | ``"pioneer3dx"``; applied first, then the preset, then the  |
    |               |             | overrides                                                   |
    | ``render_mode``| ``None``   | ``"human"`` or ``"rgb_array"``                              |
    | ``**overrides``|            | any field of ``diffdrive_env.config`` (SI units), e.g.      |
    |               |             | ``friction``, ``wheel_radius_error=(e_L, e_R)``,            |
    |               |             | ``track_width_error``, ``ticks_per_rev``, ``num_rays``,     |
    |               |             | ``dt``, ``substeps``, ``terminate_on_collision``,           |
    |               |             | ``command_delay`` (control periods, see below),             |
    |               |             | ``traction_model`` (``"split"``; ``"pivot"``: protocols     |
    |               |             | v0-v2's physics)                                            |

    ## Info

    ``pose`` true [x, y, theta] of the axle midpoint (theta in (-pi, pi]); ``wheel_speeds``
    measured [w_L, w_R] rad/s over the last period; ``wheel_speeds_cmd`` commanded [w_L, w_R]
    rad/s, this step's command; ``encoder_ticks`` cumulative [L, R] int64 (zeros with ideal
    encoders, ``ticks_per_rev=0``); ``collision`` contact during the step; ``rewards`` the named
    terms; ``t`` simulated seconds; ``dt`` the control period. At reset only, ``robot``: the
    episode's physical robot (systematic errors, encoder noise, ``command_delay``, floor).

    ## Command latency

    ``command_delay=d`` (an int, 0-20 control periods): the action given at step t reaches the
    motors at step t + d; before the first one arrives they get zero (a standstill), and
    ``reset`` empties the queue. The realistic preset draws d per robot (0-2 periods,
    ``command_delay_range``; ``diffdrive_env.sim.fleet``).

    ## Version History

    * v0: initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}
    reward_terms: tuple[str, ...] = RoamTask.reward_terms
    env_id = "DiffDrive-v0"

    def __init__(
        self,
        render_mode: str | None = None,
        scene: str = "paper",
        preset: str = "default",
        **overrides: Any,
    ):
        self._setup(render_mode, scene, preset, overrides, {})

    def _setup(
        self,
        render_mode: str | None,
        scene: str,
        preset: str,
        overrides: dict[str, Any],
        task_args: dict[str, Any],
    ) -> None:
        check_scene_and_render_mode(scene, render_mode, self.metadata["render_modes"])
        self.config: EnvConfig = make_config(preset, _env_keywords=own_keywords(self), **overrides)
        self.task: Task = self._make_task(self.config, overrides)
        self._init_args = {"scene": scene, "preset": preset, **overrides, **task_args}
        self.scene_name = scene
        self.preset = preset
        self.robot_name = overrides.get("robot", "dani")
        self.render_mode = render_mode
        self.arena_bounds = ARENA_BOUNDS
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        low, high = observation_bounds(sensor_obs_size(self.config.sensor), self.task)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._obs_shape = (1, len(low))
        self._max_speed = self.config.robot.max_wheel_speed
        self._dt = self.config.sim.dt
        self._world: World | None = None
        self._renderer: Any = None
        # "pygame" or "matplotlib" (rgb_array only); set by rendering.render_frame
        self.render_backend = "pygame"
        self.trails: dict[str, tuple[list[tuple[float, float]], tuple[int, int, int]]] = {}
        self._replay: dict[str, Any] | None = None

    def _make_task(self, config: EnvConfig, overrides: dict[str, Any]) -> Task:
        RoamTask.check_overrides(overrides, self.env_id)
        return RoamTask(1, config)

    # -- public accessors ---------------------------------------------------------------------
    @property
    def robot(self) -> Robot:
        """The robot of the current episode (nominal ``wheel_radius`` and ``track_width``)."""
        if self._world is None:
            raise ResetNeeded("the robot exists after reset(): call env.reset() first")
        return self._world.robot

    @property
    def world(self) -> World:
        """The physics world of the current episode."""
        if self._world is None:
            raise ResetNeeded("the world exists after reset(): call env.reset() first")
        return self._world

    @property
    def scene(self) -> Scene:
        """The scene geometry of the current episode."""
        return self.world.scene

    # -- Gymnasium API ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        if isinstance(seed, (bool, np.bool_)):  # Gymnasium's seeding would take True as 1
            raise ValueError(f"seed must be an int or None, got {seed!r} (bool)")
        if isinstance(seed, np.integer):  # as the batched env takes it
            seed = int(seed)
        if options is not None and not isinstance(options, dict):
            raise ValueError(f"options must be a dict or None, got {shown(options)}")
        options = dict(options or {})
        unknown = set(options) - {"start_pose"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; allowed: ['start_pose']")
        if "start_pose" in options:
            validate_pose(options["start_pose"])
        # A refused reset (a start pose in an obstacle, say) leaves the env exactly as it was:
        # the episode it was running, its generator's state and its replay record.
        saved = dict(self.__dict__)
        rng = self._np_random
        rng_state = None if rng is None else rng.bit_generator.state
        try:
            super().reset(seed=seed)
            # Everything needed to rebuild this episode by replay (pickle, deepcopy).
            self._replay = {
                "rng_state": self.np_random.bit_generator.state,
                "options": options,
                "actions": [],
            }
            return self._start_episode(options)
        except BaseException:
            self.__dict__.clear()
            self.__dict__.update(saved)
            if rng is not None:
                rng.bit_generator.state = rng_state
            raise

    def _start_episode(self, options: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        cfg, scene, floor, start = draw_episode(
            self.config, self.scene_name, self.np_random, options.get("start_pose")
        )
        self.episode_config = cfg
        # the solver's iterations from the env's config, not the episode's drawn robot
        self._world = World(cfg, scene, start, floor, solver_iterations(self.config))
        self._encoders = Encoders(cfg.encoder)
        self._command_delay = CommandDelay(1)  # a new, empty queue (a refused reset keeps the old)
        self._command_delay.reset(0, cfg.robot.command_delay)
        self._steps = 0
        self._pose = self._world.robot.pose
        self._step_input = StepInput(
            prev_pose=np.zeros((1, 3)),
            pose=np.zeros((1, 3)),
            action=np.zeros((1, 2)),
            collision=np.zeros(1, dtype=bool),
            measured=np.zeros((1, 2)),
            t=np.zeros(1),
        )
        self.trails = {}
        self._trail = [self._pose[:2]]
        self.task.reset(0, EpisodeStart(self._pose, scene, cfg, self.np_random))
        zero = np.zeros((1, 2))
        obs = self._observe(zero)
        info = self._info(zero, (0.0, 0.0), False, dict.fromkeys(self.reward_terms, 0.0), _FRESH)
        info["robot"] = self._robot_info()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _robot_info(self) -> dict[str, Any]:
        """The physical robot and floor of this episode, for analysis (never observed)."""
        return robot_info(self.episode_config, self._world.floor)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._world is None:
            raise ResetNeeded("step() called before reset(): call env.reset() first")
        if type(action) is np.ndarray and action.dtype in _FLOATS and action.shape == (2,):
            a_l, a_r = action.tolist()  # what check_actions passes, as Python floats
        else:
            act = check_actions(action, (2,), "action (left, right)")
            if act.shape != (2,):
                raise ValueError(
                    f"action must have shape (2,) = (left, right) wheel commands, got shape "
                    f"{act.shape} ({shown(action)})"
                )
            a_l, a_r = float(act[0]), float(act[1])
        if not (math.isfinite(a_l) and math.isfinite(a_r)):
            raise ValueError(f"action must be finite, got {[a_l, a_r]}")
        self._replay["actions"].append((a_l, a_r))
        a_l, a_r = min(max(a_l, -1.0), 1.0), min(max(a_r, -1.0), 1.0)
        motor_l, motor_r = a_l * self._max_speed, a_r * self._max_speed
        cmd = motor_l, motor_r
        if self._command_delay.active:
            motor_l, motor_r = self._command_delay.apply(np.array((cmd,)))[0].tolist()

        world = self._world
        step = self._step_input  # one row, rewritten in place: the task reads it now only
        step.prev_pose[0] = self._pose
        collision = world.step(motor_l, motor_r)
        self._steps += 1
        robot = world.robot
        pose = robot.pose
        self._pose = pose
        self._trail.append(pose[:2])
        measured = self._encoders.measure_many(robot.wheel_angles, self._dt, [self.np_random], _ONE)
        step.pose[0] = pose
        step.action[0] = a_l, a_r
        step.collision[0] = collision
        step.t[0] = self._steps * self._dt
        step.measured[0] = measured[0]
        rewards, reward, terminated = self.task.step_row(step)
        obs = self._observe(measured)
        info = self._info(measured, cmd, collision, rewards, _STEPPED)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    def _observe(self, measured: np.ndarray) -> np.ndarray:
        x, y, th = self._pose
        sensor = self._world.sensor
        obs = np.empty(self._obs_shape, dtype=np.float32)
        if isinstance(sensor, SweptSensor):  # one reading now, at the servo's angle
            sensor.read(x, y, th, self.np_random)
            latest, ages = sensor.observation()
            args = (latest[None, :], measured, self.config, self.task, ages[None, :])
            write_observations(obs, ONE_ROW, *args)
            return obs[0]
        ranges = sensor.cast(x, y, th)[None, :]
        add_noise_many(ranges, self.config.sensor, [self.np_random])
        write_observations(obs, ONE_ROW, ranges, measured, self.config, self.task)
        return obs[0]

    def _info(
        self,
        measured: np.ndarray,
        commanded: tuple[float, float],
        collision: bool,
        rewards: dict,
        at_reset: np.ndarray,
    ) -> dict[str, Any]:
        return row_info(
            self.task,
            self._pose,
            measured[0],
            commanded,
            self._encoders.counts[0],
            collision,
            rewards,
            self._steps * self._dt,
            self._dt,
            at_reset,
        )

    # -- rendering ----------------------------------------------------------------------------
    def set_trail(
        self, name: str, points: Sequence[Sequence[float]], color: tuple[int, int, int]
    ) -> None:
        """Draw another path (e.g. the deduced trajectory) next to the true one when rendering:
        ``points`` (x, y) pairs [m], finite; ``color`` an RGB triple of ints 0-255.

        Raises:
            ValueError: for points that are not finite number pairs, or a bad colour (each
                render would fail on them, inside the drawing library)."""
        try:
            xy = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError):
            xy = None
        if xy is None or (xy.size and (xy.ndim != 2 or xy.shape[1] != 2)):
            raise ValueError(
                f"trail {name!r}: points must be (x, y) number pairs, got {shown(points)}"
            )
        if not np.isfinite(xy).all():
            raise ValueError(f"trail {name!r}: points must be finite, got {shown(points)}")
        rgb = tuple(color) if isinstance(color, (tuple, list)) else ()
        if len(rgb) != 3 or not all(
            isinstance(c, (int, np.integer)) and not isinstance(c, bool) and 0 <= c <= 255
            for c in rgb
        ):
            raise ValueError(f"trail {name!r}: color must be (r, g, b) ints 0-255, got {color!r}")
        self.trails[name] = ([(x, y) for x, y in xy.reshape(-1, 2).tolist()], tuple(map(int, rgb)))

    def render_view(self) -> Any:
        """What a picture of the env shows now (``diffdrive_env.rendering.RenderView``)."""
        from diffdrive_env.rendering import RenderView

        world = self.world
        return RenderView(
            scene_name=self.scene_name,
            preset=self.preset,
            floor=world.floor,
            walls=world.walls,
            obstacles=world.scene.obstacles,
            pose=world.robot.pose,
            robot=world.robot.cfg,
            actual_track=world.robot.actual_track,
            sensor=world.sensor,
            touching=world.contacts > 0,
            trail=self._trail,
            t=self._steps * self._dt,
            trails=self.trails,
            goals=self.task.goals_view(0),
            robot_name=self.robot_name,
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn(
                "render() called without a render_mode: pass render_mode='rgb_array' or 'human' "
                'to gym.make("DiffDrive-v0", ...)'
            )
            return None
        if self._world is None:
            raise ResetNeeded("render() called before reset(): call env.reset() first")
        self._renderer = renderer_for(self._renderer, self.render_mode, self.render_backend)
        return self._renderer.draw(self.render_view())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- pickle / deepcopy by replay ----------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        # pymunk's own Space copy is not bit-exact in contact; rebuilding the episode from its
        # reset and replaying the actions is.
        return {
            "init": self._init_args,
            "render_mode": self.render_mode,
            "replay": self._replay,
            "rng_state": None if self._np_random is None else self.np_random.bit_generator.state,
            "seed": self._np_random_seed,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(render_mode=state["render_mode"], **state["init"])
        replay = state["replay"]
        if replay is not None:
            self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = replay["rng_state"]
            self._replay = {**replay, "actions": []}
            self._start_episode(replay["options"])
            render_mode, self.render_mode = self.render_mode, None
            for action in replay["actions"]:
                self.step(action)
            self.render_mode = render_mode
        if state["rng_state"] is not None:
            if self._np_random is None:
                self._np_random = np.random.Generator(np.random.PCG64())
            self._np_random.bit_generator.state = state["rng_state"]
        self._np_random_seed = state["seed"]


REWARD_TERMS = DiffDriveEnv.reward_terms
__all__ = [
    "REWARD_TERMS",
    "DiffDriveEnv",
    "check_scene_and_render_mode",
    "draw_episode",
    "renderer_for",
    "robot_info",
    "validate_pose",
]


def renderer_for(renderer: Any, mode: str, backend: str) -> Any:
    """``renderer`` if it draws with ``backend``, else a new one (the old one closed)."""
    if renderer is not None and renderer.backend == backend:
        return renderer
    if renderer is not None:
        renderer.close()
    from diffdrive_env.rendering import Renderer

    return Renderer(mode, DiffDriveEnv.metadata["render_fps"], backend=backend)


def own_keywords(env: object) -> tuple[str, ...]:
    """The keyword names ``env``'s constructors take themselves (not as config overrides),
    with ``gym.make``'s ``max_episode_steps``: what a misspelt keyword may have meant."""
    names = {"max_episode_steps"}
    for cls in type(env).__mro__:
        init = cls.__dict__.get("__init__")
        if init is not None:
            for p in inspect.signature(init).parameters.values():
                if p.name != "self" and p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL):
                    names.add(p.name)
    return tuple(sorted(names))


def check_scene_and_render_mode(scene: Any, render_mode: Any, render_modes: list[str]) -> None:
    """ValueError naming what is allowed, for an unknown scene or render mode."""
    if not isinstance(scene, str) or scene not in SCENES:
        raise ValueError(f"unknown scene {scene!r}; allowed: {list(SCENES)}")
    if render_mode is not None and render_mode not in render_modes:
        raise ValueError(f"unknown render_mode {render_mode!r}; allowed: {render_modes}")


def draw_episode(
    config: EnvConfig, scene_name: str, rng: np.random.Generator, start_pose: Any = None
) -> tuple[EnvConfig, Scene, tuple[FloorPatch, ...], tuple[float, float, float]]:
    """Everything random about a new episode, drawn from ``rng`` in a fixed order.

    Returns the episode's config (a fleet robot's own radii, track, noise and command delay),
    the scene, the floor patches and the start pose (``start_pose`` if given). Shared by
    ``DiffDriveEnv`` and the batched ``DiffDriveVectorEnv``, so both draw the same episode from
    the same seed.
    """
    cfg = config
    fleet = cfg.fleet
    if fleet.fleet:  # a robot of the fleet: from robot_seed if given, else the reset's
        fleet_rng = rng if fleet.robot_seed is None else np.random.default_rng(fleet.robot_seed)
        drawn = draw_robot(fleet_rng)
        noise = drawn.pop("encoder_noise_std")
        cfg = replace(
            cfg,
            robot=replace(cfg.robot, **drawn),
            encoder=replace(cfg.encoder, encoder_noise_std=noise),
        )
    scene = build_scene(scene_name, rng, cfg.robot.bounding_radius)
    floor = draw_floor(rng, cfg.floor.floor_patches)
    if fleet.fleet:  # drawn after everything else: the other draws stay what they were
        delay = draw_command_delay(fleet_rng, fleet.command_delay_range)
        if delay != cfg.robot.command_delay:
            cfg = replace(cfg, robot=replace(cfg.robot, command_delay=delay))
    start = scene.start_pose if start_pose is None else validate_pose(start_pose)
    return cfg, scene, floor, start


def validate_pose(pose: Any) -> tuple[float, float, float]:
    """A start pose [x [m], y [m], theta [rad]] as three finite floats, or an error that says
    what was given: ``InputTypeError`` for bools, strings and other values that are not real
    numbers (as ``step`` refuses them in an action), ``ValueError`` for a wrong shape or a
    non-finite number."""
    arr = check_actions(pose, (3,), "start_pose [x, y, theta]")
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ValueError(f"start_pose must be 3 finite numbers [x, y, theta], got {shown(pose)}")
    return float(arr[0]), float(arr[1]), float(arr[2])
