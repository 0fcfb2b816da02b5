"""Rendering: the picture shows the scene, robot, rays and trails; it never touches physics."""

import gymnasium as gym
import numpy as np
import pytest

from diffdrive_env.rendering import TRUE_TRAIL, Renderer

pytest.importorskip("pygame")


def test_rgb_array_shows_trails_and_does_not_change_the_episode():
    actions = [np.array([0.6, 0.8])] * 80
    plain = gym.make("DiffDrive-v0", scene="clutter")
    drawn = gym.make("DiffDrive-v0", scene="clutter", render_mode="rgb_array")
    plain.reset(seed=4)
    drawn.reset(seed=4)
    for action in actions:
        a = plain.step(action)
        frame = drawn.render()
        b = drawn.step(action)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[4]["pose"], b[4]["pose"])
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    env = drawn.unwrapped
    frame = drawn.render()
    renderer: Renderer = env._renderer
    # the true trail's colour appears where the robot was 40 steps ago
    x, y = env._trail[40]
    px, py = renderer.to_px(x, y)
    patch = frame[py - 2 : py + 3, px - 2 : px + 3].reshape(-1, 3)
    assert any(tuple(c) == TRUE_TRAIL for c in patch)
    # an extra trail shows up in its own colour
    env.set_trail("deduced", [(p[0] + 0.3, p[1]) for p in env._trail], (200, 0, 200))
    frame2 = drawn.render()
    assert (frame2 == (200, 0, 200)).all(axis=2).sum() > 50
    assert not (frame == (200, 0, 200)).all(axis=2).any()


def test_render_without_mode_warns_and_returns_none():
    env = gym.make("DiffDrive-v0").unwrapped
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_human_mode_opens_a_window_headless(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = gym.make("DiffDrive-v0", render_mode="human")
    env.reset(seed=0)
    assert env.unwrapped._renderer is not None and env.unwrapped._renderer.window is not None
    env.step(np.array([0.5, 0.5]))
    env.close()
    assert env.unwrapped._renderer is None


def test_robot_caption_names_the_preset_and_every_systematic_error():
    from diffdrive_env.config import RobotConfig
    from diffdrive_env.rendering import robot_caption

    assert robot_caption("default", RobotConfig()) == "default robot: nominal wheels and track"
    drawn = {
        "wheel_radius_error": (0.0012, -0.0005),
        "track_width_error": -0.0259,
        "motor_gain_error": (0.047, 0.0),
    }
    assert robot_caption("realistic", drawn) == (
        "realistic robot: wheel radii +0.12/-0.05 % (L/R), track -2.59 %, motor gains +4.7/0 %"
    )
    assert robot_caption(None, RobotConfig(track_width_error=0.05)) == "robot: track +5 %"
    # the reset's info["robot"] and the episode's config give the same caption
    env = gym.make("DiffDrive-v0", preset="realistic")
    _, info = env.reset(seed=3)
    assert robot_caption("realistic", info["robot"]) == robot_caption(
        "realistic", env.unwrapped.episode_config.robot
    )


def test_frame_names_scene_robot_and_method_and_has_a_one_metre_scale_bar():
    from deduction import DeadReckoning
    from diffdrive_env.rendering import GRID, ON_WALL, PIXELS_PER_METRE, render_frame
    from diffdrive_env.sim.scenes import ARENA_BOUNDS, WALL_THICKNESS

    env = DeadReckoning(
        gym.make(
            "DiffDrive-v0", scene="empty", render_mode="rgb_array", wheel_radius_error=(0.01, 0)
        ),
        method="midpoint",
    )
    env.reset(seed=0)
    env.step(np.array([0.5, 0.5]))
    frame = render_frame(env, "pygame")
    base = env.unwrapped
    assert "deduced (midpoint method)" in base.trails
    renderer = base._renderer
    x0, y0, x1, y1 = ARENA_BOUNDS
    # the robot's caption is written on the top wall
    _, wall_top = renderer.to_px(x0, y1 + WALL_THICKNESS)
    band = frame[wall_top : wall_top + int(WALL_THICKNESS * PIXELS_PER_METRE)]
    assert (band == ON_WALL).all(axis=2).sum() > 200
    # the bar on the bottom wall: its end ticks are as far apart as the grid's lines, 1 m
    left, mid = renderer.to_px(x0, y0 - WALL_THICKNESS / 2)
    above_bar = (frame[mid - 4, : left + PIXELS_PER_METRE + 5] == ON_WALL).all(axis=1)
    ticks = np.flatnonzero(above_bar)
    starts = ticks[np.r_[True, np.diff(ticks) > 1]]
    assert (frame[mid, left + 5 : left + PIXELS_PER_METRE - 5] == ON_WALL).all()  # the bar
    grid_row = frame[renderer.to_px(0, -2.5)[1]]
    spacing = np.diff(np.flatnonzero((grid_row == GRID).all(axis=1)))
    assert len(starts) == 2 and np.diff(starts)[0] == PIXELS_PER_METRE == spacing.max()


def test_the_swept_ranger_is_drawn_as_its_beam_and_its_bins_not_as_a_fan():
    from diffdrive_env.rendering import CONE, RAY

    plain = gym.make("DiffDrive-DaNI-v0")
    drawn = gym.make("DiffDrive-DaNI-v0", render_mode="rgb_array")
    for env in (plain, drawn):
        env.reset(seed=3)
    for _ in range(25):
        a = plain.step(np.array([0.4, 0.5]))
        frame = drawn.render()
        b = drawn.step(np.array([0.4, 0.5]))
        np.testing.assert_array_equal(a[0], b[0])  # drawing reads, never moves, the sensor
    frame = drawn.render()
    env = drawn.unwrapped
    sensor, (x, y, th) = env.world.sensor, env.world.robot.pose
    renderer: Renderer = env._renderer
    sx, sy = sensor.origin(x, y, th)
    r, half = sensor.last_range, sensor.cfg.beam_angle / 2

    def colour_at(angle: float, dist: float) -> tuple:
        px, py = renderer.to_px(sx + dist * np.cos(th + angle), sy + dist * np.sin(th + angle))
        return tuple(frame[py, px])

    # inside the cone of the last reading its colour, a beam width beside it the floor's
    assert colour_at(sensor.last_angle, 0.7 * r) == CONE
    assert colour_at(sensor.last_angle + 0.8 * half, 0.7 * r) == CONE
    assert colour_at(sensor.last_angle + 3 * half, 0.5 * r) != CONE
    # a dot at a bin's latest reading (bins not read yet, or read at max range, have none)
    read = [k for k in range(len(sensor.angles)) if np.isfinite(sensor.age[k])]
    k = next(k for k in read if sensor.latest[k] < 0.9 * sensor.cfg.max_range)
    assert colour_at(sensor.angles[k], sensor.latest[k]) == RAY


def test_the_title_names_a_catalogue_robot_and_not_the_default_one():
    from diffdrive_env.rendering import frame_title

    for robot, expected in (("dani", "paper scene, t = 0.0 s"),
                            ("pioneer3dx", "paper scene, pioneer3dx, t = 0.0 s")):  # fmt: skip
        single = gym.make("DiffDrive-v0", robot=robot).unwrapped
        single.reset(seed=0)
        batched = gym.make_vec("DiffDrive-v0", num_envs=1, robot=robot,
                               vectorization_mode="vector_entry_point")  # fmt: skip
        batched.reset(seed=0)
        assert frame_title(single.render_view()) == expected
        assert frame_title(batched.render_view(0)) == expected


@pytest.mark.parametrize(
    "points, color, match",
    [
        ([(0.0, 0.0), (np.nan, 1.0)], (1, 2, 3), "points must be finite"),
        ([(0.0, 0.0), (np.inf, 1.0)], (1, 2, 3), "points must be finite"),
        ([(0.0, 0.0, 0.0)], (1, 2, 3), r"points must be \(x, y\) number pairs"),
        (["ab"], (1, 2, 3), r"points must be \(x, y\) number pairs"),
        ([(0.0, 0.0)], (300, -5, 0), r"color must be \(r, g, b\) ints 0-255"),
        ([(0.0, 0.0)], (1.5, 2, 3), r"color must be \(r, g, b\) ints 0-255"),
        ([(0.0, 0.0)], "red", r"color must be \(r, g, b\) ints 0-255"),
    ],
)
def test_a_trail_that_no_render_could_draw_is_refused_when_set(points, color, match):
    """Each of these was taken, and then every render failed inside pygame or numpy
    ('cannot convert float NaN to integer', 'invalid color argument') until it was removed."""
    env = gym.make("DiffDrive-v0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.unwrapped.set_trail("mine", points, color)
    assert "mine" not in env.unwrapped.trails
    env.unwrapped.set_trail("mine", [(0.0, 0.0), (0.5, 0.2)], (10, 200, 30))
    assert env.render().shape[2] == 3
