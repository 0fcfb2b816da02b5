"""rl-baselines3-zoo hyperparameters of DiffDrive's two tasks (``DiffDrive-v0`` and
``DiffDriveNav-v0``), shipped with the package as ``ppo.yml`` beside this file:

    python -m rl_zoo3.train --algo ppo --env DiffDrive-v0 --gym-packages diffdrive_env \\
        --conf-file baselines/zoo/ppo.yml --num-threads 1

``--conf-file baselines.zoo`` (this module, which rl_zoo3 imports and reads ``hyperparams``
from) finds the same values in an installed package from any folder; ``PPO_YML`` is the file's
path. Needs the zoo extra: pip install -e ".[train,zoo]".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["PPO_YML", "hyperparams"]

PPO_YML = Path(__file__).with_name("ppo.yml")


def __getattr__(name: str) -> Any:
    # Read on first use, so that importing the package needs no PyYAML (the zoo extra brings it).
    if name == "hyperparams":
        import yaml

        return yaml.safe_load(PPO_YML.read_text())
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
