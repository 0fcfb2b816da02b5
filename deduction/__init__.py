"""Trajectory deduction: the seed paper's model, better integrators, the DeadReckoning wrapper."""

from deduction.kinematics import METHODS, deduce, step_pose, wheel_to_twist, wrap_angle

__all__ = ["METHODS", "deduce", "step_pose", "wheel_to_twist", "wrap_angle"]
