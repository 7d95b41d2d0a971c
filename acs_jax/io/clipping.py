"""Clipped (saturated) sensors: find a sensor's range from the recording, flag readings at it.

A MEMS sensor that saturates reports its full-scale value, exactly and repeatedly: a real
signal hardly ever repeats its own extreme. So for each triad (gyro, accelerometer,
magnetometer) the largest magnitude on any axis, ``m = max |x|``, is taken as the range
when at least ``min_count`` readings (and ``min_fraction`` of the samples) sit within
``rel_tol`` of ``±m``, in at least two separate runs (a held reading repeats its extreme
in one run only; a single long saturation is missed: give the range then). A reading at ≥ 99.9 % of a range is *clipped*
(:data:`acs_jax.filter.ops.CLIP_FRACTION`, the filter's own rule): the filter then stops
trusting it (see :class:`acs_jax.filter.config.FilterConfig`), and ``acs-jax estimate``
writes the flags in a ``clipped`` column (1 gyro + 2 accelerometer + 4 magnetometer).
NumPy only (no JAX).
"""

from __future__ import annotations

import numpy as np

__all__ = ["CLIP_FRACTION", "detect_range", "detect_ranges", "clip_codes", "clip_counts"]

CLIP_FRACTION = 0.999  # the same rule as acs_jax.filter.ops.CLIP_FRACTION


def detect_range(x: np.ndarray | None, min_count: int = 3, min_fraction: float = 1e-4,
                 rel_tol: float = 1e-6, min_episodes: int = 2) -> float | None:
    """The full-scale value a triad ``x`` (N, 3) saturates at, or None when it does not.
    The extreme must be visited in ``min_episodes`` separate runs: a sensor that holds its
    last reading between slower updates repeats its extreme once, in one run."""
    if x is None:
        return None
    a = np.abs(np.asarray(x, np.float64))
    a = a[np.all(np.isfinite(a), axis=1)]
    if a.size == 0:
        return None
    m = float(a.max())
    if m <= 0:
        return None
    at = (a >= m * (1.0 - rel_tol)).any(axis=1)
    n_at = int(at.sum())
    episodes = int(np.sum(at[1:] & ~at[:-1]) + at[0])  # separate visits of the extreme
    if n_at >= max(min_count, int(np.ceil(min_fraction * a.shape[0]))) and episodes >= min_episodes:
        return m
    return None


def detect_ranges(rec) -> dict:
    """``{"gyr_range": …, "acc_range": …, "mag_range": …}`` detected from a recording
    (only the sensors that saturate)."""
    out = {}
    for key, x in (("gyr_range", rec.gyr), ("acc_range", rec.acc), ("mag_range", rec.mag)):
        r = detect_range(x)
        if r is not None:
            out[key] = r
    return out


def _flag(x, rng) -> np.ndarray:
    a = np.abs(np.asarray(x, np.float64))
    return np.any(a >= CLIP_FRACTION * rng, axis=1)


def clip_codes(rec, ranges: dict) -> np.ndarray:
    """Per sample ``1·gyro + 2·accelerometer + 4·magnetometer`` clipped (uint8)."""
    code = np.zeros(rec.n, np.uint8)
    for key, x, w in (("gyr_range", rec.gyr, 1), ("acc_range", rec.acc, 2), ("mag_range", rec.mag, 4)):
        r = ranges.get(key)
        if r is not None and x is not None:
            code |= (_flag(x, r) * w).astype(np.uint8)
    return code


def clip_counts(codes: np.ndarray) -> dict:
    """``{"gyro": n, "accelerometer": n, "magnetometer": n}`` clipped samples per sensor."""
    c = np.asarray(codes)
    return {"gyro": int(np.sum(c & 1 > 0)), "accelerometer": int(np.sum(c & 2 > 0)), "magnetometer": int(np.sum(c & 4 > 0))}
