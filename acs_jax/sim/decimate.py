"""Lower-rate copies of a recording: block means, the reference at the block centre.

``decimate(rec, k)`` turns every block of ``k`` consecutive samples (full blocks only; a
trailing partial block is dropped) into one sample:

* ``gyr``, ``acc``, ``mag``, ``temp``: the block mean (what a sensor averaging its
  internal samples over its output period delivers; for the gyro the mean rate times the
  new period is the block's exact rotation angle when the axis is fixed);
* ``t``: the block's mean time stamp (its centre);
* ``quat_ref``: the reference at the block centre — the middle sample for odd ``k``, the
  normalised mean of the two middle samples (sign-aligned) for even ``k`` (exact for a
  constant-rate rotation between them);
* ``eval_mask``: true where the middle sample(s) are evaluated (and the reference finite).

So BROAD at 286 Hz becomes 143, 95 and 48 Hz with ``k = 2, 3, 6`` (issue 15).

``resample(rec, rate_hz)`` puts a recording with irregular time stamps on a uniform grid
(linear interpolation; the reference by nlerp).
"""

from __future__ import annotations

import numpy as np

from acs_jax.recording import Recording

__all__ = ["decimate", "resample"]


def _blocks(a: np.ndarray, k: int, m: int) -> np.ndarray:
    a = np.asarray(a, np.float64)[: m * k]
    return a.reshape((m, k) + a.shape[1:])


def decimate(rec: Recording, k: int) -> Recording:
    """``rec`` at ``1/k`` of its rate (see the module docstring); ``k = 1`` returns ``rec``."""
    k = int(k)
    if k < 1:
        raise ValueError(f"decimation factor must be a whole number >= 1, got {k}")
    if k == 1:
        return rec
    m = rec.n // k
    if m < 2:
        raise ValueError(f"{rec.name}: {rec.n} samples are too few to decimate by {k}")

    def mean(a):
        return None if a is None else _blocks(a, k, m).mean(axis=1)

    q = mask = None
    lo, hi = (k - 1) // 2, k // 2  # middle sample(s) of a block
    if rec.quat_ref is not None:
        qb = _blocks(rec.quat_ref, k, m)
        a, b = qb[:, lo], qb[:, hi]
        if lo != hi:
            b = np.where((np.sum(a * b, axis=1) < 0)[:, None], -b, b)
            with np.errstate(invalid="ignore"):
                q = (a + b) / np.linalg.norm(a + b, axis=1, keepdims=True)
        else:
            q = a.copy()
    if rec.eval_mask is not None:
        mb = _blocks(rec.eval_mask.astype(np.float64), k, m)
        mask = (mb[:, lo] > 0) & (mb[:, hi] > 0)
    if q is not None:
        fin = np.all(np.isfinite(q), axis=1)
        mask = fin if mask is None else mask & fin
    rate = rec.extras.get("sampling_rate")
    extras = {**rec.extras, "decimated_by": k, "source_rate_hz": rec.sample_rate}
    if rate is not None:
        extras["sampling_rate"] = float(rate) / k
    return Recording(
        t=mean(rec.t), gyr=mean(rec.gyr), acc=mean(rec.acc), mag=mean(rec.mag), temp=mean(rec.temp),
        quat_ref=q, eval_mask=mask, name=f"{rec.name}@{rec.sample_rate / k:.0f}Hz", frame=rec.frame,
        source=rec.source, extras=extras)


def resample(rec: Recording, rate_hz: float) -> Recording:
    """``rec`` on a uniform grid of ``rate_hz`` from its first to its last time stamp:
    gyro, accelerometer, magnetometer and temperature linearly interpolated, the reference
    nlerp-interpolated (sign-aligned neighbours; NaN next to a missing sample), the mask of
    the nearest original sample. For recordings with irregular time stamps (bursty PC
    receive times) that must be fed to filters needing one fixed sample period."""
    rate_hz = float(rate_hz)
    if not rate_hz > 0:
        raise ValueError(f"rate must be positive, got {rate_hz}")
    t = np.asarray(rec.t, np.float64)
    tn = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate_hz)) + 1) / rate_hz

    def lin(a):
        if a is None:
            return None
        a = np.asarray(a, np.float64)
        if a.ndim == 1:
            return np.interp(tn, t, a)
        return np.column_stack([np.interp(tn, t, a[:, j]) for j in range(a.shape[1])])

    q = mask = None
    k = np.clip(np.searchsorted(t, tn, side="right") - 1, 0, len(t) - 2)
    w = np.clip((tn - t[k]) / (t[k + 1] - t[k]), 0.0, 1.0)
    if rec.quat_ref is not None:
        a, b = rec.quat_ref[k], rec.quat_ref[k + 1]
        b = np.where((np.sum(a * b, axis=1) < 0)[:, None], -b, b)
        m = a + w[:, None] * (b - a)
        with np.errstate(invalid="ignore"):
            q = m / np.linalg.norm(m, axis=1, keepdims=True)
    near = np.where(w < 0.5, k, k + 1)
    if rec.eval_mask is not None:
        mask = np.asarray(rec.eval_mask, bool)[near]
    if q is not None:
        fin = np.all(np.isfinite(q), axis=1)
        mask = fin if mask is None else mask & fin
    extras = {**rec.extras, "resampled_hz": rate_hz, "sampling_rate": rate_hz}
    return Recording(t=tn, gyr=lin(rec.gyr), acc=lin(rec.acc), mag=lin(rec.mag), temp=lin(rec.temp), quat_ref=q,
                     eval_mask=mask, name=rec.name, frame=rec.frame, source=rec.source, extras=extras)
