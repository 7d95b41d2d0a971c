"""Small pieces every part of the filter uses: input saturation, smooth steps, low-pass
coefficients, and 3-vector algebra written out (no reduction ops: they fuse better in XLA
and read like the C).

Input saturation (mirrored by the exported firmware): finite inputs beyond the bounds
below are clipped, so no intermediate overflows float32 (a no-op for any real sensor); a
sample with any non-finite input is *missing*: it is marked invalid (the filter holds its
state, as on a padding sample) and its numbers are replaced by zeros so nothing non-finite
enters the arithmetic (nor its gradients).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from acs_jax.filter.inputs import Inputs

__all__ = [
    "TWO_PI", "REST_SHARPNESS", "GYR_MAX", "ACC_MAX", "MAG_MAX", "TEMP_MIN", "TEMP_MAX", "DT_MAX", "saturate",
    "clip_flags", "CLIP_FRACTION", "smooth_step", "excess_step", "deviation_gate", "hermite_step", "alpha", "Coeffs", "CorrCoeffs", "coefficients", "correction_coefficients",
    "earth_lp_constants",
]

TWO_PI = 6.283185307179586
REST_SHARPNESS = 10.0  # dimensionless steepness of the rest-detection smooth steps

GYR_MAX = 1.0e4  # rad/s
ACC_MAX = 1.0e4  # m/s²
MAG_MAX = 1.0e5  # µT
TEMP_MIN, TEMP_MAX = -100.0, 200.0  # °C
DT_MAX = 10.0  # s (dt = 0 is fine: R = σ²/dt = inf gives a zero Kalman gain)


def _finite_all(x, axis_tail: int):
    ok = jnp.isfinite(x)
    for _ in range(axis_tail):
        ok = jnp.all(ok, axis=-1)
    return ok


def saturate(x: Inputs) -> Inputs:
    """Clip every input to the bounds above (``dt`` to ``[0, DT_MAX]``); a sample with a
    non-finite input becomes invalid, with zeros in its place (any leading axes)."""
    finite = (_finite_all(x.gyr, 1) & _finite_all(x.acc, 1) & _finite_all(x.mag, 1)
              & jnp.isfinite(x.temp) & jnp.isfinite(x.dt))

    def clean(a, lo, hi, fill, vec):
        ok = finite[..., None] if vec else finite
        return jnp.clip(jnp.where(ok, a, fill), lo, hi)

    return Inputs(gyr=clean(x.gyr, -GYR_MAX, GYR_MAX, 0.0, True), acc=clean(x.acc, -ACC_MAX, ACC_MAX, 0.0, True),
                  mag=clean(x.mag, -MAG_MAX, MAG_MAX, 0.0, True), temp=clean(x.temp, TEMP_MIN, TEMP_MAX, 25.0, False),
                  dt=clean(x.dt, 0.0, DT_MAX, 0.0, False), valid=x.valid & finite)


CLIP_FRACTION = 0.999  # a reading at ≥ this fraction of its range counts as clipped
GYR_CLIP_STD = 10.0  # a clipped gyro's unknown excess rate, as a standard deviation in units of its range


def clip_flags(config, x: Inputs):
    """``(gyr, acc, mag)`` clipped flags of a sample (bool scalars; None where the config
    gives no range): any axis at ≥ 99.9 % of the sensor's range."""

    def one(v, rng):
        if rng is None:
            return None
        a = jnp.abs(v)
        return (a[..., 0] >= CLIP_FRACTION * rng) | (a[..., 1] >= CLIP_FRACTION * rng) | (a[..., 2] >= CLIP_FRACTION * rng)

    return one(x.gyr, config.gyr_range), one(x.acc, config.acc_range), one(x.mag, config.mag_range)


def smooth_step(z):
    """``s(z) = ½ + ½ z / (1 + |z|)``: a smooth step from 0 to 1, ``s(0) = ½``, slope ¼ at 0.

    Used for every gate (R rise) instead of the logistic function: the same shape near the
    threshold, heavier tails, and one division instead of an exponential, which matters on
    an FPU-less microcontroller.
    """
    return 0.5 + 0.5 * z / (1.0 + jnp.abs(z))


def excess_step(z, z0):
    """``e(z; z₀) = max(s(z) − s(z₀), 0) / (1 − s(z₀))``: the smooth step :func:`smooth_step`
    with its value at ``z₀`` taken off and rescaled, so 0 at ``z₀`` and 1 as ``z → ∞``.

    The magnetic gates are ``s(k (r − r₀))`` of a deviation ``r ≥ 0``: at ``r = 0`` the plain
    step's heavy tail still gives ``s(−k r₀)`` (0.07–0.10 each for the shipped sharpness and
    thresholds, ≈ 0.26 for the three summed), which multiplied R of an undisturbed compass
    by 1 + G_m·0.26 ≈ 3.6. With ``z₀ = −k r₀`` the gate is 0 for a field exactly at its
    reference and R is ``mag_noise²/Δ`` as documented; near and above the threshold the
    shape is the plain step's (to within the factor ``1/(1 − s(z₀))`` ≤ 1.1).
    """
    f = smooth_step(z0)
    # times the reciprocal: for a constant z₀ the C folds it into one literal (no division)
    return jnp.maximum(smooth_step(z) - f, 0.0) * (1.0 / (1.0 - f))


def deviation_gate(r, k, r0):
    """A magnetic gate: ``e(k (r − r₀); −k r₀)`` of a deviation ``r ≥ 0`` with threshold
    ``r₀`` and sharpness ``k`` (:func:`excess_step`): 0 at ``r = 0``, ½-ish at the threshold,
    1 far beyond it."""
    return excess_step(k * (r - r0), -(k * r0))


def hermite_step(z):
    """``h(z) = u² (3 − 2u)``, ``u = clip((z + 1)/2, 0, 1)``: 0 for ``z ≤ −1``, 1 for ``z ≥ 1``.

    The rest detector needs exact zeros away from rest (a heavy tail would let the gyro
    bias follow real rotation); this cubic is C¹, cheap and exactly 0 or 1 outside ±1.
    """
    u = jnp.clip(0.5 * (z + 1.0), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def alpha(cutoff_hz, dt):
    """First-order low-pass gain ``α = 1 − exp(−2π f_c dt)`` (``y ← y + α (x − y)``)."""
    return 1.0 - jnp.exp(-TWO_PI * cutoff_hz * dt)


class Coeffs(eqx.Module):
    """Per-sample coefficients: they depend only on the parameters and ``dt``, so the
    driver computes them for a whole chunk at once, outside the time loop."""

    a_gyr: Float[Array, "..."]  # gyro low-pass α (the accelerometer's and magnetometer's run at the correction rate)


class CorrCoeffs(eqx.Module):
    """Coefficients of one correction, from the time ``Δ`` since the previous one."""

    e_h: Float[Array, "..."]  # step of the earth-frame 2nd-order low-pass, min(Δ, h_max), s
    e_w2: Float[Array, "..."]  # ω² h, 1/s
    e_z: Float[Array, "..."]  # 2 ζ ω h, -
    inv_dt: Float[Array, "..."]  # 1/Δ (inf at Δ = 0: zero Kalman gain)
    gam: Float[Array, "..."]  # Δ / mag_ref_tau clipped to [0, 1]


def earth_lp_constants(p):
    """``(ω², 2ζω, h_max)`` of the earth-frame 2nd-order low-pass (``ω = 2π f_c``, ``ζ`` the
    damping ratio; ``p`` unwrapped parameters): the step is limited to
    ``h_max = 1/(4 ω (1 + ζ))`` so the semi-implicit Euler update stays stable for any ``dt``
    (a no-op below 0.5 s at the default cut-off)."""
    p = p.unwrap()
    om = TWO_PI * p.acc_lp_earth_hz
    zeta = p.acc_lp_earth_damping
    return om * om, 2.0 * zeta * om, 0.25 / (om * (1.0 + zeta))


def coefficients(p, dt) -> Coeffs:
    """:class:`Coeffs` for time steps ``dt`` (any shape)."""
    p = p.unwrap()
    return Coeffs(alpha(p.lp_gyr_hz, jnp.asarray(dt)))


def correction_coefficients(p, delta) -> CorrCoeffs:
    """:class:`CorrCoeffs` for ``delta`` seconds since the previous correction (any shape)."""
    p = p.unwrap()
    delta = jnp.asarray(delta)
    inv_dt = jnp.where(delta > 0, 1.0 / jnp.where(delta > 0, delta, 1.0), jnp.inf)
    w2, z2, h_max = earth_lp_constants(p)
    h = jnp.minimum(delta, h_max)
    return CorrCoeffs(h, w2 * h, z2 * h, inv_dt.astype(delta.dtype), jnp.clip(delta / p.mag_ref_tau, 0.0, 1.0))


# ------------------------------------------------------------------ 3-vectors, written out
def norm3(v):
    """``‖v‖`` of a 3-vector (+1e-12 under the root)."""
    return jnp.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + 1e-12)


def cross(a, b):
    """``a × b``."""
    return jnp.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def mv(rot, v):
    """``R v`` for a 3×3 ``rot``."""
    return jnp.stack([rot[i, 0] * v[0] + rot[i, 1] * v[1] + rot[i, 2] * v[2] for i in range(3)])


def mtv(rot, v):
    """``Rᵀ v`` for a 3×3 ``rot``."""
    return jnp.stack([rot[0, i] * v[0] + rot[1, i] * v[1] + rot[2, i] * v[2] for i in range(3)])


def tilt_vec(tx, ty, v):
    """``v + θ × v`` for the horizontal tilt correction ``θ = (tx, ty, 0)``: an earth-frame
    vector seen after the correction, to first order in the (per-sample, < 1e-2 rad) angle."""
    return jnp.stack([v[0] + ty * v[2], v[1] - tx * v[2], v[2] + tx * v[1] - ty * v[0]])


def limit_angle(r):
    """``r`` scaled down to at most 1 rad (``r / ‖r‖`` where ``‖r‖² > 1``): a no-op for any
    real sensor; it keeps the Taylor exponential bounded for absurd inputs."""
    a2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    big = a2 > 1.0
    return r * jnp.where(big, 1.0 / jnp.sqrt(jnp.where(big, a2, 1.0)), 1.0)


def renormalize(q):
    """``q (3 − ‖q‖²)/2``: one Newton step towards unit norm, for a quaternion within ~1e-4
    of unit; leaves an error ~1.5 ε² of ε = ‖q‖² − 1 (cheaper than a root and a division)."""
    n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
    return q * (1.5 - 0.5 * n2)
