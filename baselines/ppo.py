"""The PPO baseline without torch: the trained deterministic actor as numpy weights.

``export_actor(model, path)`` writes the MLP of a stable-baselines3 PPO ``MlpPolicy`` actor
(``mlp_extractor.policy_net`` then ``action_net``) to an ``.npz``; ``NumpyPolicy`` runs it and
clips to the action space like SB3's ``predict(deterministic=True)``, so evaluating the shipped
policy needs neither torch nor stable-baselines3.

Two forward passes (``NumpyPolicy(..., exact=...)``):

- ``exact=True`` (the default; protocol v2): float64 arithmetic in a fixed order, the activation
  built from + - * / and exact steps (``_tanh``), compiled by numba without ``fastmath`` (no
  reassociation, no fused multiply-add). IEEE 754 rounds each of those operations correctly,
  so the actions are the same bits on every x86-64 CPU, whatever its SIMD width, BLAS kernel
  or libm (the compiled kernel is pinned equal to a pure-Python restatement by the tests).
- ``exact=False`` (protocols v0 and v1, whose README rows it reproduces): float32 ``x @ w.T + b``
  (a BLAS kernel chosen per CPU) and ``np.tanh`` (a SIMD loop chosen per CPU: its AVX2/AVX-512
  loop and its SSE loop differ by up to 3 ulp on a third of the inputs).
"""

from __future__ import annotations

import math
import zipfile
import zlib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

try:
    import numba
except ImportError:  # pragma: no cover - the pure-Python kernel gives the same bits, slower
    numba = None

SHIPPED = "ppo_diffdrive.npz"
SHIPPED_NAV = "ppo_nav.npz"
# Earlier releases' shipped policies (roam, nav), kept for the protocols that published them.
RELEASES = {"0.3": ("0.3/ppo_diffdrive.npz", "0.3/ppo_nav.npz")}


def _shipped(task: str, release: str | None) -> Any:
    """The shipped policy file of ``task`` ("roam" or "nav"), of today's release (None) or of
    an earlier one."""
    models = resources.files("baselines") / "models"
    if release is None:
        return models / (SHIPPED if task == "roam" else SHIPPED_NAV)
    if release not in RELEASES:
        raise ValueError(
            f"release {release!r}: shipped policies are kept for releases {', '.join(RELEASES)} "
            "(or None, today's)"
        )
    roam, nav = RELEASES[release]
    return models / (roam if task == "roam" else nav)


ACTIVATIONS = {"tanh": np.tanh, "relu": lambda x: np.maximum(x, 0.0)}
ACTIVATION_CODES = {"tanh": 0, "relu": 1}  # the exact kernel's switch

# _tanh's constants: ln 2 split so that k * LN2_HI is exact for |k| < 2**20 (fdlibm's split).
LN2_HI = 6.93147180369123816490e-01
LN2_LO = 1.90821492927058770002e-10
INV_LN2 = 1.44269504088896338700e00
# 1/k! for k = 2..14: expm1's Taylor series; |r| <= ln2/2 leaves a remainder below 2e-17 of it.
INV_FACTORIALS = tuple(1.0 / math.factorial(k) for k in range(2, 15))
TANH_ONE = 20.0  # [-] tanh(x) rounds to 1 in float64 from x = 19.1 on
POW2 = np.array([2.0**k for k in range(-64, 1)])  # exact powers of two, 2**k at POW2[k + 64]


def _tanh(x):  # pragma: no cover - compiled; tests compare it with a pure-Python restatement
    """tanh in float64 within 2 ulp, from + - * / and exact steps only (floor, copysign, a
    table of powers of two): no libm and no SIMD-dispatched loop, so the same bits anywhere.

    tanh a = -e / (2 + e) with e = expm1(-2a) (no cancellation near 0); expm1(y) = 2**k e**r - 1
    = (2**k - 1) + 2**k expm1(r) with r = y - k ln 2 (Cody & Waite) and expm1(r) by Taylor to
    r**14 (Horner). No branch, so the loop around it stays simple.
    """
    y = -2.0 * min(abs(x), TANH_ONE)
    k = math.floor(y * INV_LN2 + 0.5)  # in [-58, 0]
    r = (y - k * LN2_HI) - k * LN2_LO  # |r| <= ln2/2 (+ rounding)
    p = INV_FACTORIALS[12]
    for j in range(11, -1, -1):
        p = INV_FACTORIALS[j] + r * p
    scale = POW2[int(k) + 64]
    e = (scale - 1.0) + (r + r * (r * p)) * scale  # both terms exact, one rounding in the sum
    return math.copysign(-e / (2.0 + e), x)  # keeps -0.0


def _forward_kernel(x, wflat, bflat, dims, act, low, high, out):  # pragma: no cover - compiled
    """The MLP on each row of x (B, dims[0]) into out (B, dims[-1]), float64, clipped.

    Layer l's weights are stored transposed, (n_in, n_out) row-major at its offset in wflat,
    so the inner loop runs over outputs (numba may vectorise it: the outputs are independent)
    while every output sums its terms in one fixed order: ((w0 x0 + w1 x1) + w2 x2) + ... + b.
    """
    width = 0
    for d in dims:
        width = max(width, d)
    a = np.empty(width)
    acc = np.empty(width)
    layers = len(dims) - 1
    for row in range(x.shape[0]):
        for j in range(dims[0]):
            a[j] = x[row, j]
        woff = 0
        boff = 0
        for layer in range(layers):
            n_in, n_out = dims[layer], dims[layer + 1]
            for i in range(n_out):
                acc[i] = 0.0
            for j in range(n_in):
                xj = a[j]
                base = woff + j * n_out
                for i in range(n_out):
                    acc[i] = acc[i] + wflat[base + i] * xj
            for i in range(n_out):
                v = acc[i] + bflat[boff + i]
                if layer < layers - 1:
                    v = _tanh(v) if act == 0 else max(v, 0.0)
                a[i] = v
            woff += n_in * n_out
            boff += n_out
        for i in range(dims[layers]):
            out[row, i] = min(max(a[i], low), high)


if numba is not None:
    _tanh = numba.njit(cache=True, nogil=True)(_tanh)
    _forward_kernel = numba.njit(cache=True, nogil=True)(_forward_kernel)


class NumpyPolicy:
    """A deterministic MLP actor without torch, with SB3's ``predict`` signature.

    ``exact=True`` (default) runs the CPU-independent float64 forward pass of the module
    docstring; ``exact=False`` the float32 numpy one of protocols v0 and v1. Both return float32
    actions clipped to [low, high].
    """

    def __init__(
        self,
        weights: list[np.ndarray],
        biases: list[np.ndarray],
        activation: str,
        low: float = -1.0,
        high: float = 1.0,
        exact: bool = True,
    ):
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; allowed: {list(ACTIVATIONS)}")
        if len(weights) != len(biases) or not weights:
            raise ValueError("need one bias per weight matrix and at least one layer")
        if not isinstance(exact, bool):
            raise ValueError(f"exact must be True or False, got {exact!r}")
        self.weights = [np.asarray(w, dtype=np.float32) for w in weights]
        self.biases = [np.asarray(b, dtype=np.float32) for b in biases]
        self._check_shapes()
        self.activation = activation
        self._act = ACTIVATIONS[activation]
        self.low, self.high = low, high
        self.obs_dim = self.weights[0].shape[1]
        self.exact = exact
        # The exact kernel's packing: float32 -> float64 is exact; weights transposed.
        self._wflat = np.concatenate([w.astype(np.float64).T.ravel() for w in self.weights])
        self._bflat = np.concatenate([b.astype(np.float64) for b in self.biases])
        self._dims = np.array([self.obs_dim] + [w.shape[0] for w in self.weights], np.int64)

    def _check_shapes(self) -> None:
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if w.ndim != 2 or b.shape != (w.shape[0],):
                raise ValueError(f"layer {i}: weight {w.shape} and bias {b.shape} do not match")
            if i and w.shape[1] != self.weights[i - 1].shape[0]:
                raise ValueError(f"layer {i} takes {w.shape[1]} inputs, the layer before "
                                 f"gives {self.weights[i - 1].shape[0]}")  # fmt: skip
            if not (np.isfinite(w).all() and np.isfinite(b).all()):
                raise ValueError(f"layer {i}: weights and biases must be finite")

    @classmethod
    def load(
        cls, path: str | Path | None = None, exact: bool = True, release: str | None = None
    ) -> NumpyPolicy:
        """Load an exported actor; without a path, the policy shipped in baselines/models, or
        the one an earlier release shipped (``release="0.3"``: baselines/models/0.3, which
        protocols v0 and v1 rank, as published).

        ``exact=False`` selects the forward pass of protocols v0 and v1 (see the class)."""
        if path is None:
            path = _shipped("roam", release)
        elif release is not None:
            raise ValueError("give a path or a release, not both")
        what = (
            f"{path}: not an exported NumpyPolicy (an .npz archive of layers, w0, b0, ...: the "
            "policy.npz that diffdrive-train writes; best_model.zip and final_model.zip are "
            "stable-baselines3 models)"
        )
        file = Path(str(path))
        if not file.is_file():
            raise ValueError(f"{path}: no such file" if not file.exists() else what)
        if not zipfile.is_zipfile(path):
            raise ValueError(what)
        try:
            with np.load(str(path), allow_pickle=False) as data:
                layers = int(data["layers"])
                return cls(
                    [data[f"w{i}"] for i in range(layers)],
                    [data[f"b{i}"] for i in range(layers)],
                    str(data["activation"]),
                    float(data["low"]),
                    float(data["high"]),
                    exact=exact,
                )
        except (KeyError, ValueError, OSError, zipfile.BadZipFile, EOFError, zlib.error) as e:
            raise ValueError(f"{what}: {e}") from None

    @classmethod
    def load_nav(cls, exact: bool = True, release: str | None = None) -> NumpyPolicy:
        """The shipped navigation policy for DiffDriveNav-v0 (``diffdrive-train --task nav``),
        or an earlier release's (``release``, as in ``load``)."""
        return cls.load(_shipped("nav", release), exact=exact)

    def save(self, path: str | Path) -> None:
        """Write the actor to an .npz archive at exactly ``path`` (no suffix added)."""
        arrays = {f"w{i}": w for i, w in enumerate(self.weights)}
        arrays.update({f"b{i}": b for i, b in enumerate(self.biases)})
        with open(path, "wb") as f:
            np.savez(
                f,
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
        if x.ndim == 0 or x.shape[-1] != self.obs_dim:
            raise ValueError(f"observation must have {self.obs_dim} values, got shape {x.shape}")
        if self.exact:
            return self._forward_exact(x), state
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            x = x @ w.T + b
            if i < len(self.weights) - 1:
                x = self._act(x)
        return np.clip(x, self.low, self.high), state

    def _forward_exact(self, x: np.ndarray) -> np.ndarray:
        """The fixed-order float64 pass on x (..., obs_dim) float32, cast to float32 at the end."""
        if not np.isfinite(x).all():
            raise ValueError("observation must be finite (no NaN or inf)")
        rows = np.ascontiguousarray(x.reshape(-1, self.obs_dim), dtype=np.float64)
        out = np.empty((rows.shape[0], self._dims[-1]))
        act = ACTIVATION_CODES[self.activation]
        low, high = float(self.low), float(self.high)
        _forward_kernel(rows, self._wflat, self._bflat, self._dims, act, low, high, out)
        return out.astype(np.float32).reshape(x.shape[:-1] + (self._dims[-1],))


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
