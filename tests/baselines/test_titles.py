"""The benchmark's trajectory pictures name the robot: its preset, and a fleet robot's drawn
errors, the same the episode drove with (never on the secret test split)."""

from baselines.benchmark.episode import Episode
from baselines.benchmark.protocol import PROTOCOL_V0, PROTOCOL_V1, PROTOCOL_V2, episode_tasks
from baselines.benchmark.run import _title
from baselines.benchmark.splits import SplitKey
from diffdrive_env.rendering import robot_caption


def _kept(protocol, split=None):
    (task,) = [t for t in episode_tasks(["scripted"], protocol, split) if t.keep_trajectory]
    return task


def _drawn_caption(task) -> str:
    """The robot the benchmark's own Episode drives for this task."""
    episode = Episode(task)
    episode.reset()
    try:
        return robot_caption(task.preset, episode.env.unwrapped.episode_config.robot)
    finally:
        episode.env.close()


def test_v0_pictures_say_default_robot():
    assert _title(_kept(PROTOCOL_V0)) == "scripted: paper scene, seed 0\ndefault robot"


def test_v1_and_v2_dev_pictures_give_the_realistic_robots_drawn_errors():
    for protocol in (PROTOCOL_V1, PROTOCOL_V2):
        task = _kept(protocol)
        assert task.preset == "realistic"
        heading, robot = _title(task).split("\n")
        assert heading.startswith("scripted: paper scene, ") and f"seed {task.seed}" in heading
        assert robot == _drawn_caption(task)
        assert robot.startswith("realistic robot: wheel radii ") and "track " in robot


def test_test_split_pictures_say_realistic_but_keep_its_draws_and_seeds_secret():
    task = _kept(PROTOCOL_V2, SplitKey.from_hex("ab" * 16, "test"))
    title = _title(task)
    assert str(task.seed) not in title and "realistic robot" in title
    assert _drawn_caption(task).split(": ", 1)[1] not in title
