"""DiffDrive: a Gymnasium environment that judges wheeled-robot motor control by trajectory
deduction (dead reckoning from wheel speeds).

Importing this package registers the environment ids listed in ``ENV_IDS``.
"""

from gymnasium.envs.registration import register

from diffdrive_env.config import EnvConfig, make_config
from diffdrive_env.envs.diffdrive import DiffDriveEnv
from diffdrive_env.envs.nav import DiffDriveNavEnv

__version__ = "0.4.0"

ENV_IDS = ("DiffDrive-v0", "DiffDriveNav-v0")

register(
    id="DiffDrive-v0",
    entry_point="diffdrive_env.envs.diffdrive:DiffDriveEnv",
    vector_entry_point="diffdrive_env.vector.env:DiffDriveVectorEnv",
    max_episode_steps=1000,
)
register(
    id="DiffDriveNav-v0",
    entry_point="diffdrive_env.envs.nav:DiffDriveNavEnv",
    vector_entry_point="diffdrive_env.vector.nav:DiffDriveNavVectorEnv",
    max_episode_steps=1500,
)

__all__ = ["DiffDriveEnv", "DiffDriveNavEnv", "ENV_IDS", "EnvConfig", "make_config", "__version__"]
