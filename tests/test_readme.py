"""The README's Python examples run as written."""

import importlib.util
import re
from pathlib import Path

import numpy as np

README = Path(__file__).parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_examples_run():
    blocks = _python_blocks()
    assert len(blocks) >= 2
    namespaces = [_namespace_of(block) for block in blocks]
    traj = namespaces[0]["traj"]
    assert len(traj) > 0 and traj.true.shape == traj.deduced.shape


def _namespace_of(block: str) -> dict:
    namespace: dict = {}
    if "stable_baselines3" in block and importlib.util.find_spec("stable_baselines3") is None:
        return namespace  # the train extra's example; the rest of the suite skips it too
    exec(compile(block, str(README), "exec"), namespace)
    return namespace


def test_readme_plugin_example_is_the_shipped_file():
    example = next(b for b in _python_blocks() if "class WallFollower" in b)
    shipped = (README.parent / "examples" / "wall_follower.py").read_text()
    assert example.split("class WallFollower")[1] in shipped
    namespace = _namespace_of(example)
    action, _ = namespace["WallFollower"]().predict(np.ones(34, dtype=np.float32))
    assert action.shape == (2,) and np.isfinite(action).all()
