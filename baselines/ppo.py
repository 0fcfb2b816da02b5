"""The PPO baseline without torch: the trained deterministic actor as numpy weights.

``export_actor(model, path)`` writes the MLP of a stable-baselines3 PPO ``MlpPolicy`` actor
(``mlp_extractor.policy_net`` then ``action_net``) to an ``.npz``; ``NumpyPolicy`` runs it with
numpy and clips to the action space like SB3's ``predict(deterministic=True)``, so evaluating
the shipped policy needs neither torch nor stable-baselines3.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

SHIPPED = "ppo_diffdrive.npz"
SHIPPED_NAV = "ppo_nav.npz"
ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}


class NumpyPolicy:
    """A deterministic MLP actor in numpy, with SB3's ``predict`` signature."""

    def __init__(
        self,
        weights: list[np.ndarray],
        biases: list[np.ndarray],
        activation: str,
        low: float = -1.0,
        high: float = 1.0,
    ):
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; allowed: {list(ACTIVATIONS)}")
        if len(weights) != len(biases) or not weights:
            raise ValueError("need one bias per weight matrix and at least one layer")
        self.weights = [np.asarray(w, dtype=np.float32) for w in weights]
        self.biases = [np.asarray(b, dtype=np.float32) for b in biases]
        self.activation = activation
        self._act = ACTIVATIONS[activation]
        self.low, self.high = low, high
        self.obs_dim = self.weights[0].shape[1]

    @classmethod
    def load(cls, path: str | Path | None = None) -> NumpyPolicy:
        """Load an exported actor; without a path, the policy shipped in baselines/models."""
        if path is None:
            path = resources.files("baselines") / "models" / SHIPPED
        with np.load(str(path)) as data:
            layers = int(data["layers"])
            return cls(
                [data[f"w{i}"] for i in range(layers)],
                [data[f"b{i}"] for i in range(layers)],
                str(data["activation"]),
                float(data["low"]),
                float(data["high"]),
            )

    @classmethod
    def load_nav(cls) -> NumpyPolicy:
        """The shipped navigation policy for DiffDriveNav-v0 (``diffdrive-train --task nav``)."""
        return cls.load(resources.files("baselines") / "models" / SHIPPED_NAV)

    def save(self, path: str | Path) -> None:
        arrays = {f"w{i}": w for i, w in enumerate(self.weights)}
        arrays.update({f"b{i}": b for i, b in enumerate(self.biases)})
        np.savez(
            path,
            layers=len(self.weights),
            activation=self.activation,
            low=self.low,
            high=self.high,
            **arrays,
        )

    def reset(self, seed: int | None = None) -> None:
        """Stateless: nothing to forget between episodes."""

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        x = np.asarray(observation, dtype=np.float32)
        if x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation must have {self.obs_dim} values, got shape {x.shape}")
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w.T + b
            if i < len(self.weights) - 1:
                x = self._act(x)
        return np.clip(x, self.low, self.high), state


def export_actor(model: Any, path: str | Path) -> NumpyPolicy:
    """Write a stable-baselines3 PPO MlpPolicy's deterministic actor to ``path`` (.npz)."""
    import torch.nn as nn

    policy = model.policy
    layers = [m for m in policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)]
    layers.append(policy.action_net)
    acts = {type(m) for m in policy.mlp_extractor.policy_net if not isinstance(m, nn.Linear)}
    names = {nn.Tanh: "tanh", nn.ReLU: "relu"}
    if len(acts) != 1 or next(iter(acts)) not in names:
        raise ValueError(f"cannot export activations {acts}: only Tanh or ReLU MLPs")
    space = model.action_space
    actor = NumpyPolicy(
        [m.weight.detach().cpu().numpy() for m in layers],
        [m.bias.detach().cpu().numpy() for m in layers],
        names[next(iter(acts))],
        float(space.low.min()),
        float(space.high.max()),
    )
    actor.save(path)
    return actor
