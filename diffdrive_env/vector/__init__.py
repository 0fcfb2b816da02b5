"""The batched envs: ``gym.make_vec("DiffDrive-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` (``DiffDriveVectorEnv``) and the same for
``DiffDriveNav-v0`` (``DiffDriveNavVectorEnv``)."""

from diffdrive_env.vector.env import DiffDriveVectorEnv
from diffdrive_env.vector.nav import DiffDriveNavVectorEnv

__all__ = ["DiffDriveNavVectorEnv", "DiffDriveVectorEnv"]
