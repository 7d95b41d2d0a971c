"""The attitude filter against analytic attitudes, peers of itself (batch = single) and
finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.filter import FilterConfig, FilterParams, align_rpy, coarse_alignment, run, run_batch, stack_inputs, to_inputs
from acs_jax.metrics import error_angles
from acs_jax.rotation import quat_from_rpy

from synth import B_ENU, G, constant_rate, static_pose

P = FilterParams.default()
CFG = FilterConfig()  # correct_every 12, 9-axis, float32
CFG6 = FilterConfig(use_mag=False)


def max_err_deg(q, q_ref, start=0):
    """Max total error angle (deg) in float64 NumPy: |2 acos|w|| of q ⊗ q_ref⁻¹."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w = np.abs(np.sum(q * np.asarray(q_ref, np.float64), axis=-1))  # w of q ⊗ q_ref⁻¹
    return float(np.rad2deg(np.max(2 * np.arccos(np.clip(w, 0, 1))[start:])))


@pytest.mark.parametrize("rpy_deg", [(0, 0, 0), (30, -20, 50), (-60, 45, -120), (170, 10, 90)])
def test_static_tilt_is_exact(rpy_deg):
    rec = static_pose(np.deg2rad(rpy_deg), seconds=3.0)
    q = run(P, CFG, to_inputs(rec)).q
    assert max_err_deg(q, rec.quat_ref) < 0.01


@pytest.mark.parametrize("omega", [(0.0, 0.0, 1.0), (0.5, -0.3, 0.2), (2.0, 0.0, 0.0)])
def test_constant_rate_rotation_follows_analytic_attitude(omega):
    rec = constant_rate(omega, seconds=15.0, fs=200.0, rpy0=(0.1, -0.2, 0.3))
    q = run(P, CFG, to_inputs(rec)).q
    assert max_err_deg(q, rec.quat_ref) < 0.05


def test_constant_rate_with_jittered_timestamps():
    rec = constant_rate((0.3, 0.4, -0.5), seconds=10.0, fs=100.0, jitter=0.5)
    assert np.ptp(np.diff(rec.t)) > 0.004
    q = run(P, CFG, to_inputs(rec)).q
    assert max_err_deg(q, rec.quat_ref) < 0.05


def test_six_axis_mode_integrates_heading():
    rec = constant_rate((0.0, 0.0, 0.7), seconds=10.0, fs=100.0, rpy0=(0.0, 0.0, 0.0))
    q = run(P, CFG6, to_inputs(rec.without_mag())).q
    assert max_err_deg(q, rec.quat_ref) < 0.05


def test_float64_on_request():
    rec = constant_rate((0.2, 0.1, 0.3), seconds=5.0, fs=100.0)
    jax.config.update("jax_enable_x64", True)
    try:
        p64 = FilterParams.default(jnp.float64)
        q = run(p64, CFG.replace(dtype="float64"), to_inputs(rec, dtype=jnp.float64)).q
        assert q.dtype == jnp.float64
        assert max_err_deg(q, rec.quat_ref) < 0.01
    finally:
        jax.config.update("jax_enable_x64", False)


@pytest.mark.parametrize("rpy_deg", [(10, 20, 30), (-45, 5, -170), (0, 80, 0), (120, -30, 45)])
def test_coarse_alignment_recovers_rpy(rpy_deg):
    rpy = np.deg2rad(rpy_deg)
    rec = static_pose(rpy, seconds=4.0)
    est = np.asarray(align_rpy(jnp.asarray(rec.acc[0]), jnp.asarray(rec.mag[0])))
    np.testing.assert_allclose(est, rpy, atol=1e-5)
    q = coarse_alignment(jnp.asarray(rec.t), jnp.asarray(rec.acc), jnp.asarray(rec.mag), settle_s=2.8, avg_s=0.2)
    assert max_err_deg(q[None], rec.quat_ref[:1]) < 1e-3
    # without a magnetometer: yaw 0, same roll/pitch
    est6 = np.asarray(align_rpy(jnp.asarray(rec.acc[0])))
    np.testing.assert_allclose(est6[:2], rpy[:2], atol=1e-5)
    assert est6[2] == 0.0


def test_noisy_static_converges_and_learns_bias():
    rng = np.random.default_rng(1)
    rec = static_pose(np.deg2rad((5, -8, 40)), seconds=30.0, fs=100.0)
    bias = np.array([0.01, -0.02, 0.015])
    rec = rec.replace(gyr=rec.gyr + bias + 0.002 * rng.normal(size=rec.gyr.shape),
                      acc=rec.acc + 0.02 * rng.normal(size=rec.acc.shape),
                      mag=rec.mag + 0.3 * rng.normal(size=rec.mag.shape))
    out = run(P, CFG, to_inputs(rec))
    # a 1.4 °/s bias: the rest detector learns it within seconds; the attitude error stays small
    np.testing.assert_allclose(np.asarray(out.bias[-1]), bias, atol=1.5e-3)
    late = max_err_deg(out.q, rec.quat_ref, start=2500)
    assert late < 1.2
    # the first estimate comes from the static alignment window (samples 0 … k, t ≥ align_settle_s):
    # one Kalman update of the prior (0, init_bias_std²) with the window's mean rate, variance σ_g²/T
    b = np.asarray(out.bias, np.float64)
    k = int(np.argmax(np.any(b != 0.0, axis=1)))
    t = rec.t - rec.t[0]
    assert 0.18 <= t[k] <= 0.22 and not np.any(b[:k])  # align_avg_s = 0.2 s at 100 Hz
    win = t[: k + 1] >= float(P.value("align_settle_s"))
    T = t[k] - float(P.value("align_settle_s"))
    p0, r0 = float(P.value("init_bias_std")) ** 2, float(P.value("gyr_noise")) ** 2 / T
    want = p0 / (p0 + r0) * rec.gyr[: k + 1][win].mean(axis=0)
    np.testing.assert_allclose(b[k], want, rtol=1e-4, atol=1e-7)
    assert np.all(np.abs(b[k] - bias) < np.abs(bias))  # closer to the truth than the prior 0


def test_turn_on_gyro_bias_is_learned_in_the_alignment_window():
    """A real excerpt (BROAD trial 2, static start) with a 6 °/s turn-on bias added: the start-up
    window removes most of it at once. With ``init_bias_std`` set to such a unit's bias spread,
    the attitude is as good as without the bias."""
    from acs_jax.io import load_recording
    from conftest import FIXTURES

    rec = load_recording(FIXTURES / "broad_02_excerpt.csv")
    d = np.array([0.6, -0.7, 0.4]) / np.linalg.norm([0.6, -0.7, 0.4])
    biased = rec.replace(gyr=rec.gyr + np.deg2rad(6.0) * d)

    def incl_rms(r, p):
        q = run(p, CFG6, to_inputs(r)).q
        _, _, inc = error_angles(q, jnp.asarray(r.quat_ref, jnp.float32))
        inc = np.asarray(inc, np.float64)
        return float(np.rad2deg(np.sqrt(np.nanmean(inc**2))))

    clean = incl_rms(rec, P)
    assert incl_rms(biased, P) < clean + 3.5  # before the start-up estimate: 13° on this excerpt
    wide = P.replace(init_bias_std=0.05)
    assert incl_rms(biased, wide) < incl_rms(rec, wide) + 0.2


def test_external_acceleration_raises_R():
    """A 5 m/s² horizontal push for 2 s: the gate opens and the tilt error stays small."""
    rec = static_pose((0.0, 0.0, 0.0), seconds=10.0, fs=100.0)
    acc = rec.acc.copy()
    push = (rec.t > 5) & (rec.t < 7)
    acc[push, 0] += 5.0
    rec = rec.replace(acc=acc)
    p_strong = P.replace(acc_gate_gain=1000.0, acc_gate_threshold=0.3, acc_gate_sharpness=30.0, acc_lp_earth_hz=5.0, acc_noise=0.005)
    p_off = P.replace(acc_gate_gain=1e-6, acc_lp_earth_hz=5.0, acc_noise=0.005)
    out_on = run(p_strong, CFG6, to_inputs(rec))
    out_off = run(p_off, CFG6, to_inputs(rec))
    # the gate is the last correction's, of the interval mean: it sees the whole push within two intervals
    seen = (rec.t > 5 + 2 * CFG.correct_every / 100.0) & (rec.t < 7)  # the interval straddling the onset sees part of it
    assert float(np.min(np.asarray(out_on.acc_gate)[seen])) > 0.9
    assert float(np.max(np.asarray(out_on.acc_gate)[rec.t < 4.5])) < 0.1
    e_on = max_err_deg(out_on.q, rec.quat_ref)
    e_off = max_err_deg(out_off.q, rec.quat_ref)
    assert e_on < 0.3 * e_off


def test_magnetic_disturbance_is_rejected():
    rec = static_pose((0.0, 0.0, 0.5), seconds=20.0, fs=100.0)
    mag = rec.mag.copy()
    dist = (rec.t > 8) & (rec.t < 14)
    mag[dist] += np.array([25.0, 0.0, 10.0])  # a nearby magnet: norm and dip change
    rec = rec.replace(mag=mag)
    out_on = run(P, CFG, to_inputs(rec))
    out_off = run(P.replace(mag_gate_gain=1e-6), CFG, to_inputs(rec))
    # within two correction intervals: the one that straddles the onset averages it in part
    seen = (rec.t > 8 + 2 * CFG.correct_every / 100.0) & (rec.t < 14)
    assert float(np.min(np.asarray(out_on.mag_gate)[seen])) > 0.9
    assert max_err_deg(out_on.q, rec.quat_ref) < 0.5 * max_err_deg(out_off.q, rec.quat_ref)


def test_batch_with_padding_equals_single_runs():
    recs = [constant_rate((0.1, 0.2, 0.3), seconds=4.0), constant_rate((0.0, -0.4, 0.1), seconds=6.0, seed=2),
            static_pose((0.2, 0.1, -1.0), seconds=3.0)]
    batch = run_batch(P, CFG, stack_inputs(recs))
    for k, r in enumerate(recs):
        single = np.asarray(run(P, CFG, to_inputs(r)).q)
        np.testing.assert_allclose(np.asarray(batch.q[k, : r.n]), single, atol=2e-6)


def test_chunked_equals_unchunked():
    rec = constant_rate((0.3, -0.1, 0.2), seconds=10.0, fs=100.0)
    full = np.asarray(run(P, CFG, to_inputs(rec)).q)  # one chunk (8192 > 1000 samples)
    np.testing.assert_allclose(np.asarray(run(P, CFG, to_inputs(rec), chunk=256).q), full, atol=1e-6)


def test_outputs_unit_quaternions_and_jit_vmap_over_params():
    rec = constant_rate((1.0, 0.5, -0.5), seconds=5.0)
    x = to_inputs(rec)
    ps = jax.tree.map(lambda a: jnp.stack([a, a + 0.1]), P)
    from acs_jax.filter import scan_filter

    q = jax.jit(jax.vmap(lambda p: scan_filter(p, CFG, x)[1].q))(ps)
    n = np.linalg.norm(np.asarray(q), axis=-1)
    np.testing.assert_allclose(n, 1.0, atol=1e-5)
