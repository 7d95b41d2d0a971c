"""Magnetometer hard/soft-iron calibration by a constrained ellipsoid fit.

Model: ``m = M_m h + b_m`` with ``‖h‖ = F`` (local field norm, µT). ``M_m`` is constrained
**symmetric positive definite** through a Cholesky factor, ``M_m = L Lᵀ`` with ``L`` lower
triangular and ``diag L = exp(ℓ)`` (the symmetric choice removes the rotation the norm
cannot see). Minimise ``Σ_i (‖M_m⁻¹ (m_i − b_m)‖ − F)²`` with an optimistix solver, started
from an axis-aligned linear ellipsoid fit. Without a known ``F`` the mean radius of that
initial fit is used (``M_m`` then only removes the distortion, not the absolute scale).

Optionally the dip (inclination) angle is estimated against the calibrated accelerometer
at static samples: with ``u = a/‖a‖`` pointing up, ``δ_i = asin(−u_i·h_i/‖h_i‖)``; its spread
measures how consistent the two sensors' frames are.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.accel import axis_aligned_ellipsoid
from acs_jax.calibration.errors import CalibrationError
from acs_jax.calibration.lsq import bucket, conditioning_warning, solve
from acs_jax.calibration.model import Calibration, correct_mag
from acs_jax.calibration.result import FitResult, with_fields, zeros_like_calibration
from acs_jax.calibration.static import coverage

__all__ = ["ellipsoid_fit", "dip_angle"]

_IL = np.tril_indices(3)
_DIAG = np.array([i for i, (r, c) in enumerate(zip(*_IL)) if r == c])


_EL = np.zeros((6, 3, 3))
_EL[np.arange(6), _IL[0], _IL[1]] = 1.0
_ISDIAG = np.isin(np.arange(6), _DIAG).astype(np.float64)


def _chol_M(v):
    """``L Lᵀ`` with ``L`` lower triangular from 6 entries, the diagonal ones stored as logs."""
    dmask = jnp.asarray(_ISDIAG, v.dtype)
    e = dmask * jnp.exp(v * dmask) + (1.0 - dmask) * v
    L = jnp.tensordot(e, jnp.asarray(_EL, v.dtype), axes=1)
    return L @ L.T


def _mag_residual(theta, args):
    m, w, F = args
    M = _chol_M(theta["l"])
    h = jnp.linalg.solve(M, (m - theta["b"]).T).T
    return w * (jnp.linalg.norm(h, axis=-1) - F)


def ellipsoid_fit(mag, field_norm: float | None = None, base: Calibration | None = None, dtype=jnp.float64,
                  solver=None, max_points: int = 512, source: str = "session") -> FitResult:
    """Hard-iron ``b_m`` and SPD soft-iron ``M_m`` from readings ``mag`` (N, 3) covering many orientations."""
    dtype = jax.dtypes.canonicalize_dtype(dtype)  # float64 only under jax_enable_x64 (else float32, no warning)
    m = np.asarray(mag, np.float64)
    m = m[np.all(np.isfinite(m), axis=1)]
    if len(m) < 20:
        raise CalibrationError(f"{source}: {len(m)} valid magnetometer samples; rotate the sensor slowly through all "
                               "orientations (a figure-eight and full turns about each axis) for 30-60 s")
    rep = coverage(m - np.median(m, 0))
    if rep["min_eigenvalue"] < 0.02:
        raise CalibrationError(f"{source}: the magnetometer readings cover too few directions (smallest scatter "
                               f"eigenvalue {rep['min_eigenvalue']:.3f}); rotate the sensor about all three axes, not only one")
    if len(m) > max_points:
        m = m[np.linspace(0, len(m) - 1, max_points).astype(int)]
    c0, r0 = axis_aligned_ellipsoid(m)
    F = float(np.exp(np.mean(np.log(r0)))) if field_norm is None else float(field_norm)
    s = F                                                          # fit in units of F
    n = bucket(len(m), 512)
    mp = np.concatenate([m, np.repeat(m[:1], n - len(m), 0)])
    w = np.concatenate([np.ones(len(m)), np.zeros(n - len(m))])
    L0 = np.linalg.cholesky(np.diag(r0 / F))
    l0 = L0[_IL]
    l0[_DIAG] = np.log(l0[_DIAG])
    args = (jnp.asarray((mp - c0) / s, dtype), jnp.asarray(w, dtype), jnp.asarray(1.0, dtype))
    theta0 = {"l": jnp.asarray(l0, dtype), "b": jnp.zeros(3, dtype)}
    theta, std, s2, cond = solve(_mag_residual, theta0, args, solver, n_eff=len(m))
    M = _chol_M(theta["l"])
    b = s * theta["b"] + jnp.asarray(c0, dtype)
    # std of M entries by first-order propagation through M = L Lᵀ (J of the map, diagonal part only)
    Jm = jax.jacfwd(lambda v: _chol_M(v).ravel())(theta["l"])
    sM = jnp.sqrt((Jm**2) @ (std["l"] ** 2)).reshape(3, 3)
    base = Calibration.identity(dtype) if base is None else base.astype(dtype)
    calib = with_fields(base, mag_M=M, mag_b=b)
    stdc = with_fields(zeros_like_calibration(base), mag_M=sM, mag_b=s * std["b"])
    res = s * _mag_residual(theta, args)[: len(m)]
    before = np.linalg.norm(m, axis=1) - F                          # raw readings, no correction
    return FitResult(calib, stdc, res, jnp.sqrt(jnp.mean(res**2)), cond,
                     {"field_norm": jnp.asarray(F, dtype), "rms_before": jnp.asarray(np.sqrt(np.mean(before**2)), dtype)},
                     "magnetometer", conditioning_warning(float(cond), "magnetometer ellipsoid fit"))


def dip_angle(calib: Calibration, mag, acc, temp=None):
    """``(mean, std)`` of the dip angle (deg) from corrected mag and accelerometer samples (static ones)."""
    from acs_jax.calibration.model import correct_acc

    t = calib.temp_ref if temp is None else temp
    h = np.asarray(correct_mag(calib, jnp.asarray(mag, calib.mag_M.dtype)))
    a = np.asarray(correct_acc(calib, jnp.asarray(acc, calib.acc_M.dtype), t))
    u = a / np.linalg.norm(a, axis=1, keepdims=True)
    d = np.degrees(np.arcsin(np.clip(-(u * h).sum(1) / np.linalg.norm(h, axis=1), -1, 1)))
    return float(d.mean()), float(d.std())
