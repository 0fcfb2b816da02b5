"""Metrics against hand computations and evo; TUM round trip."""

import math

import numpy as np
import pytest

from deduction import ate, final_drift, heading_drift, load_tum, path_length, rpe, save_tum


def _random_walk(n, seed):
    rng = np.random.default_rng(seed)
    th = np.cumsum(rng.normal(0, 0.05, n))
    steps = rng.uniform(0.01, 0.05, n)
    xy = np.cumsum(np.column_stack([steps * np.cos(th), steps * np.sin(th)]), axis=0)
    return np.column_stack([xy, (th + np.pi) % (2 * np.pi) - np.pi])


def test_metrics_on_a_known_offset():
    true = np.column_stack([np.linspace(0, 10, 11), np.zeros(11), np.zeros(11)])
    ded = true + [0.0, 0.3, 0.0]
    ded[:, 2] = np.linspace(0, 0.1, 11)
    assert ate(true, ded) == pytest.approx(0.3)
    assert final_drift(true, ded) == pytest.approx((0.3, 3.0))
    assert heading_drift(true, ded) == pytest.approx(math.degrees(0.1) / 10)
    assert path_length(true) == pytest.approx(10.0)


def test_final_drift_uses_path_length_not_chord():
    t = np.linspace(0, 2 * np.pi, 201)
    true = np.column_stack([np.cos(t), np.sin(t), t])
    ded = true.copy()
    ded[-1, :2] += [0.0, 0.0628]
    _, pct = final_drift(true, ded)
    assert pct == pytest.approx(1.0, rel=1e-3)  # 6.28 cm on 2 pi m


def test_rpe_translation_and_rotation():
    true = np.column_stack([np.linspace(0, 10, 101), np.zeros(101), np.zeros(101)])
    scaled = true.copy()
    scaled[:, 0] *= 1.02  # 2 % too long everywhere
    out = rpe(true, scaled, length=1.0)
    assert out["translation_pct"] == pytest.approx(2.0, rel=1e-6)
    assert out["rotation_deg_per_m"] == pytest.approx(0.0, abs=1e-12)
    assert out["segments"] == 91
    turning = true.copy()
    turning[:, 2] = np.linspace(0, 1.0, 101)  # 0.1 rad per metre heading drift
    assert rpe(true, turning, 1.0)["rotation_deg_per_m"] == pytest.approx(math.degrees(0.1))
    assert rpe(true, scaled, length=100.0)["segments"] == 0


def test_bad_metric_input():
    with pytest.raises(ValueError, match="shape"):
        ate(np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="finite"):
        ate(np.zeros((2, 3)), np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match="length"):
        rpe(np.zeros((2, 3)), np.zeros((2, 3)), length=0)


def test_tum_round_trip(tmp_path):
    poses = _random_walk(300, 0)
    t = np.arange(300) * 0.05
    save_tum(tmp_path / "a.tum", t, poses)
    t2, p2 = load_tum(tmp_path / "a.tum")
    np.testing.assert_allclose(t2, t, atol=1e-9)
    np.testing.assert_allclose(p2[:, :2], poses[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.angle(np.exp(1j * (p2[:, 2] - poses[:, 2]))), 0, atol=1e-8)
    with pytest.raises(ValueError, match="shape"):
        save_tum(tmp_path / "b.tum", t[:-1], poses)


def test_ate_equals_evo_ape_rmse(tmp_path):
    file_interface = pytest.importorskip("evo.tools.file_interface")
    from evo.core import metrics

    true = _random_walk(2000, 1)
    ded = _random_walk(2000, 2)
    ded[:, :2] = true[:, :2] + np.cumsum(np.random.default_rng(3).normal(0, 0.002, (2000, 2)), 0)
    t = np.arange(2000) * 0.05
    save_tum(tmp_path / "true.tum", t, true)
    save_tum(tmp_path / "ded.tum", t, ded)
    ref = file_interface.read_tum_trajectory_file(str(tmp_path / "true.tum"))
    est = file_interface.read_tum_trajectory_file(str(tmp_path / "ded.tum"))
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    evo_rmse = ape.get_statistic(metrics.StatisticsType.rmse)
    _, true_back = load_tum(tmp_path / "true.tum")
    _, ded_back = load_tum(tmp_path / "ded.tum")
    assert ate(true_back, ded_back) == pytest.approx(evo_rmse, abs=1e-6)
    assert ate(true, ded) == pytest.approx(evo_rmse, abs=1e-6)
    assert evo_rmse > 0.01
