import os

import numpy as np
import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import diffdrive_env  # noqa: E402,F401  (registers the ids)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
