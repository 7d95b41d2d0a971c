"""Temperature compensation: bias(T) and scale(T) polynomials per axis from a (static) temperature sweep.

The model of :mod:`acs_jax.calibration.model`: a reading at temperature ``T`` (``ΔT = T − T_ref``) is
``x = c(ΔT) + (1 + s(ΔT)) y``, with ``y`` the reading the same input gives at ``T_ref`` and
``c(ΔT) = Σ_k c_k ΔT^(k+1)``, ``s(ΔT) = Σ_k s_k ΔT^(k+1)`` (degree ``K``, no constant term).
From static segments ``p`` (one orientation each, held while the temperature changes) with
unknown ``y_p`` per axis, minimise ``Σ (x − c(ΔT) − (1 + s(ΔT)) y_p)²`` (optimistix, per
axis jointly). Scale and bias are separable only when an axis sees at least two different
``y_p`` (e.g. pointing up and down); with one segment, or ``fit_scale=False`` (gyro at rest:
``y = b_g``), only the bias polynomial is fitted. ``ΔT`` is normalised by 10 °C inside.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.errors import CalibrationError
from acs_jax.calibration.lsq import conditioning_warning, solve
from acs_jax.calibration.model import Calibration, _poly
from acs_jax.calibration.result import FitResult, with_fields, zeros_like_calibration

__all__ = ["fit_temperature", "bin_segments"]

_TAU = 10.0


def _temp_residual(theta, args):
    x, dT, onehot = args
    y = onehot @ theta["y"]                                   # (N, 3)
    c = _poly(theta["c"], dT[:, None])
    s = _poly(theta["s"], dT[:, None])
    return (x - c - (1.0 + s) * y).ravel()


def bin_segments(x, temp, intervals, width: float = 0.25):
    """Average ``x`` within each interval over temperature bins of ``width`` °C: ``(x̄ (N,3), T̄ (N,), seg (N,))``."""
    xs, ts, ss = [], [], []
    for p, (a, b) in enumerate(intervals):
        T = np.asarray(temp[a:b], np.float64)
        X = np.asarray(x[a:b], np.float64)
        key = np.floor(T / width)
        for k in np.unique(key):
            sel = key == k
            xs.append(X[sel].mean(0))
            ts.append(T[sel].mean())
            ss.append(p)
    return np.array(xs), np.array(ts), np.array(ss, int)


def fit_temperature(x, temp, segment, sensor: str = "acc", degree: int = 2, temp_ref: float | None = None,
                    fit_scale: bool | None = None, base: Calibration | None = None, dtype=jnp.float64,
                    solver=None) -> FitResult:
    """Fit ``{sensor}_temp_bias`` / ``{sensor}_temp_scale`` (sensor ``"acc"`` or ``"gyr"``) from (binned) static samples."""
    dtype = jax.dtypes.canonicalize_dtype(dtype)  # float64 only under jax_enable_x64 (else float32, no warning)
    x = np.asarray(x, np.float64)
    temp = np.asarray(temp, np.float64)
    seg = np.asarray(segment, int)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(temp))):
        raise CalibrationError("temperature sweep has NaN samples: remove those rows before calibrating")
    span = float(temp.max() - temp.min()) if len(temp) else 0.0
    if span < 2.0 * degree:
        raise CalibrationError(f"temperature sweep spans only {span:.1f} °C; a degree-{degree} fit needs a sweep of at "
                               f"least {2 * degree} °C (better 20-40 °C), e.g. warm the sensor and record it cooling")
    P = int(seg.max()) + 1
    if fit_scale is None:
        fit_scale = sensor == "acc" and P >= 2
    T0 = float(np.mean(temp)) if temp_ref is None else float(temp_ref)
    onehot = np.eye(P)[seg]
    args = (jnp.asarray(x, dtype), jnp.asarray((temp - T0) / _TAU, dtype), jnp.asarray(onehot, dtype))
    y0 = np.array([x[seg == p].mean(0) for p in range(P)])
    theta0 = {"y": jnp.asarray(y0, dtype), "c": jnp.zeros((3, degree), dtype), "s": jnp.zeros((3, degree), dtype)}
    if fit_scale:
        res_fn = _temp_residual
    else:
        def res_fn(th, a):
            return _temp_residual({**th, "s": jnp.zeros((3, degree), dtype)}, a)
        theta0 = {"y": theta0["y"], "c": theta0["c"]}
    theta, std, s2, cond = solve(res_fn, theta0, args, solver)
    unscale = jnp.asarray(_TAU ** -np.arange(1, degree + 1), dtype)[None, :]
    c = theta["c"] * unscale
    sc = theta.get("s", jnp.zeros((3, degree), dtype)) * unscale
    base = Calibration.identity(dtype, temp_degree=degree) if base is None else base.astype(dtype)
    if base.acc_temp_bias.shape[-1] != degree:
        z = jnp.zeros((3, degree), dtype)
        base = with_fields(base, acc_temp_bias=z, acc_temp_scale=z, gyr_temp_bias=z, gyr_temp_scale=z)
    calib = with_fields(base, temp_ref=T0, **{f"{sensor}_temp_bias": c, f"{sensor}_temp_scale": sc})
    stdc = with_fields(zeros_like_calibration(base), **{f"{sensor}_temp_bias": std["c"] * unscale,
                                                        f"{sensor}_temp_scale": std.get("s", jnp.zeros((3, degree), dtype)) * unscale})
    res = res_fn(theta, args)
    warn = conditioning_warning(float(cond), f"{sensor} temperature fit")
    if sensor == "acc" and not fit_scale:
        warn = (warn + "; " if warn else "") + "scale(T) not fitted (needs two or more orientations in the sweep)"
    return FitResult(calib, stdc, res, jnp.sqrt(jnp.mean(res**2)), cond, {"y_ref": theta["y"]}, f"temperature_{sensor}", warn)
