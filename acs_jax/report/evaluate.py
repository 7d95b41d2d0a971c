"""Per-recording numbers of a report: the BROAD metric and the series behind the figures.

With the estimate ``q̂`` and reference ``q`` (both body→ENU), the error quaternion is
``q_e = q̂ ⊗ q⁻¹`` and (:mod:`acs_jax.metrics`) total ``2 acos|w|``, heading
``2 atan|z/w|``, inclination ``2 acos √(w² + z²)``; RMSE over the evaluation mask, in
degrees, samples without a reference (NaN) left out. Computed in float64 NumPy
(:func:`acs_jax.api.broad_rmse_np`, equal to :func:`acs_jax.metrics.broad_rmse` within its
float32 rounding), so a report needs no JAX.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from acs_jax.io.quat_np import ned_to_enu
from acs_jax.io.quat_np import to_rpy
from acs_jax.api import broad_rmse_np as broad_rmse
from acs_jax.api import error_angles_np as error_angles
from acs_jax.recording import Recording

__all__ = ["Evaluation", "evaluate", "reference_enu"]


def reference_enu(rec: Recording) -> np.ndarray | None:
    """The recording's reference orientation body→ENU (converted from NED if needed)."""
    if rec.quat_ref is None:
        return None
    q = np.asarray(rec.quat_ref, np.float64)
    return ned_to_enu(q) if rec.frame == "ned" else q


@dataclass
class Evaluation:
    """One recording: ``rmse`` {total, heading, inclination} in ° (None without a reference),
    ``rpy_est`` / ``rpy_ref`` (N, 3) in °, ``err`` (3, N) error angles in °."""

    name: str
    n: int
    duration: float
    used_mag: bool
    rmse: dict[str, float] | None
    t: np.ndarray
    rpy_est: np.ndarray
    rpy_ref: np.ndarray | None
    err: np.ndarray | None
    mask: np.ndarray


def evaluate(rec: Recording, q_est, used_mag: bool = True) -> Evaluation:
    """BROAD metric (:func:`acs_jax.api.broad_rmse_np`) and plot series of one estimate.

    ``rmse`` is None when the recording has no reference or no evaluated sample with one."""
    q_est = np.asarray(q_est, np.float64)
    if q_est.shape != (rec.n, 4):
        raise ValueError(f"{rec.name}: estimate has shape {q_est.shape}, expected ({rec.n}, 4)")
    ref = reference_enu(rec)
    rmse = err = rpy_ref = None
    if ref is not None:
        rpy_ref = np.rad2deg(to_rpy(ref))
        if np.any(rec.mask() & np.all(np.isfinite(ref), axis=-1)):
            rmse = broad_rmse(q_est, ref, rec.mask())
            err = np.rad2deg(np.stack(error_angles(q_est, ref)))
    return Evaluation(rec.name, rec.n, rec.duration, used_mag, rmse, np.asarray(rec.t), np.rad2deg(to_rpy(q_est)),
                      rpy_ref, err, rec.mask())
