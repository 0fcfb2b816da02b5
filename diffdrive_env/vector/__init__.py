"""The batched DiffDrive-v0: ``gym.make_vec("DiffDrive-v0", num_envs=N,
vectorization_mode="vector_entry_point")`` (``DiffDriveVectorEnv``)."""

from diffdrive_env.vector.env import DiffDriveVectorEnv

__all__ = ["DiffDriveVectorEnv"]
