"""A 24-hour static run (the audit's check, kept): a still, noisy, biased unit for 24 h at
10 Hz (864 000 samples). Reference: the true attitude, constant. Roll/pitch stay within a
fraction of a degree of it, the heading does not drift, the quaternion stays unit."""

from __future__ import annotations

import numpy as np

import acs_jax
from acs_jax.api import have_compiler
from acs_jax.rotation import quat_from_rpy


def test_a_day_at_rest_does_not_drift():
    rate, hours = 10.0, 24.0
    n = int(rate * 3600 * hours)
    rng = np.random.default_rng(7)
    rpy = np.deg2rad([3.0, -2.0, 40.0])
    q = np.asarray(quat_from_rpy(*rpy), np.float64)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    f_b = R.T @ np.array([0.0, 0.0, 9.81])
    m_b = R.T @ np.array([0.0, 20.0, -45.0])  # µT, ENU, north and down
    gyr = (np.array([0.004, -0.003, 0.002]) + 0.002 * rng.standard_normal((n, 3))).astype(np.float32)
    acc = (f_b + 0.02 * rng.standard_normal((n, 3))).astype(np.float32)
    mag = (m_b + 0.3 * rng.standard_normal((n, 3))).astype(np.float32)
    backend = "c" if have_compiler() else "jax"
    est = acs_jax.estimate(gyr, acc, mag, rate_hz=rate, backend=backend)
    qs = np.asarray(est.quat, np.float64)
    assert np.all(np.isfinite(qs)) and np.allclose(np.linalg.norm(qs, axis=1), 1.0, atol=1e-5)
    err = np.rad2deg(np.abs(np.asarray(est.rpy)[-int(rate * 3600):] - rpy[None]))  # the last hour
    err[:, 2] = np.minimum(err[:, 2], 360.0 - err[:, 2])
    assert err[:, :2].max() < 0.5, err[:, :2].max()
    assert err[:, 2].max() < 1.0, err[:, 2].max()
