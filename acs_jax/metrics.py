"""The BROAD error metric (Laidig et al., Data 2021) and helpers.

Error quaternion in the earth frame ``q_err = q_est ⊗ q_ref⁻¹`` (both body→ENU), then

* total error        ``2·acos(|w|)``
* heading error      ``2·atan(|z / w|)``
* inclination error  ``2·acos(√(w² + z²))``

each as an RMSE over the evaluation mask, in degrees; a dataset is summarised by the
mean of per-recording RMSEs. All functions are differentiable (safe forms).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from acs_jax.rotation import quat_conj, quat_mul, safe_atan2, safe_norm

__all__ = ["error_angles", "atan2_nonneg", "rmse_deg", "broad_rmse"]

# atan(t) on [0, 1] as t·P(t²), P of degree 8: a least-squares fit on 2001 Chebyshev nodes
# (numpy, float64); |error| < 6.3e-9 rad before float32 rounding. XLA's arctan2 costs
# 9.8 ns per element on the 2-core CPU, this 1.7 ns; the batch kernels' metric needs three
# per sample.
_ATAN_COEFFS = (0.999999905523, -0.333326577136, 0.199865352045, -0.141643170589, 0.105072591762,
                -0.072478246165, 0.039898081777, -0.014457784200, 0.002468015952)


def atan2_nonneg(y, x):
    """``atan2(y, x)`` for ``y, x ≥ 0`` (rad, in [0, π/2]) by the polynomial above, with
    ``atan2(0, 0) = 0`` (as :func:`acs_jax.rotation.safe_atan2`); within 3e-7 rad of
    ``jnp.arctan2`` in float32 (``tests/test_batch_runs.py``)."""
    hi = jnp.maximum(y, x)
    lo = jnp.minimum(y, x)
    t = lo / jnp.where(hi > 0, hi, 1.0)
    t2 = t * t
    p = _ATAN_COEFFS[-1]
    for c in _ATAN_COEFFS[-2::-1]:
        p = p * t2 + c
    a = p * t
    return jnp.where(y > x, 0.5 * jnp.pi - a, a)


def error_angles(q_est, q_ref, atan2=safe_atan2):
    """``(total, heading, inclination)`` error angles in rad, each of shape ``(...)``.

    ``atan2`` is only ever called with non-negative arguments; the batch kernels pass
    :func:`atan2_nonneg` (faster, within 3e-7 rad)."""
    e = quat_mul(q_est, quat_conj(q_ref))
    w, x, y, z = e[..., 0], e[..., 1], e[..., 2], e[..., 3]
    aw = jnp.abs(w)
    total = 2.0 * atan2(safe_norm(e[..., 1:]), aw)
    heading = 2.0 * atan2(jnp.abs(z), aw)
    # acos(sqrt(w²+z²)) = atan2(sqrt(x²+y²), sqrt(w²+z²))
    incl = 2.0 * atan2(safe_norm(jnp.stack([x, y], -1)), safe_norm(jnp.stack([w, z], -1)))
    return total, heading, incl


def rmse_deg(angle_rad, mask=None):
    """RMSE in degrees of an error angle over a boolean mask (all samples if None).

    Non-finite angles (a reference sample missing, as BROAD's optical data has where
    markers were occluded) are left out of the mean.
    """
    a = jnp.asarray(angle_rad)
    ok = jnp.isfinite(a)
    if mask is not None:
        ok = ok & jnp.asarray(mask, bool)
    a2 = jnp.where(ok, a, 0.0) ** 2
    mk = ok.astype(a2.dtype)
    m = jnp.sum(a2 * mk, axis=-1) / jnp.maximum(jnp.sum(mk, axis=-1), 1.0)
    return jnp.rad2deg(jnp.sqrt(m))


def broad_rmse(q_est, q_ref, mask=None) -> dict[str, float]:
    """BROAD metric of one recording: ``{"total", "heading", "inclination"}`` RMSE in degrees."""
    q_est = jnp.asarray(q_est)
    # a missing (non-finite) reference sample is left out of all three: the inclination's
    # safe norms would otherwise turn it into a zero error
    ref_ok = jnp.all(jnp.isfinite(jnp.asarray(q_ref)), axis=-1)
    mask = ref_ok if mask is None else ref_ok & jnp.asarray(mask, bool)
    t, h, i = error_angles(q_est, jnp.asarray(q_ref, q_est.dtype))
    return {k: float(np.asarray(rmse_deg(v, mask))) for k, v in (("total", t), ("heading", h), ("inclination", i))}
