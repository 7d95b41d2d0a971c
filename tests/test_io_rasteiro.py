"""Rasteiro ABB-robot loader: units, axes, reference convention and lag, glitch rows, hard iron.

Real-data tests skip when ``$ACS_JAX_DATA/rasteiro`` is absent; the sphere fit and the lag
estimator are also checked on synthetic data with known answers.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import data_root, needs_data

from acs_jax.io.rasteiro import estimate_ref_lag, fit_mag_sphere, load_rasteiro, rasteiro_files
from acs_jax.recording import RecordingError

D = "rasteiro/DataSets/"
SLOW = D + "eV50p/Sequencia1/"
GLITCH = D + "V_500/Sequencia3/MPU6500RM3100.mat"  # one glitch row (MATLABtime reset, NaN) at raw row 368


def _qmul(p, q):
    from acs_jax.io.quat_np import qmul

    return qmul(p, q)


def _conj(q):
    return np.asarray(q) * np.array([1.0, -1.0, -1.0, -1.0])


def _angle_deg(q):
    return float(np.degrees(2 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0]))))


def _gyro_vs_ref(rec, T=1.0, conj_ref=False):
    """Median over 1 s windows (reference turning > 5°) of |gyro-integrated rotation vs. the
    reference's relative rotation| / the reference's rotation angle."""
    t, q = rec.t, (_conj(rec.quat_ref) if conj_ref else rec.quat_ref)
    out = []
    for k0 in np.searchsorted(t, np.arange(1.0, t[-1] - T - 1.0, 0.5)):
        k1 = int(np.searchsorted(t, t[k0] + T))
        if not (np.all(np.isfinite(q[k0])) and np.all(np.isfinite(q[k1]))):
            continue
        p = np.array([1.0, 0, 0, 0])
        for k in range(k0 + 1, k1 + 1):
            r = rec.gyr[k] * (t[k] - t[k - 1])
            a = np.linalg.norm(r)
            p = _qmul(p, np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * r / max(a, 1e-12)]))
        dref = _qmul(_conj(q[k0]), q[k1])
        if _angle_deg(dref) < 5:
            continue
        out.append(_angle_deg(_qmul(_conj(p), dref)) / _angle_deg(dref))
    assert len(out) > 20
    return float(np.median(out))


@needs_data(SLOW + "LSM9DS0.mat", SLOW + "MPU6050RM3100.mat", SLOW + "MPU6500RM3100.mat")
@pytest.mark.parametrize("unit", ["LSM9DS0", "MPU6050RM3100", "MPU6500RM3100"])
def test_units_axes_reference(unit):
    rec = load_rasteiro(data_root() / SLOW / f"{unit}.mat")
    for a in (rec.t, rec.gyr, rec.acc, rec.mag):
        assert np.all(np.isfinite(a))
    assert np.all(np.diff(rec.t) > 0) and rec.t[0] == 0.0
    # gravity: ≈ 9.8 m/s² at rest, along +z of the tool frame at the start (the robot's home pose)
    rest = np.linalg.norm(rec.gyr, axis=1) < 0.02
    assert rest.sum() > 200
    assert 9.6 < np.median(np.linalg.norm(rec.acc[rest], axis=1)) < 10.0
    assert rec.acc[:20, 2].mean() > 9.5
    # the reference (body→earth after conjugating the file's earth→tool) agrees with the gyro:
    # rotation over 1 s windows within ~8 % (README: residual 18-21 % for its own measure), while
    # the file's quaternion taken as body→earth is off by more than the rotation itself
    assert _gyro_vs_ref(rec) < 0.12
    assert _gyro_vs_ref(rec, conj_ref=True) > 1.0
    # the reference lag: ≈ −0.1 s (README: gyro(t) matches ref(t − 100 ms)), well correlated
    assert -0.13 < rec.extras["ref_lag_s"] < -0.06
    assert rec.extras["ref_lag_corr"] > 0.9
    # gyro scale against the reference (LSM9DS0's 1.12 rad/s per unit included)
    assert 0.9 < rec.extras["gyro_scale_fit"] < 1.1
    # the first, all-zero sample is gone; the reference covers nearly everything from where it
    # starts (the rows before it: the backlog the link delivers first, sampled before the log began)
    assert rec.extras["rows_dropped"] == 1
    first = np.argmax(rec.eval_mask)
    assert rec.eval_mask[first:].mean() > 0.95 and rec.t[first] < 2.0
    assert load_rasteiro(data_root() / SLOW / f"{unit}.mat", time_base="stamps").eval_mask.mean() > 0.95
    assert np.all(np.isfinite(rec.quat_ref[rec.eval_mask]))


@needs_data(GLITCH)
def test_glitch_row_and_lag_helps():
    path = data_root() / GLITCH
    rec = load_rasteiro(path)
    import scipy.io

    raw_n = scipy.io.loadmat(path, variable_names=["MATLABtime"])["MATLABtime"].size
    assert rec.n == raw_n - 2  # the zero first sample and the glitch row
    assert rec.extras["rows_dropped"] == 2
    assert np.all(np.diff(rec.t) > 0) and np.all(np.diff(rec.t) < 0.5)  # no ±1 s jumps left
    for a in (rec.gyr, rec.acc, rec.mag):
        assert np.all(np.isfinite(a))
    # shifting the reference by the estimated lag improves the gyro match (README: 130 ms on V_500 S3)
    no_lag = load_rasteiro(path, lag=0.0)
    assert _gyro_vs_ref(rec) < 0.85 * _gyro_vs_ref(no_lag)
    # on the receive times the lag takes the mean delivery delay too; on the steady sample
    # clock (the default) it is the link's own lag, as on the files without bursts
    stamps = load_rasteiro(path, time_base="stamps")
    assert -0.16 < stamps.extras["ref_lag_s"] < -0.11
    assert -0.10 < rec.extras["ref_lag_s"] < -0.06


@needs_data(SLOW + "MPU6050RM3100.mat", D + "eV50p/Sequencia2/MPU6050RM3100.mat")
def test_hard_iron_calibration():
    rec = load_rasteiro(data_root() / SLOW / "MPU6050RM3100.mat")
    raw = rec.extras["mag_raw"]
    b = np.asarray(rec.extras["mag_hard_iron_uT"])
    assert 85 < np.linalg.norm(b) < 105  # README: 90-98 µT, mostly z
    assert abs(b[2]) > 0.9 * np.linalg.norm(b)
    cv = lambda m: np.std(np.linalg.norm(m, axis=1)) / np.mean(np.linalg.norm(m, axis=1))  # noqa: E731
    assert cv(rec.mag) < 0.5 * cv(raw)
    np.testing.assert_allclose(rec.mag, raw - b)
    # a file of linear moves (one 90° turn) takes its fit from the unit's Sequencia1 file
    lin = load_rasteiro(data_root() / D / "eV50p/Sequencia2/MPU6050RM3100.mat")
    assert lin.extras["mag_calibration"] == "eV50p/Sequencia1/MPU6050RM3100.mat"
    np.testing.assert_allclose(lin.extras["mag_hard_iron_uT"], b)
    none = load_rasteiro(data_root() / SLOW / "MPU6050RM3100.mat", mag_calibration="none")
    np.testing.assert_allclose(none.mag, raw)


@needs_data(SLOW + "LSM9DS0.mat", SLOW + "SENTRAL.mat")
def test_registry_detects_and_refuses_orientation_units():
    from acs_jax.io.registry import load_recording

    rec = load_recording(data_root() / SLOW / "LSM9DS0.mat")
    assert rec.extras["unit"] == "LSM9DS0" and rec.has_ref and rec.has_mag
    with pytest.raises(RecordingError, match="on-board orientation"):
        load_recording(data_root() / SLOW / "SENTRAL.mat")


@needs_data("rasteiro/DataSets")
def test_every_raw_file_loads_clean():
    files = rasteiro_files(data_root() / "rasteiro")
    assert len(files) == 58
    lags, runs = [], {}
    for f in files:
        rec = load_rasteiro(f)
        assert np.all(np.isfinite(rec.gyr)) and np.all(np.isfinite(rec.mag))
        assert np.all(np.diff(rec.t) > 0)
        # rows sampled before the reference starts (a backlog of up to 1.5 s that the link
        # delivers at the start, now at their sample times) have no reference: masked
        assert rec.eval_mask.mean() > 0.6
        first = np.argmax(rec.eval_mask)
        assert rec.eval_mask[first:].mean() > 0.9 and rec.t[first] < 2.0
        lags.append(rec.extras["ref_lag_s"])
        runs.setdefault(f.parent, []).append(rec.extras["ref_lag_s"])
        # the steady clock's period is a property of the unit, not of the file (the receive
        # times' mean step ranges over 6.4-11.2 ms): within 0.5 % of the unit's (10.02 ms
        # LSM9DS0, 11.56 ms RM3100 units), also on the LSM9DS0 files that lose 7-8 % of
        # their samples (the median of the blocks' slopes alone was up to 7 % long there)
        lo, hi = (0.00997, 0.01008) if f.stem == "LSM9DS0" else (0.01148, 0.01162)
        assert lo < rec.extras["time_base"]["period_s"] < hi, f
    # the reference lag is the link's own (-0.06 ... -0.105 s), and the units of one run agree
    # on it within 25 ms (with the blocks' median alone: 33 ms, and lags to -0.049 s)
    assert -0.11 < min(lags) and max(lags) < -0.055
    assert max(max(v) - min(v) for v in runs.values()) < 0.025


def test_sphere_fit_recovers_offset():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    b0 = np.array([-8.0, 6.0, -95.0])
    m = b0 + 42.0 * d + rng.normal(0, 0.2, (500, 3))
    b, r, rms = fit_mag_sphere(m)
    np.testing.assert_allclose(b, b0, atol=0.1)
    assert r == pytest.approx(42.0, abs=0.1) and rms < 0.4


def test_lag_estimate_recovers_a_known_shift():
    """A smooth rotation seen by the gyro; the 'reference' is the same attitude delayed by
    80 ms and sampled at 15 Hz: the estimate finds L = +0.08 (gyro(t) ↔ ref(t + L))."""
    fs, T = 100.0, 30.0
    t = np.arange(0, T, 1 / fs)
    w = np.column_stack([np.sin(0.7 * t) * 0.8, np.cos(1.3 * t) * 0.5, np.sin(0.31 * t + 1) * 1.1])
    w *= (np.sin(0.2 * t) > -0.3)[:, None]  # starts and stops
    q = np.empty((len(t), 4))
    q[0] = [1, 0, 0, 0]
    for k in range(1, len(t)):
        r = w[k - 1] / fs
        a = np.linalg.norm(r)
        q[k] = _qmul(q[k - 1], np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * r / max(a, 1e-12)]))
    t_ref = np.arange(0.0, T, 1 / 15)
    idx = np.clip(np.searchsorted(t, t_ref - 0.08), 0, len(t) - 1)  # delayed reference
    L, r = estimate_ref_lag(t, w, t_ref, q[idx])
    assert L == pytest.approx(0.08, abs=0.015) and r > 0.9
