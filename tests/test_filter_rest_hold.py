"""``rest_hold``: the gyro is not integrated while the sensor rests (attitude hold).

Checked against the analytic truth of synthetic recordings (tests/synth.py): at rest the
held attitude wanders less than the free one under the same gyro noise, in motion the
rest weight is zero so the filter tracks as without the hold, and the exported C equals
JAX with the hold on.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from acs_jax.export.host import host_filter
from acs_jax.filter import FilterConfig, FilterParams, run, to_inputs
from acs_jax.metrics import error_angles
from acs_jax.rotation import quat_to_rpy
from synth import constant_rate, static_pose
from tests.firmware_helpers import TOL_DEG, angle_deg, jax_run, simulate

# 50 and 100 Hz recordings here: corrections every 2nd sample (25 / 50 Hz; the default 12 is
# meant for BROAD's 286 Hz: at 50 Hz it would correct at 4 Hz, measured +40 % static wander)
P = FilterParams.default()
CFG = FilterConfig(correct_every=2)


def _noisy(rec, seed, gyr_sigma=0.01, acc_sigma=0.05):
    rng = np.random.default_rng(seed)
    return dataclasses.replace(rec, gyr=rec.gyr + rng.normal(0.0, gyr_sigma, rec.gyr.shape),
                               acc=rec.acc + rng.normal(0.0, acc_sigma, rec.acc.shape),
                               mag=rec.mag + rng.normal(0.0, 0.3, rec.mag.shape))


def test_hold_reduces_the_static_wander_of_roll_and_pitch():
    rec = _noisy(static_pose((0.2, -0.1, 0.5), seconds=120.0, fs=50.0), seed=0)
    start = 10 * 50
    p2p = {}
    for hold in (0.0, 1.0):
        q = np.asarray(run(P.replace(rest_hold=hold), CFG, to_inputs(rec)).q)
        rp = np.rad2deg(np.asarray(quat_to_rpy(q))[start:, :2])
        p2p[hold] = float((rp.max(0) - rp.min(0)).max())
        inc = np.rad2deg(np.asarray(error_angles(q, rec.quat_ref.astype(np.float32))[2]))[start:]
        assert inc.mean() < 0.2  # held or not, the attitude is the true one on average
    assert p2p[1.0] < 0.6 * p2p[0.0], p2p


def test_hold_is_off_in_motion():
    rec = _noisy(constant_rate((0.3, -0.2, 0.6), seconds=20.0, fs=100.0, t_static=2.0), seed=1, gyr_sigma=0.002)
    errs = {}
    for hold in (0.0, 1.0):
        q = np.asarray(run(P.replace(rest_hold=hold), CFG, to_inputs(rec)).q)
        errs[hold] = np.rad2deg(np.asarray(error_angles(q, rec.quat_ref.astype(np.float32))[0]))[300:]
    assert errs[1.0].max() < 1.0
    assert abs(errs[1.0].mean() - errs[0.0].mean()) < 0.1


def test_c_equals_jax_with_the_hold_on():
    params = P.replace(rest_hold=1.0)
    n = 2500
    v = simulate(n, seed=5)
    v["gyr"][1200:2000] = 0.01 + np.random.default_rng(5).normal(0, 0.005, (800, 3)).astype(np.float32)
    for use_mag in (True, False):
        f = host_filter(params, config=CFG.replace(use_mag=use_mag))
        f.reset()
        err = angle_deg(f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"])[0],
                        jax_run(params, **v, use_mag=use_mag, correct_every=CFG.correct_every))
        assert err.max() <= TOL_DEG, f"use_mag={use_mag}: max {err.max():.2e} deg"
