"""The C mirrors the JAX filter's clipped-sensor handling (issue 16, D9), its magnetic
disturbance gates and new-field time-out (issue 15 item 2) and its schedule set in Hz
(issue 15 item 1): C == JAX within 0.01° on real and synthetic recordings, clipped codes
equal sample for sample, the C-derived correction interval equal to FilterConfig.for_rate.
"""

from __future__ import annotations

import numpy as np
import pytest

from acs_jax.export.host import host_filter, state_fields
from acs_jax.filter import FilterParams
from acs_jax.filter.config import FilterConfig
from tests.conftest import data_root, needs_data
from tests.firmware_helpers import TOL_DEG, angle_deg, load_vector

P = FilterParams.default()
GYR_RANGE, ACC_RANGE = 0.3, 12.0  # rad/s, m/s²: the brief's clipping case


def _inputs(v, valid=None):
    import jax.numpy as jnp

    from acs_jax.filter import Inputs

    n = len(v["dt"])
    return Inputs(gyr=jnp.asarray(v["gyr"], jnp.float32), acc=jnp.asarray(v["acc"], jnp.float32),
                  mag=jnp.asarray(v["mag"], jnp.float32), temp=jnp.asarray(v["temp"], jnp.float32),
                  dt=jnp.asarray(v["dt"], jnp.float32),
                  valid=jnp.ones(n, bool) if valid is None else jnp.asarray(valid, bool))


def _jax(cfg, v, return_state=False, params=P):
    """JAX outputs (and the final state's flat fields) of ``filter.run``."""
    from acs_jax.filter.run import run
    from acs_jax.filter.state import flat_fields

    if return_state:
        s, out = run(params, cfg, _inputs(v), return_state=True)
        return out, {k: np.asarray(x) for k, x in flat_fields(s).items()}
    return run(params, cfg, _inputs(v))


def _clipped(v, gyr_range=GYR_RANGE, acc_range=ACC_RANGE, mag_range=None):
    """The recording as a sensor with these ranges records it (readings held at the range)."""
    out = dict(v)
    out["gyr"] = np.clip(v["gyr"], -gyr_range, gyr_range).astype(np.float32)
    out["acc"] = np.clip(v["acc"], -acc_range, acc_range).astype(np.float32)
    if mag_range is not None:
        out["mag"] = np.clip(v["mag"], -mag_range, mag_range).astype(np.float32)
    return out


def _check_clipping(v, cfg, min_counts):
    f = host_filter(P, config=cfg)
    qc, _, cc = f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"], return_clipped=True)
    out = _jax(cfg, v)
    cj = np.asarray(out.clipped)
    assert np.array_equal(cc.astype(np.int64), cj.astype(np.int64)), np.flatnonzero(cc != cj)[:10]
    for bit, n in min_counts.items():  # the case exercises every flag it claims to
        assert int(((cc.astype(int) & bit) > 0).sum()) >= n, (bit, int(((cc.astype(int) & bit) > 0).sum()))
    err = angle_deg(qc, np.asarray(out.q))
    assert err.max() <= TOL_DEG, f"max {err.max():.2e} deg"
    assert f.clipped == int(cc[-1])
    # the ranges change the estimate (else this test could not tell whether the C acts on them)
    q_plain = np.asarray(_jax(FilterConfig(correct_every=cfg.correct_every, use_mag=cfg.use_mag), v).q)
    assert angle_deg(q_plain, np.asarray(out.q)).max() > 20 * TOL_DEG
    return cc


@pytest.mark.parametrize("use_mag", [True, False])
def test_clipped_sensors_fixture(use_mag):
    """x-io Fusion excerpt (real, 100 Hz, up to 6 rad/s): gyro clipped at 0.3 rad/s, the
    accelerometer at 12 m/s², the magnetometer at the 97th percentile of its |axis|."""
    v = load_vector("fusion_sensor_data")
    mag_range = float(np.quantile(np.abs(v["mag"]), 0.97))
    v = _clipped(v, mag_range=mag_range)
    cfg = FilterConfig(use_mag=use_mag, gyr_range=GYR_RANGE, acc_range=ACC_RANGE, mag_range=mag_range)
    _check_clipping(v, cfg, {1: 200, 2: 1, 4: 50})


def test_no_range_costs_nothing_and_reports_zero():
    """Without ranges the clipped code is 0 and the result is the unranged filter's, bit for bit."""
    v = _clipped(load_vector("fusion_sensor_data"))
    f0 = host_filter(P, config=FilterConfig())
    q0, _, c0 = f0.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"], return_clipped=True)
    assert not c0.any()
    f1 = host_filter(P, config=FilterConfig(mag_range=1e9))  # a range no reading reaches
    q1, _, c1 = f1.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"], return_clipped=True)
    assert not c1.any() and np.array_equal(q0, q1)


def test_missing_sample_reports_zero():
    v = _clipped(load_vector("fusion_sensor_data"))
    v = {k: np.array(x) for k, x in v.items() if k in ("gyr", "acc", "mag", "temp", "dt")}
    k = int(np.flatnonzero((np.abs(v["gyr"]) >= 0.999 * GYR_RANGE).any(1))[0])
    v["acc"][k, 0] = np.nan  # a clipped gyro in a missing sample: no flag, no variance added
    cfg = FilterConfig(gyr_range=GYR_RANGE, acc_range=ACC_RANGE)
    f = host_filter(P, config=cfg)
    qc, _, cc = f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"], return_clipped=True)
    valid = ~np.isnan(v["acc"]).any(1)
    from acs_jax.filter.run import run

    out = run(P, cfg, _inputs(v, valid))
    assert cc[k] == 0 and np.array_equal(cc, np.asarray(out.clipped).astype(np.uint8))
    assert angle_deg(qc, np.asarray(out.q)).max() <= TOL_DEG


@needs_data("broad")
def test_clipped_sensors_whole_broad_trial():
    """BROAD trial 02 (53 240 samples at 286 Hz) as a ±0.3 rad/s gyro and a ±12 m/s²
    accelerometer would record it."""
    from acs_jax.filter.inputs import to_inputs
    from acs_jax.io.broad import load_broad

    path = data_root() / "broad" / "02_undisturbed_slow_rotation_B.hdf5"
    if not path.exists():
        pytest.skip(f"{path} missing")
    inp = to_inputs(load_broad(path))
    v = {k: np.asarray(getattr(inp, k), np.float32) for k in ("gyr", "acc", "mag", "temp", "dt")}
    v = _clipped(v)
    _check_clipping(v, FilterConfig(gyr_range=GYR_RANGE, acc_range=ACC_RANGE), {1: 10000, 2: 10})


# ------------------------------------------------------------------ magnetic disturbance
def _disturbed(n_s=50.0, fs=50.0, seed=7):
    """A simulated 9-axis recording whose field direction turns by 40° about the vertical
    from 15 s to 25 s and back (norm and dip unchanged), then, from 40 s on, changes for
    good (norm ×1.3, dip 60° → 45°, turned by 25°).

    (Longer gated stretches are not a C == JAX test: while the heading update is gated the
    float32 roundings accumulate, and the JAX's own float32 and float64 runs part by
    ~0.05° over 70 s of it; the C stays within that spread.)"""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    n = int(n_s * fs)
    dt = np.full(n, 1.0 / fs)
    t = np.arange(n) / fs
    w = np.stack([0.3 * np.sin(0.5 * t), 0.2 * np.sin(0.9 * t + 1.0), 0.4 * np.cos(0.3 * t)], 1)
    w[: int(2 * fs)] = 0.0
    rots = [Rotation.identity()]
    for k in range(1, n):
        rots.append(rots[-1] * Rotation.from_rotvec(w[k] * dt[k]))
    R = Rotation.concatenate(rots)

    def field(norm, dip_deg, yaw_deg):
        d, y = np.radians(dip_deg), np.radians(yaw_deg)
        return norm * np.array([np.sin(y) * np.cos(d), np.cos(y) * np.cos(d), -np.sin(d)])

    m_e = np.tile(field(50.0, 60.0, 0.0), (n, 1))
    m_e[(t >= 15) & (t < 25)] = field(50.0, 60.0, 40.0)
    m_e[t >= 40] = field(65.0, 45.0, 25.0)
    acc = R.inv().apply([0.0, 0.0, 9.81]) + rng.normal(0, 0.05, (n, 3))
    mag = R.inv().apply(m_e) + rng.normal(0, 0.3, (n, 3))
    gyr = w + 0.002 + rng.normal(0, 0.003, (n, 3))
    return t, {k: np.asarray(x, np.float32) for k, x in
               dict(gyr=gyr, acc=acc, mag=mag, temp=np.full(n, 25.0), dt=dt).items()}


# mag_new_time below the timer's reach (see the report: with the soft gates' tails the timer
# stays below ~dt·0.81/0.19), so that the acceptance path runs too
@pytest.mark.parametrize("correct_every,new_time", [(1, None), (12, None), (1, 0.05), (12, 0.3)])
def test_magnetic_disturbance_c_matches_jax(correct_every, new_time):
    t, v = _disturbed()
    cfg = FilterConfig(correct_every=correct_every)
    p = P if new_time is None else FilterParams.from_values({**P.values(), "mag_new_time": new_time})
    f = host_filter(p, config=cfg)
    qc, _ = f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"])
    out, sj = _jax(cfg, v, return_state=True, params=p)
    err = angle_deg(qc, np.asarray(out.q))
    assert err.max() <= TOL_DEG, f"max {err.max():.2e} deg at t = {t[int(err.argmax())]:.2f} s"
    # the new logic is exercised: the heading innovation gate while the field is turned
    mg = np.asarray(out.mag_gate)
    assert mg[(t > 15) & (t < 16)].max() > 0.5
    if new_time is None:  # the turned field stays rejected for its 10 s, the old one is not
        assert mg[(t > 16) & (t < 25)].min() > 0.5 and mg[(t > 32) & (t < 40)].max() < 0.5
    c = state_fields(f)
    if new_time is not None:  # the permanent change accepted: the reference norm moved towards 65 µT
        assert float(sj["mag_norm_ref"]) > 55.0
    for k in ("mag_norm_ref", "mag_dip_ref", "mag_cand_norm", "mag_cand_dip", "p_yaw", "acc_gate", "mag_gate"):
        np.testing.assert_allclose(c[k], sj[k], rtol=1e-3, atol=1e-5, err_msg=k)
    np.testing.assert_allclose(c["mag_new_t"], sj["mag_new_t"], rtol=1e-2, atol=1e-4)


def test_magnetic_disturbance_from_q0_candidate_init():
    """Started from a given attitude (no alignment): references and candidate both start
    unset (0) and take the first reading, as the JAX does."""
    t, v = _disturbed()
    cfg = FilterConfig(correct_every=4)
    q0 = np.array([1.0, 0.0, 0.0, 0.0], np.float32)
    f = host_filter(P, config=cfg, q0=q0)
    qc, _ = f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"])
    from acs_jax.filter.run import run

    out = run(P, cfg, _inputs(v), q0=q0)
    assert angle_deg(qc, np.asarray(out.q)).max() <= TOL_DEG


# ------------------------------------------------------------------ schedule set in Hz
def test_c_derives_correct_every_as_for_rate():
    """Every whole rate 20..1000 Hz (and the half-integer ones, for ties) with several
    correction rates: the N the C derives at init is FilterConfig.for_rate's (float32
    values on both sides: what the C is given)."""
    import ctypes

    from acs_jax.export.host import StateStruct

    f = host_filter(P, config=FilterConfig())
    rates = np.concatenate([np.arange(20, 1001), np.arange(20, 1001) + 0.5]).astype(np.float32)
    hzs = np.asarray([1.0, 8.0, 10.0, 12.5, 25.0, 33.3, 40.0, 50.0, 100.0 / 7.0, 286.0, 2000.0], np.float32)
    bad = []
    f.settings.correct_every = 0
    for hz in hzs:
        cfg = FilterConfig(correct_every=None, correction_hz=float(hz))
        f.settings.correction_hz = float(hz)
        for r in rates:
            f.settings.sample_rate_hz = float(r)
            f.lib.acs_init(f._state, ctypes.byref(f.settings))
            n_c = int(StateStruct.from_buffer_copy(f._state.raw).correct_every)
            n_py = cfg.for_rate(float(r)).correct_every
            if n_c != n_py:
                bad.append((float(r), float(hz), n_c, n_py))
    assert not bad, bad[:10]
    ties = [(100.0, 8.0, 12), (300.0, 40.0, 8), (50.0, 20.0, 2), (70.0, 20.0, 4)]  # 12.5, 7.5, 2.5, 3.5
    for r, hz, n in ties:
        assert FilterConfig(correct_every=None, correction_hz=hz).for_rate(r).correct_every == n
    # correct_every given wins; no rate: 1
    f.settings.correct_every = 7
    f.lib.acs_init(f._state, ctypes.byref(f.settings))
    assert StateStruct.from_buffer_copy(f._state.raw).correct_every == 7
    f.settings.correct_every, f.settings.sample_rate_hz = 0, 0.0
    f.lib.acs_init(f._state, ctypes.byref(f.settings))
    assert StateStruct.from_buffer_copy(f._state.raw).correct_every == 1


def test_schedule_in_hz_c_matches_jax():
    from tests.firmware_helpers import simulate

    v = simulate(2000, fs=100.0, seed=9, jitter=0.05)
    cfg = FilterConfig(correct_every=None, correction_hz=30.0)  # 100 / 30 = 3.33: N = 3
    rate = 1.0 / float(np.median(v["dt"].astype(np.float64)))
    f = host_filter(P, config=cfg, rate_hz=rate)
    assert f.correct_every == cfg.for_rate(rate).correct_every == 3
    qc, _ = f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"])
    err = angle_deg(qc, np.asarray(_jax(cfg, v).q))
    assert err.max() <= TOL_DEG
    with pytest.raises(ValueError, match="rate_hz"):
        host_filter(P, config=cfg)
