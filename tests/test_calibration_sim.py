"""Simulated sessions: the fits recover known parameters within 3 of their reported standard deviations."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _calib_sim import G, random_truth, session
from scipy.spatial.transform import Rotation

from acs_jax.calibration import (ellipsoid_fit, fit_temperature, full_turns, multipose, multipose_acc, rate_table,
                                 six_position)
from acs_jax.calibration.model import Calibration, correct_acc
from acs_jax.calibration.session import face_means
from acs_jax.calibration.static import detect_static, poses_from_intervals


def z_scores(est, std, truth, mask=None):
    est, std, truth = (np.asarray(x, np.float64) for x in (est, std, truth))
    m = np.ones(est.shape, bool) if mask is None else mask
    assert np.all(std[m] > 0)
    return np.abs(est - truth)[m] / std[m]


def check_3sigma(pairs):
    """All |error|/σ ≤ 3, and the σ not absurdly large (mean z² not ≪ 1 would mean a useless σ)."""
    z = np.concatenate([z_scores(*p) for p in pairs])
    assert z.max() <= 3.0, f"max z {z.max():.2f}"
    assert np.mean(z**2) > 0.05, f"standard deviations too pessimistic: mean z² {np.mean(z**2):.3f}"
    return z


@pytest.fixture(scope="module")
def sim_session():
    rng = np.random.default_rng(7)
    truth = random_truth(rng)
    rec = session(rng, truth, n_poses=40)
    return truth, rec


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_multipose_acc_recovers_truth(sim_session, dtype):
    truth, rec = sim_session
    iv = detect_static(rec.acc, 100.0, rec.gyr)
    assert len(iv) == 40
    poses = poses_from_intervals(rec.acc, rec.gyr, iv)
    with jax.enable_x64(dtype == "float64"):
        res = multipose_acc(poses.acc_mean, g=G, dtype=getattr(jnp, dtype))
        assert res.calibration.acc_M.dtype == getattr(jnp, dtype)
        check_3sigma([(res.calibration.acc_M, res.std.acc_M, truth["acc_M"], np.triu(np.ones((3, 3), bool))),
                      (res.calibration.acc_b, res.std.acc_b, truth["acc_b"])])
        assert float(res.extra["gravity_norm_rms"]) < 0.01


def test_multipose_session_gyro_recovers_truth(sim_session):
    truth, rec = sim_session
    with jax.enable_x64(True):
        acc, gyr, rep = multipose(rec, g=G, ks=(3, 6))
        assert rep["n_poses"] == 40
        check_3sigma([(gyr.calibration.gyr_M, gyr.std.gyr_M, truth["gyr_M"]),
                      (gyr.calibration.gyr_b, gyr.std.gyr_b, truth["gyr_b"])])
        assert not gyr.warning


def _faces_truth(rng):
    t = random_truth(rng, upper_acc=False)
    faces = []
    for j in range(3):
        for s in (1.0, -1.0):
            faces.append(s * G * np.eye(3)[j])
    return t, np.array(faces)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
@pytest.mark.parametrize("method", ["axes", "lsq"])
def test_six_position_recovers_truth(dtype, method):
    rng = np.random.default_rng(3)
    t, a = _faces_truth(rng)
    n, sig = 500, 0.02
    samples = [a_k @ t["acc_M"].T + t["acc_b"] + sig * rng.standard_normal((n, 3)) for a_k in a]
    data = np.concatenate(samples)
    means, sem = face_means(data, [(i * n, (i + 1) * n) for i in range(6)])
    with jax.enable_x64(dtype == "float64"):
        res = six_position(means, ["x_p", "x_a", "y_p", "y_a", "z_p", "z_a"], g=G, dtype=getattr(jnp, dtype),
                           method=method, sem=sem)
        check_3sigma([(res.calibration.acc_M, res.std.acc_M, t["acc_M"]), (res.calibration.acc_b, res.std.acc_b, t["acc_b"])])
        # names are optional: the faces are recognised from the averages
        res2 = six_position(means[::-1], g=G, dtype=getattr(jnp, dtype), method=method, sem=sem[::-1])
        np.testing.assert_allclose(res2.calibration.acc_M, res.calibration.acc_M, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_rate_table_recovers_truth(dtype):
    rng = np.random.default_rng(4)
    t = random_truth(rng)
    rates = np.radians(100.0) * np.concatenate([np.eye(3), -np.eye(3)])
    n, sig = 400, 0.005
    means = np.array([r @ t["gyr_M"].T + t["gyr_b"] + sig * rng.standard_normal((n, 3)).mean(0) for r in rates])
    with jax.enable_x64(dtype == "float64"):
        res = rate_table(rates, means, dtype=getattr(jnp, dtype))
        check_3sigma([(res.calibration.gyr_M, res.std.gyr_M, t["gyr_M"]), (res.calibration.gyr_b, res.std.gyr_b, t["gyr_b"])])


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_full_turns_recover_truth(dtype):
    rng = np.random.default_rng(5)
    t = random_truth(rng)
    rate, n_turn, n_static, sig = 100.0, 400, 600, 0.005
    parts, turns, statics = [], [], []
    i = 0
    for j in range(3):
        s = np.linspace(0, 1, n_turn + 1)
        speed = -2 * np.pi * np.diff(s * s * (3 - 2 * s)) * rate     # one full turn, negative sense (as imucal)
        w = np.outer(speed, np.eye(3)[j])
        parts += [np.zeros((n_static, 3)), w]
        statics.append((i, i + n_static))
        turns.append((i + n_static, i + n_static + n_turn))
        i += n_static + n_turn
    om = np.concatenate(parts)
    g = om @ t["gyr_M"].T + t["gyr_b"] + sig * rng.standard_normal(om.shape)
    tt = np.arange(len(g)) / rate
    with jax.enable_x64(dtype == "float64"):
        res = full_turns(g, tt, turns, statics, dtype=getattr(jnp, dtype))
        check_3sigma([(res.calibration.gyr_M, res.std.gyr_M, t["gyr_M"]), (res.calibration.gyr_b, res.std.gyr_b, t["gyr_b"])])
        np.testing.assert_allclose(np.asarray(res.extra["turn_angles_deg"]), -360.0, atol=1e-3)


def test_temperature_recovers_truth():
    rng = np.random.default_rng(6)
    c = np.array([[0.01, -2e-4], [-0.02, 1e-4], [0.015, 3e-4]])      # m/s² per °C, per °C²
    s = np.array([[2e-4, -3e-6], [-1e-4, 2e-6], [3e-4, 1e-6]])       # relative per °C, per °C²
    Tref, sig = 25.0, 0.002
    poses = Rotation.from_rotvec([[0, 0, 0], [np.pi, 0, 0], [0, np.pi / 2, 0], [np.pi / 2, 0, 0], [0, -np.pi / 2, 0],
                                  [-np.pi / 2, 0, 0]])
    x, T, seg = [], [], []
    for p, R in enumerate(poses):
        y = R.inv().apply([0, 0, G]) * 1.01 + 0.2                     # the reading at T_ref (some scale and bias)
        temps = np.linspace(5, 45, 80)
        dT = (temps - Tref)[:, None]
        x.append(y * (1 + s[:, 0] * dT + s[:, 1] * dT**2) + c[:, 0] * dT + c[:, 1] * dT**2
                 + sig * rng.standard_normal((len(temps), 3)))
        T.append(temps)
        seg.append(np.full(len(temps), p))
    x, T, seg = np.concatenate(x), np.concatenate(T), np.concatenate(seg)
    with jax.enable_x64(True):
        res = fit_temperature(x, T, seg, "acc", degree=2, temp_ref=Tref)
        check_3sigma([(res.calibration.acc_temp_bias, res.std.acc_temp_bias, c),
                      (res.calibration.acc_temp_scale, res.std.acc_temp_scale, s)])
        # applying the model undoes the drift: corrected readings are the same at every temperature
        cal = res.calibration
        out = np.asarray(correct_acc(cal, jnp.asarray(x), jnp.asarray(T)))
        for p in range(len(poses)):
            assert np.std(out[seg == p], axis=0).max() < 3 * sig


@pytest.mark.parametrize("dtype", ["float64"])
def test_magnetometer_recovers_truth(dtype):
    rng = np.random.default_rng(8)
    A = rng.standard_normal((3, 3)) * 0.1
    M = np.eye(3) + 0.5 * (A + A.T)
    b = rng.standard_normal(3) * 20
    F, sig = 50.0, 0.3
    h = Rotation.random(1500, random_state=rng).apply([F, 0, 0])
    m = h @ M.T + b + sig * rng.standard_normal(h.shape)
    with jax.enable_x64(dtype == "float64"):
        res = ellipsoid_fit(m, field_norm=F, dtype=getattr(jnp, dtype))
        Mf = np.asarray(res.calibration.mag_M, np.float64)
        assert np.all(np.linalg.eigvalsh(Mf) > 0) and np.allclose(Mf, Mf.T, atol=1e-5)
        check_3sigma([(Mf, res.std.mag_M, M), (res.calibration.mag_b, res.std.mag_b, b)])
        assert float(res.rms) < 1.5 * sig
