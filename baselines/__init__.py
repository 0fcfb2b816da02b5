"""Controllers that play the black-box algorithm, and the control-quality benchmark."""

from baselines.scripted import AvoiderConfig, RandomController, ScriptedAvoider

__all__ = ["AvoiderConfig", "RandomController", "ScriptedAvoider"]
