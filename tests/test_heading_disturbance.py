"""Issue 15, "no heading collapse": the 9D heading RMSE stays within 2x VQF online's on the
simulated dipole passes (benchmarks/generalisation.py's scenario, at 50 and 300 Hz) and on
BROAD trial 35 (a magnet attached 4 cm from the IMU; still above 2x: xfail, see its reason).

The dipole scenario's magnetometer has ~5 µT of white noise per sample and axis at every
output rate (the sensor model's noise density at its internal rate, no anti-alias stage), so
a heading update that reads one sample per correction sees the same per-sample noise at
300 Hz as at 50 Hz while VQF averages 6x more samples; with the interval mean of the
magnetometer the update sees ``σ²/n`` (seed 0 at 300 Hz: 2.48x VQF online with one
sample, 1.8x with the mean). VQF is a test-only dependency: skipped where absent.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import data_root, needs_data

vqf = pytest.importorskip("vqf", reason="vqf (a test dependency) is not installed")

RATIO_MAX = 2.0  # issue 15


def _heading_ratio(rec):
    from acs_jax.filter import Quaternions, run, to_inputs
    from acs_jax.filter.files import load_filter
    from acs_jax.metrics_align import broad_rmse_np
    from benchmarks.generalisation import ROOT, vqf_online

    p, c = load_filter(ROOT / "configs" / "default.toml")
    c = c.replace(use_mag=True)
    q = np.asarray(run(p, c, to_inputs(rec), reducer=Quaternions()), np.float64)
    ours = broad_rmse_np(q, rec.quat_ref, rec.eval_mask)["heading"]
    theirs = broad_rmse_np(vqf_online(rec, True), rec.quat_ref, rec.eval_mask)["heading"]
    return ours, theirs


def _dipoles(seed: int, rate: float):
    import jax

    from acs_jax.sim.sensors import SensorModel
    from benchmarks.generalisation import SCENARIOS, sim_ideal

    kind = "dipoles_passing"
    model = SensorModel("bmi088")
    ideal = sim_ideal(kind, 60.0, seed)
    key = jax.random.PRNGKey(seed + 17 * SCENARIOS.index(kind))
    unit = model.draw(jax.random.fold_in(key, 1))
    M, b = np.asarray(unit.mag.M, np.float64), np.asarray(unit.mag.b, np.float64)
    rec = model.corrupt(unit, ideal, jax.random.fold_in(key, int(rate)), rate_hz=rate)
    # the magnetometer as after a calibration: what remains is the dipoles' disturbance
    return rec.replace(mag=np.linalg.solve(M, (rec.mag - b).T).T)


@pytest.mark.parametrize("rate", [50.0, 300.0])
def test_dipole_pass_heading_within_twice_vqf(rate):
    ours, theirs = _heading_ratio(_dipoles(0, rate))
    assert ours <= RATIO_MAX * theirs, f"{rate:.0f} Hz: heading {ours:.2f} deg vs VQF online {theirs:.2f} ({ours / theirs:.2f}x)"


def _interval(n, rate, w, noise, seed=0):
    """Propagate ``n`` samples of a constant rotation ``w`` (rad/s) through an earth field
    (plus white noise, µT per axis); the interval's magnetometer mean and the last sample's
    noiseless body-frame field."""
    import equinox as eqx
    import jax.numpy as jnp
    from scipy.spatial.transform import Rotation

    from acs_jax.filter import FilterParams, Inputs, init
    from acs_jax.filter.ops import coefficients
    from acs_jax.filter.propagate import mag_interval_mean, propagate

    p = FilterParams.default()
    pu = p.unwrap()
    s = init(p, q0=jnp.asarray([1.0, 0.0, 0.0, 0.0]))
    s = eqx.tree_at(lambda s_: s_.started, s, jnp.asarray(True))
    dt = 1.0 / rate
    m_e = np.array([0.0, 20.0, -40.0])
    rng = np.random.default_rng(seed)
    for k in range(1, n + 1):
        m_k = Rotation.from_rotvec(np.asarray(w) * dt * k).inv().apply(m_e)
        x = Inputs(gyr=jnp.asarray(w, jnp.float32), acc=jnp.asarray([0.0, 0.0, 9.81], jnp.float32),
                   mag=jnp.asarray(m_k + noise * rng.normal(size=3), jnp.float32), temp=jnp.asarray(25.0, jnp.float32),
                   dt=jnp.asarray(dt, jnp.float32), valid=jnp.asarray(True))
        prop = propagate(pu, s, x, coefficients(pu, x.dt), None)
        s = eqx.tree_at(lambda s_: (s_.since, s_.att.q), s, (prop.since, prop.q_p))
    return np.asarray(mag_interval_mean(prop.since), np.float64), m_k, np.asarray(prop.since.mag_sum, np.float64) / n


def test_interval_mean_of_the_magnetometer_is_seen_at_the_correction_sample():
    """The correction reads the interval mean of the magnetometer in the body frame of its
    own sample: turning at 1 rad/s over 12 samples at 300 Hz, the mean agrees with the
    last sample's field to 0.01 deg (a plain mean lags by about half the interval's turn:
    0.63 deg of the 2.1 deg here), and
    its noise is the per-sample noise over sqrt(n)."""
    def ang(a, b):
        return np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1.0, 1.0)))

    w = np.array([0.6, -0.3, 0.74])  # |w| = 1 rad/s
    mean, last, plain = _interval(12, 300.0, w, 0.0)
    assert ang(mean, last) < 0.01, ang(mean, last)
    assert ang(plain, last) > 0.5  # the compensation is doing something (here 0.63 deg)
    sd = 5.0
    errs = np.array([_interval(12, 300.0, w, sd, seed)[0] - last for seed in range(40)])
    assert 0.75 < errs.std() / (sd / np.sqrt(12.0)) < 1.25, errs.std()


@needs_data("broad/35_disturbed_attached_magnet_4cm.hdf5")
@pytest.mark.xfail(strict=False, reason="issue 15 open: BROAD 35 heading 2.5x VQF online: the soft gates weight a "
                                        "body-fixed magnet's field by orientation, so the partly trusted compass pulls by a "
                                        "biased mean; full rejection drifts more (gyro alone: 7 deg in 58 s), no gating is better")
def test_broad_35_attached_magnet_heading_within_twice_vqf():
    from acs_jax.io.broad import load_broad

    rec = load_broad(data_root() / "broad" / "35_disturbed_attached_magnet_4cm.hdf5")
    ours, theirs = _heading_ratio(rec)
    assert ours <= RATIO_MAX * theirs, f"heading {ours:.2f} deg vs VQF online {theirs:.2f} ({ours / theirs:.2f}x)"
