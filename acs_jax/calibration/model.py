"""Deterministic sensor-error model and its correction (ACS_SPEC §2–3).

Measurement models (the paper's eqs. 1–2, with temperature terms applied first):

* accelerometer ``f = M_a a + b_a``  (``M_a`` full 3×3: scale on the diagonal,
  misalignment / cross-axis off it; ``b_a`` bias, m/s²)
* gyro          ``w = M_g ω + b_g``  (rad/s)
* magnetometer  ``m = M_m h + b_m``  (soft iron ``M_m``, hard iron ``b_m``, µT)

Temperature (per axis, ``ΔT = T − temp_ref``): the raw reading first has the
temperature-dependent part removed, ``x' = (x − Σ_k c_k ΔT^(k+1)) / (1 + Σ_k s_k ΔT^(k+1))``,
with bias coefficients ``c`` and relative scale coefficients ``s`` (polynomials without a
constant term, so at ``temp_ref`` nothing changes). Then ``true = M⁻¹ (x' − b)``.

The default :class:`Calibration` is the identity (no correction). Every function here is
pure JAX and differentiable in the calibration parameters.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["Calibration", "Correction", "prepare", "correct_acc", "correct_gyr", "correct_mag", "correct"]


class Calibration(eqx.Module):
    """Calibration parameters of one IMU (see module docstring for the model)."""

    acc_M: Float[Array, "3 3"]
    acc_b: Float[Array, "3"]
    gyr_M: Float[Array, "3 3"]
    gyr_b: Float[Array, "3"]
    mag_M: Float[Array, "3 3"]
    mag_b: Float[Array, "3"]
    temp_ref: Float[Array, ""]
    acc_temp_bias: Float[Array, "3 K"]
    acc_temp_scale: Float[Array, "3 K"]
    gyr_temp_bias: Float[Array, "3 K"]
    gyr_temp_scale: Float[Array, "3 K"]

    @classmethod
    def identity(cls, dtype=jnp.float32, temp_degree: int = 2) -> "Calibration":
        """No correction. ``dtype`` float64 gives float32 when JAX's x64 mode is off (no warning)."""
        import jax

        dtype = jax.dtypes.canonicalize_dtype(dtype)
        eye = jnp.eye(3, dtype=dtype)
        z3 = jnp.zeros(3, dtype=dtype)
        zk = jnp.zeros((3, temp_degree), dtype=dtype)
        return cls(eye, z3, eye, z3, eye, z3, jnp.asarray(25.0, dtype), zk, zk, zk, zk)

    def astype(self, dtype) -> "Calibration":
        import jax

        dtype = jax.dtypes.canonicalize_dtype(dtype)
        return jax.tree.map(lambda a: jnp.asarray(a, dtype=dtype), self)


def _poly(coef: Float[Array, "3 K"], dT) -> Float[Array, "3"]:
    """``Σ_k coef[:, k] ΔT^(k+1)`` (Horner)."""
    k = coef.shape[-1]
    acc = jnp.zeros(coef.shape[:-1], dtype=coef.dtype)
    for i in range(k - 1, -1, -1):
        acc = (acc + coef[..., i]) * dT
    return acc


def _temp_correct(x, bias_c, scale_c, temp, temp_ref):
    dT = (temp - temp_ref)[..., None]
    return (x - _poly(bias_c, dT)) / (1.0 + _poly(scale_c, dT))


class Correction(eqx.Module):
    """A :class:`Calibration` prepared for per-sample use: the matrices already inverted.

    This is what the filter step (and the exported firmware) applies every sample, so the
    3×3 inverses are computed once per run, not once per sample.
    """

    acc_Minv: Float[Array, "3 3"]
    acc_b: Float[Array, "3"]
    gyr_Minv: Float[Array, "3 3"]
    gyr_b: Float[Array, "3"]
    mag_Minv: Float[Array, "3 3"]
    mag_b: Float[Array, "3"]
    temp_ref: Float[Array, ""]
    acc_temp_bias: Float[Array, "3 K"]
    acc_temp_scale: Float[Array, "3 K"]
    gyr_temp_bias: Float[Array, "3 K"]
    gyr_temp_scale: Float[Array, "3 K"]


def prepare(c: Calibration) -> Correction:
    """Invert the three matrices (differentiable)."""
    inv = jnp.linalg.inv
    return Correction(inv(c.acc_M), c.acc_b, inv(c.gyr_M), c.gyr_b, inv(c.mag_M), c.mag_b, c.temp_ref,
                      c.acc_temp_bias, c.acc_temp_scale, c.gyr_temp_bias, c.gyr_temp_scale)


def _as_correction(c) -> Correction:
    return c if isinstance(c, Correction) else prepare(c)


def _mv(m, v):
    return jnp.einsum("ij,...j->...i", m, v)


def correct_acc(c, f: Float[Array, "... 3"], temp) -> Float[Array, "... 3"]:
    """True specific force ``a = M_a⁻¹ (f' − b_a)`` (m/s²) from the reading ``f``."""
    c = _as_correction(c)
    fp = _temp_correct(f, c.acc_temp_bias, c.acc_temp_scale, temp, c.temp_ref)
    return _mv(c.acc_Minv, fp - c.acc_b)


def correct_gyr(c, w: Float[Array, "... 3"], temp) -> Float[Array, "... 3"]:
    """True angular rate ``ω = M_g⁻¹ (w' − b_g)`` (rad/s) from the reading ``w``."""
    c = _as_correction(c)
    wp = _temp_correct(w, c.gyr_temp_bias, c.gyr_temp_scale, temp, c.temp_ref)
    return _mv(c.gyr_Minv, wp - c.gyr_b)


def correct_mag(c, m: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    """Field ``h = M_m⁻¹ (m − b_m)`` (µT) with hard- and soft-iron effects removed."""
    c = _as_correction(c)
    return _mv(c.mag_Minv, m - c.mag_b)


def correct(c, gyr, acc, mag, temp):
    """Apply all three corrections (``c``: Calibration or Correction); ``(gyr, acc, mag)``."""
    c = _as_correction(c)
    return correct_gyr(c, gyr, temp), correct_acc(c, acc, temp), correct_mag(c, mag)
