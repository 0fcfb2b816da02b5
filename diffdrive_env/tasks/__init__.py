"""What a robot is asked to do: the tasks both the single and the batched envs run.

A task owns its rewards, its termination, its observation entries and its ``info`` entries, for
``num_envs`` robots at once (the single env is a task of one). ``RoamTask`` is
``DiffDrive-v0``'s, ``NavTask`` is ``DiffDriveNav-v0``'s.
"""

from diffdrive_env.tasks.base import EpisodeStart, GoalsView, StepInput, Task
from diffdrive_env.tasks.nav import NavOptions, NavTask
from diffdrive_env.tasks.roam import RoamTask

__all__ = ["EpisodeStart", "GoalsView", "NavOptions", "NavTask", "RoamTask", "StepInput", "Task"]
