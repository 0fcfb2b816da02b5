"""The shipped policy's exact forward pass: the same bits as a fixed-order pure-Python reference,
and on every SIMD path (numpy's wide loops off, numba compiling for a generic x86-64 CPU)."""

from __future__ import annotations

import math
import os
import re
import struct
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from baselines import ppo
from baselines.ppo import NumpyPolicy

# numpy's dispatch below AVX2 (SSE4.2 only); NUMBA_CPU_NAME=generic: numba without AVX or FMA.
NARROW = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V3 X86_V4 AVX512_ICL AVX512_SPR",
    "NUMBA_CPU_NAME": "generic",
}


def ref_tanh(x: float) -> float:
    """The exact pass's tanh restated on Python floats (each operation rounded once, in order)."""
    y = -2.0 * min(abs(x), 20.0)
    k = math.floor(y * ppo.INV_LN2 + 0.5)
    r = (y - k * ppo.LN2_HI) - k * ppo.LN2_LO
    p = ppo.INV_FACTORIALS[12]
    for c in reversed(ppo.INV_FACTORIALS[:12]):
        p = c + r * p
    scale = math.ldexp(1.0, k)
    e = (scale - 1.0) + (r + r * (r * p)) * scale
    return math.copysign(-e / (2.0 + e), x)


def ref_forward(policy: NumpyPolicy, obs: np.ndarray) -> np.ndarray:
    """Python floats, for every output: ((w0 x0 + w1 x1) + ...) + b, then the activation."""
    a = [float(v) for v in obs]
    layers = list(zip(policy.weights, policy.biases))
    for n, (w, b) in enumerate(layers):
        out = []
        for i in range(w.shape[0]):
            acc = 0.0
            for j in range(w.shape[1]):
                acc = acc + float(w[i, j]) * a[j]
            v = acc + float(b[i])
            if n < len(layers) - 1:
                v = ref_tanh(v) if policy.activation == "tanh" else max(v, 0.0)
            out.append(v)
        a = out
    return np.array([min(max(v, policy.low), policy.high) for v in a], dtype=np.float32)


def ulps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance in float64 units in the last place (same-sign values)."""
    return np.abs(a.view(np.int64) - b.view(np.int64))


def tanh_inputs(rng: np.random.Generator) -> np.ndarray:
    edges = [0.0, -0.0, 2.0**-27, -(2.0**-27), 20.0, -20.0, np.nextafter(20.0, 0), 1e300,
             -1e300, 5e-324, -5e-324, 1e-300, 0.5, 1.0, 19.06, math.log(2) / 4]  # fmt: skip
    tiny = np.sign(rng.uniform(-1, 1, 2000)) * 10.0 ** rng.uniform(-12, 1.3, 2000)
    return np.concatenate([edges, rng.uniform(-25, 25, 6000), rng.uniform(-1.5, 1.5, 6000), tiny])


def test_tanh_equals_pure_python_reference():
    xs = tanh_inputs(np.random.default_rng(0))
    got = np.array([ppo._tanh(float(x)) for x in xs])
    want = np.array([ref_tanh(float(x)) for x in xs])
    assert got.tobytes() == want.tobytes()
    assert struct.pack("d", ppo._tanh(-0.0)) == struct.pack("d", -0.0)
    assert struct.pack("d", ppo._tanh(0.0)) == struct.pack("d", 0.0)


def test_tanh_accuracy_and_symmetry():
    xs = tanh_inputs(np.random.default_rng(1))
    got = np.array([ppo._tanh(float(x)) for x in xs])
    libm = np.array([math.tanh(x) for x in xs])
    assert ulps(np.abs(got), np.abs(libm)).max() <= 3  # glibc's tanh is itself up to 2 ulp off
    assert np.array_equal([ppo._tanh(-float(x)) for x in xs], -got)
    mpmath = pytest.importorskip("mpmath", reason="the correctly rounded check needs mpmath")
    mpmath.mp.prec = 120
    some = xs[::7]
    exact = np.array([float(mpmath.tanh(mpmath.mpf(float(x)))) for x in some])
    assert ulps(np.abs(got[::7]), np.abs(exact)).max() <= 2


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_exact_forward_equals_fixed_order_reference(activation):
    rng = np.random.default_rng(2)
    sizes = [(9, 7), (11, 9), (3, 11)]
    weights = [rng.normal(0, 1.5, s).astype(np.float32) for s in sizes]
    biases = [rng.normal(0, 0.5, s[0]).astype(np.float32) for s in sizes]
    policy = NumpyPolicy(weights, biases, activation, -1.0, 1.0)
    obs = rng.uniform(-3, 3, (200, 7)).astype(np.float32)
    want = np.stack([ref_forward(policy, o) for o in obs])
    got = np.stack([policy.predict(o)[0] for o in obs])
    assert got.dtype == np.float32 and got.tobytes() == want.tobytes()
    assert policy.predict(obs)[0].tobytes() == want.tobytes()  # a batch gives the same rows
    assert policy.predict(obs.reshape(4, 50, 7))[0].tobytes() == want.tobytes()
    assert np.abs(want).max() == 1.0  # the clip was exercised


@pytest.mark.parametrize("load", [NumpyPolicy.load, NumpyPolicy.load_nav], ids=["roam", "nav"])
def test_shipped_policies_exact_and_legacy(load):
    exact, legacy = load(), load(exact=False)
    obs = np.random.default_rng(3).uniform(0, 1, (60, exact.obs_dim)).astype(np.float32)
    want = np.stack([ref_forward(exact, o) for o in obs])
    assert exact.predict(obs)[0].tobytes() == want.tobytes()
    # exact=False is v0/v1's pass unchanged: float32 BLAS matmul, np.tanh, clip.
    x = obs
    for i, (w, b) in enumerate(zip(legacy.weights, legacy.biases)):
        x = x @ w.T + b
        x = np.tanh(x) if i < len(legacy.weights) - 1 else x
    old = np.clip(x, -1.0, 1.0)
    assert legacy.predict(obs)[0].tobytes() == old.tobytes()
    np.testing.assert_allclose(want, old, atol=2e-6)  # the same network, to float32 rounding


def test_no_fused_multiply_add_in_the_compiled_kernel():
    if ppo.numba is None:
        pytest.skip("numba is not installed: the pure-Python kernel runs (same bits)")
    policy = NumpyPolicy.load()
    obs = np.zeros((1, 34))
    args = (obs, policy._wflat, policy._bflat, policy._dims, 0, -1.0, 1.0, np.empty((1, 2)))
    # A fresh compile of the same code (numba cannot inspect a kernel loaded from its cache).
    fresh = ppo.numba.njit(cache=False)(ppo._forward_kernel.py_func)
    fresh(*args)
    asm = fresh.inspect_asm(fresh.signatures[0])
    assert re.search(r"\bv?mul[sp]d\b", asm)  # the arithmetic is in there (the check can fail)
    assert not re.search(r"\bv?f(n)?m(add|sub)\d", asm), "the kernel contracts to FMA"
    tanh = ppo.numba.njit(cache=False)(ppo._tanh.py_func)
    tanh(0.3)
    assert not re.search(r"\bv?f(n)?m(add|sub)\d", tanh.inspect_asm(tanh.signatures[0]))
    # The pattern does find a contraction where numba is allowed one (fastmath), on this CPU.
    fused = ppo.numba.njit(fastmath=True)(lambda a, b, c: a * b + c)
    fused(1.0, 2.0, 3.0)
    from numpy._core._multiarray_umath import __cpu_features__ as features

    if features.get("FMA3"):
        assert re.search(r"\bv?f(n)?m(add|sub)\d", fused.inspect_asm(fused.signatures[0]))


SCRIPT = textwrap.dedent("""
    import hashlib, numpy as np
    from baselines.ppo import NumpyPolicy
    rng = np.random.default_rng(4)
    for load in (NumpyPolicy.load, NumpyPolicy.load_nav):
        for exact in (True, False):
            p = load(exact=exact)
            obs = rng.uniform(0, 1, (300, p.obs_dim)).astype(np.float32)
            acts = np.stack([p.predict(o)[0] for o in obs])
            print(exact, hashlib.sha256(acts.tobytes()).hexdigest())
""")


def run_script(code: str, extra_env: dict[str, str]) -> list[str]:
    env = {**os.environ, **extra_env}
    cwd = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = cwd + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=cwd, check=True, timeout=300)  # fmt: skip
    return out.stdout.split("\n")


def test_same_actions_on_every_simd_path():
    wide, narrow = run_script(SCRIPT, {}), run_script(SCRIPT, NARROW)
    exact = [(w, n) for w, n in zip(wide, narrow) if w.startswith("True")]
    assert len(exact) == 2 and all(w == n for w, n in exact)
    from numpy._core._multiarray_umath import __cpu_features__ as features

    if features.get("AVX2"):  # the check can fail: np.tanh's AVX2 and SSE loops differ here
        legacy = [(w, n) for w, n in zip(wide, narrow) if w.startswith("False")]
        assert any(w != n for w, n in legacy)


def test_bad_input():
    policy = NumpyPolicy.load()
    for bad in (np.full(34, np.nan), np.r_[np.zeros(33), np.inf]):
        with pytest.raises(ValueError, match="finite"):
            policy.predict(bad.astype(np.float32))
    with pytest.raises(ValueError, match="34 values"):
        policy.predict(np.float32(1.0))
    with pytest.raises(ValueError, match="exact must be True or False"):
        NumpyPolicy.load(exact="yes")
    w = [np.ones((4, 3)), np.ones((2, 5))]
    with pytest.raises(ValueError, match="takes 5 inputs"):
        NumpyPolicy(w, [np.ones(4), np.ones(2)], "tanh")
    with pytest.raises(ValueError, match="do not match"):
        NumpyPolicy(w[:1], [np.ones(3)], "tanh")
    with pytest.raises(ValueError, match="finite"):
        NumpyPolicy([np.full((2, 3), np.nan)], [np.ones(2)], "tanh")


EPISODES = textwrap.dedent("""
    import dataclasses
    import json
    from baselines.benchmark.episode import run_episode
    from baselines.benchmark.protocol import PROTOCOLS, episode_tasks
    tasks = episode_tasks(["ppo"], PROTOCOLS["v2"][1])  # v2: the exact pass (v1 keeps float32)
    picked = [t for t in tasks if t.scene == "clutter"][:2] + [tasks[-1]]
    for t in picked:
        r = run_episode(dataclasses.replace(t, keep_trajectory=False)).to_json()
        print(t.track, t.preset, t.scene, json.dumps(r["metrics"], sort_keys=True))
""")


@pytest.mark.slow
def test_ppo_episodes_identical_on_every_simd_path():
    wide, narrow = run_script(EPISODES, {}), run_script(EPISODES, NARROW)
    assert len([line for line in wide if line]) == 3
    assert wide == narrow


def test_protocols_v0_and_v1_rank_the_policies_they_published():
    """v0 and v1 run release 0.3's shipped policies (kept byte for byte in baselines/models/0.3)
    with the float32 pass; v2 runs today's shipped ones with the exact pass."""
    import hashlib
    from importlib import resources

    from baselines.benchmark.controllers import BUILTINS
    from baselines.benchmark.protocol import BUILTIN_PAIRS, BUILTIN_PAIRS_V2

    published = {
        "ppo_diffdrive.npz": "9132404540e395dadf2a61954333f2d09ea8f42fe1192c62f465efa4bcc133e1",
        "ppo_nav.npz": "ba4c056796b25d401a5b22b6d849fbc21c712414897369ffcb732cfb727f17ee",
    }
    folder = resources.files("baselines") / "models" / "0.3"
    for name, digest in published.items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest
    assert BUILTINS["ppo"] == "baselines.ppo:NumpyPolicy.load(exact=False, release='0.3')"
    assert (
        BUILTIN_PAIRS["ppo"][1] == "baselines.ppo:NumpyPolicy.load_nav(exact=False, release='0.3')"
    )
    assert BUILTIN_PAIRS_V2["ppo"] == (
        "baselines.ppo:NumpyPolicy.load",
        "baselines.ppo:NumpyPolicy.load_nav",
    )
    old = NumpyPolicy.load(release="0.3")
    np.testing.assert_array_equal(old.weights[0], np.load(str(folder / "ppo_diffdrive.npz"))["w0"])
    with pytest.raises(ValueError, match="release '0.1'.*0.3"):
        NumpyPolicy.load_nav(release="0.1")
    with pytest.raises(ValueError, match="a path or a release"):
        NumpyPolicy.load(path=folder / "ppo_nav.npz", release="0.3")


def test_v0_and_v1_keep_release_03s_policies_when_another_ships(monkeypatch):
    """With today's shipped files replaced (here: gone), v2's ppo fails to load while v0/v1's
    builtins still load release 0.3's weights."""
    from importlib import resources

    from baselines.benchmark.controllers import load_controller
    from baselines.benchmark.protocol import BUILTIN_PAIRS, BUILTIN_PAIRS_V2

    monkeypatch.setattr(ppo, "SHIPPED", "no-such-policy.npz")
    monkeypatch.setattr(ppo, "SHIPPED_NAV", "no-such-nav-policy.npz")
    folder = resources.files("baselines") / "models" / "0.3"
    for spec, name in (("ppo", "ppo_diffdrive.npz"), (BUILTIN_PAIRS["ppo"][1], "ppo_nav.npz")):
        policy = load_controller(spec)
        with np.load(str(folder / name)) as published:
            last = f"w{len(policy.weights) - 1}"
            np.testing.assert_array_equal(policy.weights[-1], published[last])
        assert not policy.exact  # the float32 pass they were published with
    for spec in BUILTIN_PAIRS_V2["ppo"]:
        with pytest.raises(Exception, match="no-such"):
            load_controller(spec)


def test_load_says_what_a_wrong_file_is_and_save_writes_the_name_given(tmp_path):
    """An SB3 model zip was 'KeyError: layers is not a file in the archive', a text file
    numpy's 'pickled (object) data', and save('actor') wrote actor.npz."""
    import zipfile

    policy = NumpyPolicy.load()
    policy.save(tmp_path / "actor")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["actor"]
    again = NumpyPolicy.load(tmp_path / "actor")
    assert all(np.array_equal(a, b) for a, b in zip(again.weights, policy.weights))
    with zipfile.ZipFile(tmp_path / "best_model.zip", "w") as z:
        z.writestr("data", "{}")
    (tmp_path / "notes.txt").write_text("not a policy")
    for name in ("best_model.zip", "notes.txt"):
        with pytest.raises(ValueError, match=f"{name}: not an exported NumpyPolicy.*policy.npz"):
            NumpyPolicy.load(tmp_path / name)
    with pytest.raises(ValueError, match="gone.npz: no such file"):
        NumpyPolicy.load(tmp_path / "gone.npz")
