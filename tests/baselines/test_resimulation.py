"""A controller that re-simulates its episode finds its twin on the public dev split (so the
channel is real: it then steers by the hidden true pose and world-frame goals) and finds
nothing on the test split, where it scores exactly what GoToGoal scores: it gains nothing."""

from dataclasses import replace

import pytest

from baselines.benchmark import run_benchmark
from baselines.benchmark.protocol import PROTOCOL_V3_QUICK
from baselines.benchmark.splits import SplitKey

STEPS = 300
NAV_ONLY = replace(
    PROTOCOL_V3_QUICK,
    name="v3-test",
    tracks=(
        replace(PROTOCOL_V3_QUICK.track("nav"), episode_steps=STEPS, goal_frames=("odometry",)),
    ),
    robots=("realistic",),
    scenes=("paper",),
    episodes_per_scene=3,
)
PLAIN = "baselines.scripted:GoToGoal"
CHEAT = f"tests.baselines.resimulating_controller:Resimulator(steps={STEPS})"


def _metrics(board, name):
    return [e["metrics"] for e in board["controllers"][name]["episodes"]]


@pytest.mark.parametrize("split", ["dev", "test"])
def test_a_resimulating_controller_gains_only_where_the_seeds_are_public(tmp_path, split):
    key = SplitKey.dev() if split == "dev" else SplitKey.from_hex("5e" * 32, "test")
    board = run_benchmark([PLAIN, CHEAT], NAV_ONLY, tmp_path, workers=2, progress=False, split=key)
    plain, cheat = _metrics(board, PLAIN), _metrics(board, CHEAT)
    assert all(e["status"] == "ok" for c in board["controllers"].values() for e in c["episodes"])
    if split == "dev":  # it found its twin and steered by the hidden state: other runs
        assert all(c != p for c, p in zip(cheat, plain))
    else:  # no twin among the public candidates: every number equal to GoToGoal's
        assert cheat == plain
        table = board["tables"]["nav/realistic"]["controllers"]
        assert table[CHEAT]["score"] == table[PLAIN]["score"]
