"""decimate: block means and the reference at the block centre, exact on a constant-rate rotation."""

import numpy as np
import pytest

from acs_jax.recording import Recording
from acs_jax.sim.decimate import decimate


def _qmul(p, q):
    from acs_jax.io.quat_np import qmul

    return qmul(p, q)


def _constant_rate(n=2861, fs=286.0, w=(0.7, -1.1, 2.3)):
    """Body→earth q(t) = exp(t ω / 2) for a constant body rate ω (fixed axis): the analytic truth."""
    w = np.asarray(w, float)
    t = np.arange(n) / fs
    ang = np.linalg.norm(w) * t
    ax = w / np.linalg.norm(w)
    q = np.column_stack([np.cos(ang / 2), np.sin(ang / 2)[:, None] * ax])
    R = np.stack([_rot(qq) for qq in q])
    acc = np.einsum("nji,j->ni", R, [0, 0, 9.81])
    mag = np.einsum("nji,j->ni", R, [0, 20, -40])
    rec = Recording(t=t, gyr=np.tile(w, (n, 1)), acc=acc, mag=mag, quat_ref=q, eval_mask=np.ones(n, bool),
                    extras={"sampling_rate": fs})
    return rec, w, ax


def _rot(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("k", [2, 3, 6])
def test_constant_rate_rotation_stays_exact(k):
    rec, w, ax = _constant_rate()
    d = decimate(rec, k)
    m = rec.n // k
    assert d.n == m
    assert d.sample_rate == pytest.approx(286.0 / k, rel=1e-9)
    np.testing.assert_allclose(d.gyr, np.tile(w, (m, 1)), atol=1e-12)
    # the reference at the block centre is the analytic attitude at the mean time stamp
    ang = np.linalg.norm(w) * d.t
    q_true = np.column_stack([np.cos(ang / 2), np.sin(ang / 2)[:, None] * ax])
    np.testing.assert_allclose(np.abs(np.sum(d.quat_ref * q_true, axis=1)), 1.0, atol=1e-12)
    # integrating the decimated gyro from the first reference reproduces every later one
    dq = np.concatenate([[np.cos(np.linalg.norm(w) * k / 286.0 / 2)], np.sin(np.linalg.norm(w) * k / 286.0 / 2) * ax])
    q = d.quat_ref[0]
    for j in range(1, m):
        q = _qmul(q, dq)
    assert abs(abs(np.dot(q, d.quat_ref[-1])) - 1.0) < 1e-10
    # block mean of a vector rotating at |ω| about ax: the axial part is kept, the rest shrinks
    # by sinc = sin(kφ/2) / (k sin(φ/2)) with φ = |ω|/fs (the mean of k equally spaced phasors)
    phi = np.linalg.norm(w) / 286.0
    sinc = np.sin(k * phi / 2) / (k * np.sin(phi / 2))
    a_c = np.stack([_rot(qq).T @ [0, 0, 9.81] for qq in d.quat_ref])
    ax_part = (a_c @ ax)[:, None] * ax
    np.testing.assert_allclose(d.acc, ax_part + sinc * (a_c - ax_part), atol=1e-9)


def test_mask_partial_block_and_k1():
    rec, _, _ = _constant_rate(n=20)
    mask = np.ones(20, bool)
    mask[7] = False
    q = rec.quat_ref.copy()
    q[13] = np.nan
    rec = rec.replace(eval_mask=mask, quat_ref=q)
    d = decimate(rec, 3)  # blocks 0-2, 3-5, ... 15-17; 18, 19 dropped; middles 1, 4, 7, 10, 13, 16
    assert d.n == 6
    assert d.eval_mask.tolist() == [True, True, False, True, False, True]
    assert decimate(rec, 1) is rec
    with pytest.raises(ValueError):
        decimate(rec, 0)


def test_resample_uniform_grid_on_constant_rate():
    """Irregular stamps of a constant-rate rotation → a uniform grid: gyro unchanged, the
    reference within the nlerp error of the analytic attitude (small steps)."""
    from acs_jax.sim.decimate import resample

    rec, w, ax = _constant_rate(n=600, fs=286.0)
    rng = np.random.default_rng(0)
    keep = np.sort(rng.choice(rec.n, 300, replace=False))
    irr = rec.slice(0, None).replace(t=rec.t[keep], gyr=rec.gyr[keep], acc=rec.acc[keep], mag=rec.mag[keep],
                                     quat_ref=rec.quat_ref[keep], eval_mask=rec.eval_mask[keep])
    u = resample(irr, 100.0)
    assert np.allclose(np.diff(u.t), 0.01)
    np.testing.assert_allclose(u.gyr, np.tile(w, (u.n, 1)), atol=1e-12)
    ang = np.linalg.norm(w) * u.t
    q_true = np.column_stack([np.cos(ang / 2), np.sin(ang / 2)[:, None] * ax])
    err = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(u.quat_ref * q_true, axis=1)), 0, 1)))
    assert err.max() < 0.05 and u.eval_mask.all()
