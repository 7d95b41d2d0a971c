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
"""

from __future__ import annotations

import numpy as np

from acs_jax.recording import Recording

__all__ = ["decimate"]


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
