"""The sensor error model: ideal sensors read the analytic values, and each error term has
the statistical effect it claims (checked against closed forms, not against itself)."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.calibration.model import correct_acc, correct_gyr
from acs_jax.rotation import quat_rotate_inv
from acs_jax.sim.allan import allan_deviation, loglog_slope
from acs_jax.sim.rigs import six_position, static, temperature_sweep
from acs_jax.sim.sensor_spec import ideal_spec, list_sensor_presets, load_sensor_preset
from acs_jax.sim.sensors import (corrupt, corrupt_arrays, draw_unit, errors_from_extras, errors_to_calibration,
                                 errors_to_extras, lowpass, nominal_unit)
from acs_jax.sim.trajectory import GRAVITY, geomagnetic_field

FS = 100.0


def _triad(spec, name, **kw):
    return dataclasses.replace(spec, **{name: dataclasses.replace(getattr(spec, name), **kw)})


@pytest.fixture(scope="module")
def long_static():
    """1310 s level at 100 Hz (2^17 samples): one compiled shape for the noise tests."""
    return static(seconds=(2**17 - 1) / FS, sim_hz=FS, tilt_deg=(10.0, -20.0))


def test_ideal_sensor_reads_gravity_up_and_rotated_field(long_static):
    spec = ideal_spec(FS)
    rec = corrupt(nominal_unit(spec), long_static, jax.random.PRNGKey(0))
    q = jnp.asarray(rec.quat_ref[:5], jnp.float32)
    g_b = np.asarray(quat_rotate_inv(q, jnp.asarray([0.0, 0.0, GRAVITY])))
    np.testing.assert_allclose(rec.acc[:5], g_b, atol=2e-5)
    assert np.allclose(np.linalg.norm(rec.acc, axis=1), GRAVITY, atol=1e-4)
    h = geomagnetic_field(50.0, 53.0, -8.0)
    # the field itself: norm F, dip I below the horizon, declination D east of north
    assert np.isclose(np.linalg.norm(h), 50.0)
    assert np.isclose(np.rad2deg(np.arctan2(-h[2], np.hypot(h[0], h[1]))), 53.0)
    assert np.isclose(np.rad2deg(np.arctan2(h[0], h[1])), -8.0)
    m_b = np.asarray(quat_rotate_inv(q, jnp.asarray(h, jnp.float32)))
    np.testing.assert_allclose(rec.mag[:5], m_b, atol=1e-4)
    np.testing.assert_allclose(rec.gyr, 0.0, atol=1e-7)


def test_white_noise_and_random_walk_allan_slopes(long_static):
    N, K = 0.01, 2e-3  # rad/s/√Hz on x, rad/s/√s on y
    spec = _triad(ideal_spec(FS), "gyr", noise_density=np.array([N, 0.0, 0.0]), bias_rw=np.array([0.0, K, 0.0]))
    rec = corrupt(nominal_unit(spec), long_static, jax.random.PRNGKey(1))
    taus, ad = allan_deviation(rec.gyr[:, 0], FS, np.logspace(-1, 1, 9))
    assert abs(loglog_slope(taus, ad) + 0.5) < 0.05
    np.testing.assert_allclose((ad * np.sqrt(taus))[taus <= 3], N, rtol=0.06)  # σ(τ) = N/√τ
    taus, ad = allan_deviation(rec.gyr[:, 1], FS, np.logspace(0, np.log10(50), 7))
    assert abs(loglog_slope(taus, ad) - 0.5) < 0.12
    np.testing.assert_allclose(ad / np.sqrt(taus / 3.0), K, rtol=0.3)  # σ(τ) = K √(τ/3)


def test_quantisation_step_and_same_seed(long_static):
    lsb = 0.05
    spec = _triad(ideal_spec(FS), "acc", lsb=np.full(3, lsb), noise_density=np.full(3, 0.05))
    unit = nominal_unit(spec)
    rec = corrupt(unit, long_static, jax.random.PRNGKey(2))
    k = rec.acc / lsb
    np.testing.assert_allclose(k, np.round(k), atol=1e-3)
    steps = np.unique(np.round(np.abs(np.diff(rec.acc[:, 0])) / lsb))
    assert steps[0] == 0 and steps[1] == 1  # adjacent codes are one LSB apart
    # dithered by noise, the mean of the quantised reading is unbiased
    true = np.asarray(quat_rotate_inv(jnp.asarray(rec.quat_ref[0], jnp.float32), jnp.asarray([0, 0, GRAVITY])))
    np.testing.assert_allclose(rec.acc.mean(0), true, atol=6e-3)  # 4σ of the mean of 2^17 samples
    again = corrupt(unit, long_static, jax.random.PRNGKey(2))
    other = corrupt(unit, long_static, jax.random.PRNGKey(3))
    np.testing.assert_array_equal(rec.acc, again.acc)
    assert not np.array_equal(rec.acc, other.acc)


def test_saturation_clips_at_range():
    from acs_jax.sim.rigs import rate_table

    ideal = rate_table(sim_hz=FS, axes="z", turns=1.0)
    spec = _triad(ideal_spec(FS), "gyr", range=np.full(3, 1.0))
    rec = corrupt(nominal_unit(spec), ideal, jax.random.PRNGKey(0))
    assert np.max(np.abs(rec.gyr)) == pytest.approx(1.0)
    s = {n: (a, b) for n, a, b in rec.extras["sections"]}
    a, b = s["z_plus"]
    np.testing.assert_allclose(rec.gyr[a:b, 2], 1.0)  # 100 °/s = 1.745 rad/s clipped to 1
    a, b = s["z_minus"]
    np.testing.assert_allclose(rec.gyr[a:b, 2], -1.0)


@pytest.fixture(scope="module")
def sweep():
    return temperature_sweep(seconds=600.0, sim_hz=FS, t_start=5.0, t_end=55.0)


def test_temperature_curve_and_perfect_calibration(sweep):
    base = load_sensor_preset("nesl_ars")
    unit = draw_unit(base, jax.random.PRNGKey(7))
    zero = lambda a: a * 0  # noqa: E731
    # keep the deterministic errors, remove every random / non-invertible term
    unit = eqx.tree_at(lambda e: (e.acc.noise, e.acc.bias_rw, e.acc.lsb, e.acc.adc_noise, e.gyr.noise, e.gyr.bias_rw,
                                  e.gyr.lsb, e.gyr.adc_noise, e.gyr_gsens, e.temp_noise, e.temp_lsb),
                       unit, replace_fn=zero)
    unit = dataclasses.replace(unit, rate_hz=FS)
    rec = corrupt(unit, sweep, jax.random.PRNGKey(0))
    dT = rec.extras["true_temp"] - 25.0
    # gyro at rest: w = (1 + s(ΔT)) b + c(ΔT): fit a quadratic in ΔT per axis
    tb, ts, b = (np.asarray(x) for x in (unit.gyr.temp_bias, unit.gyr.temp_scale, unit.gyr.b))
    A = np.column_stack([np.ones_like(dT), dT, dT**2])
    coef = np.linalg.lstsq(A[200:], rec.gyr[200:], rcond=None)[0]  # skip the low-pass start-up
    np.testing.assert_allclose(coef[1], tb[:, 0] + ts[:, 0] * b, rtol=2e-3, atol=1e-7)
    np.testing.assert_allclose(coef[2], tb[:, 1] + ts[:, 1] * b, rtol=2e-2, atol=1e-8)
    # the perfect calibration undoes everything deterministic (temperature via the thermometer)
    cal = errors_to_calibration(unit)
    a = np.asarray(correct_acc(cal, jnp.asarray(rec.acc, jnp.float32), jnp.asarray(rec.temp, jnp.float32)))
    w = np.asarray(correct_gyr(cal, jnp.asarray(rec.gyr, jnp.float32), jnp.asarray(rec.temp, jnp.float32)))
    np.testing.assert_allclose(a[200:], np.tile([0, 0, GRAVITY], (rec.n - 200, 1)), atol=2e-4)
    np.testing.assert_allclose(w[200:], 0.0, atol=2e-6)
    # the true parameters survive the round trip through extras
    back = errors_from_extras(errors_to_extras(unit))
    np.testing.assert_array_equal(np.asarray(back.acc.M), np.asarray(unit.acc.M))


def test_misalignment_recovered_by_least_squares_from_six_positions():
    spec = ideal_spec(FS)
    spec = _triad(spec, "acc", scale_std=np.full(3, 0.03), misalign_std=0.02, bias_std=np.full(3, 0.2),
                  noise_density=np.full(3, 1e-3))
    unit = draw_unit(spec, jax.random.PRNGKey(11))
    rec = corrupt(unit, six_position(sim_hz=FS, hold_s=10.0), jax.random.PRNGKey(1))
    rows, ys = [], []
    for (name, a, b), info in zip(rec.extras["sections"], rec.extras["section_info"]):
        rows.append(np.concatenate([GRAVITY * np.asarray(info["up_body"]), [1.0]]))
        ys.append(rec.acc[a + 50:b].mean(0))
    X = np.linalg.lstsq(np.asarray(rows), np.asarray(ys), rcond=None)[0]  # f = M a + b
    np.testing.assert_allclose(X[:3].T, np.asarray(unit.acc.M), atol=1e-4)
    np.testing.assert_allclose(X[3], np.asarray(unit.acc.b), atol=2e-4)
    assert np.abs(np.asarray(unit.acc.M) - np.eye(3)).max() > 0.01  # there was something to find


def test_population_spread_matches_spec():
    spec = load_sensor_preset("nesl_ars")
    pop = jax.vmap(lambda k: draw_unit(spec, k))(jax.random.split(jax.random.PRNGKey(0), 4000))
    np.testing.assert_allclose(np.std(np.asarray(pop.acc.b), 0), spec.acc.bias_std, rtol=0.06)
    np.testing.assert_allclose(np.std(np.asarray(pop.gyr.M)[:, [0, 1, 2], [0, 1, 2]], 0), spec.gyr.scale_std, rtol=0.06)
    np.testing.assert_allclose(np.std(np.asarray(pop.gyr.M)[:, 0, 1]), spec.gyr.misalign_std, rtol=0.06)
    assert np.std(np.asarray(pop.temp_offset)) == pytest.approx(spec.temp.offset_std, rel=0.06)


def test_lowpass_minus_3db_at_cutoff_and_gradients():
    fc, fs = 2.0, 400.0
    t = np.arange(8000) / fs
    x = jnp.asarray(np.sin(2 * np.pi * fc * t)[:, None], jnp.float32)
    y = np.asarray(lowpass(x, jnp.asarray([fc]), 1.0 / fs))[4000:, 0]
    assert np.max(np.abs(y)) == pytest.approx(1 / np.sqrt(2), rel=0.02)
    # differentiable: d mean(f_z)/d b_z = 1 and d mean(f_z)/d M_zz = g at rest (analytic)
    unit = nominal_unit(ideal_spec(FS))
    n = 256
    acc = jnp.tile(jnp.asarray([0.0, 0.0, GRAVITY]), (n, 1))
    z3 = jnp.zeros((n, 3))

    def f(e):
        return jnp.mean(corrupt_arrays(e, z3, acc, z3, jnp.full(n, 25.0), 0.01, jax.random.PRNGKey(0),
                                       jnp.arange(n))[1][:, 2])

    g = jax.grad(f)(unit)
    assert float(g.acc.b[2]) == pytest.approx(1.0, rel=1e-5)
    assert float(g.acc.M[2, 2]) == pytest.approx(GRAVITY, rel=1e-5)


def test_every_preset_loads_and_draws():
    names = list_sensor_presets()
    assert {"nesl_ars", "bmi088"} <= set(names)
    for nm in names:
        spec = load_sensor_preset(nm)
        e = draw_unit(spec, jax.random.PRNGKey(0))
        assert np.all(np.isfinite(np.asarray(e.gyr.M))) and spec.rate_hz > 0
    nesl = load_sensor_preset("nesl_ars")
    assert nesl.rate_hz == 50.0
    assert nesl.acc.lsb[0] == pytest.approx(0.018 * GRAVITY, rel=1e-3)  # 18 mg/digit
    assert np.rad2deg(nesl.gyr.range) == pytest.approx([300, 300, 100], rel=1e-3)


@pytest.mark.parametrize("rate", [50.0, 100.0, 300.0])
def test_bmm150_noise_is_the_datasheet_per_sample_rms_at_any_rate(rate):
    """The BMM150 datasheet gives its noise as 0.6 µT rms per reading (regular preset): the
    chip averages its repetitions inside each conversion. The simulated unit at rest must read
    that at every output rate (a density without a low-pass gave 0.2·√600 = 4.9 µT per sample,
    growing with the simulator's internal rate)."""
    from acs_jax.sim.disturbances import disturbance_recordings

    (rec, _), = disturbance_recordings((0,), (rate,), 8.0, ("field_step",))
    rest = rec.mag[: int(2.5 * rate)]  # the scenarios rest for their first 3 s
    rms = float(np.sqrt(np.mean(np.var(rest, axis=0))))
    assert 0.5 < rms < 0.72, f"{rate:.0f} Hz: {rms:.2f} µT rms per sample, datasheet 0.6 µT"


def _sine_turn(seconds=5.0, sim_hz=600.0, w0=3.0, f=1.3):
    """A rotation about the body z axis with rate ω(t) = w0 sin(2π f t) (rad/s), at ``sim_hz``:
    the angle is w0 (1 − cos 2π f t)/(2π f) in closed form."""
    from acs_jax.sim.ideal import IdealMotion

    t = np.arange(int(seconds * sim_hz) + 1) / sim_hz
    th = w0 * (1 - np.cos(2 * np.pi * f * t)) / (2 * np.pi * f)
    q = np.column_stack([np.cos(th / 2), 0 * t, 0 * t, np.sin(th / 2)])
    gyr = np.column_stack([0 * t, 0 * t, w0 * np.sin(2 * np.pi * f * t)])
    acc = np.tile([0.0, 0.0, GRAVITY], (len(t), 1))
    h = geomagnetic_field(50.0, 53.0, 0.0)
    mag = np.column_stack([np.cos(th) * h[0] + np.sin(th) * h[1], -np.sin(th) * h[0] + np.cos(th) * h[1], np.full(len(t), h[2])])
    return IdealMotion(t=t, quat=q, gyr=gyr, acc=acc, mag=mag, temp=np.full(len(t), 25.0), name="sine_turn", extras={}), (w0, f)


@pytest.mark.parametrize("rate", [107.0, 90.0, 125.0, 40.0])
def test_output_rate_that_does_not_divide_the_simulation_rate_samples_on_a_steady_clock(rate):
    """At 107 Hz from a 600 Hz simulation, the samples are at exactly k/107 s and read the
    analytic rate and attitude there (the nearest simulation sample was 5 or 6 steps apart:
    a median rate of 100 or 120 Hz, and readings up to half a step off)."""
    ideal, (w0, f) = _sine_turn()
    rec = corrupt(nominal_unit(ideal_spec(rate)), ideal, jax.random.PRNGKey(0), rate_hz=rate)
    k = np.arange(rec.n)
    np.testing.assert_allclose(rec.t, k / rate, rtol=0, atol=1e-12)
    assert abs(rec.sample_rate - rate) < 1e-6 * rate
    # gyro: linear between 600 Hz samples of a 1.3 Hz sine, error ≤ w0 (2π f)² (1/600)²/8 ≈ 7e-5 rad/s
    # (the nearest sample: up to w0 2π f / 1200 ≈ 0.02 rad/s)
    np.testing.assert_allclose(rec.gyr[:, 2], w0 * np.sin(2 * np.pi * f * rec.t), atol=1e-4)
    th = w0 * (1 - np.cos(2 * np.pi * f * rec.t)) / (2 * np.pi * f)
    ang = 2 * np.arctan2(rec.quat_ref[:, 3], rec.quat_ref[:, 0])
    np.testing.assert_allclose(ang, th, atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(rec.quat_ref, axis=1), 1.0, atol=1e-12)
    psi = np.arctan2(rec.mag[:, 0], rec.mag[:, 1])  # the field turns by −θ in the body frame
    np.testing.assert_allclose(np.angle(np.exp(1j * (psi - th))), 0.0, atol=1e-4)


def test_output_rate_that_divides_the_simulation_rate_takes_the_simulation_samples():
    """At 100 Hz from 600 Hz every sixth simulation sample is read, exactly."""
    ideal, _ = _sine_turn()
    rec = corrupt(nominal_unit(ideal_spec(100.0)), ideal, jax.random.PRNGKey(0), rate_hz=100.0)
    np.testing.assert_array_equal(rec.t, ideal.t[::6])
    np.testing.assert_array_equal(rec.quat_ref, ideal.quat[::6])
    np.testing.assert_allclose(rec.gyr, ideal.gyr[::6], atol=1e-6)


def test_a_rounded_simulation_clock_that_divides_the_rate_keeps_its_samples():
    """The hexapod's clock accumulates float32 steps (0.0100000007 s), so k/50 s drifts off its
    samples by up to a few hundredths of a step over a walk; 50 Hz from it is still every second
    simulation sample (a steady clock in the simulation's own time), taken exactly."""
    import dataclasses as dc

    ideal, _ = _sine_turn(seconds=20.0, sim_hz=100.0)
    t32 = np.concatenate([[0.0], np.cumsum(np.full(len(ideal.t) - 1, np.float32(0.01), np.float32))]).astype(np.float64)
    assert np.abs(t32 - ideal.t).max() > 1e-4  # the drift is real
    ideal = dc.replace(ideal, t=t32)
    rec = corrupt(nominal_unit(ideal_spec(50.0)), ideal, jax.random.PRNGKey(0), rate_hz=50.0)
    np.testing.assert_array_equal(rec.t, t32[::2])
    np.testing.assert_array_equal(rec.quat_ref, ideal.quat[::2])
