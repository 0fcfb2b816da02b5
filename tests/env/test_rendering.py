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
