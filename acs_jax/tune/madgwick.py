"""Madgwick's gradient-descent AHRS (Madgwick, Harrison, Vaidyanathan, ICORR 2011) in JAX:
one parameter β, quaternion body→ENU, 9D (with magnetometer) and 6D; a tuning baseline.

With ``q`` body→ENU (``v_e = R(q) v_b``), the gyro propagates ``q̇_ω = ½ q ⊗ (0, ω)``.
The accelerometer objective compares the predicted and measured up direction in the body
frame, ``f_a(q) = R(q)ᵀ e_z − â`` (``â = f/‖f‖``, the specific force reads +g up at rest);
the magnetometer objective ``f_m(q) = R(q)ᵀ b − m̂`` with the earth-frame reference
``b = (0, √(h_x² + h_y²), h_z)`` (north = +y in ENU) from ``h = R(q) m̂`` (the paper's
magnetic-distortion compensation, so the compass corrects heading only). The correction
is a normalised gradient step on ``½‖f‖²``::

    ∇f = J(q)ᵀ f(q)  (computed by autodiff),   q̇ = q̇_ω − β ∇f / ‖∇f‖,
    q ← normalise(q + q̇ Δt)

β (rad/s) trades gyro integration (small β) against the accelerometer/magnetometer
(large β). The filter starts from the coarse alignment of the first sample.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from acs_jax.filter.alignment import align_quat
from acs_jax.params import ParamSet, ParamValue, Spec
from acs_jax.rotation import quat_mul, quat_normalize, quat_rotate, quat_rotate_inv, safe_norm

__all__ = ["MadgwickParams", "MadgwickState", "MadgwickOutput", "madgwick_init", "madgwick_step", "madgwick_run"]


class MadgwickParams(ParamSet):
    """Madgwick's single gain (stored as log β)."""

    SPECS = (Spec("beta", "rad/s", 0.1, "gradient-step gain: higher trusts accelerometer/magnetometer more, lower the gyro"),)
    SECTION = "madgwick"

    beta: ParamValue


class MadgwickState(eqx.Module):
    q: jax.Array
    started: jax.Array


class MadgwickOutput(eqx.Module):
    q: jax.Array


def madgwick_init(params: MadgwickParams, q0=None) -> MadgwickState:
    dt_ = params.dtype
    q = jnp.asarray([1.0, 0, 0, 0], dt_) if q0 is None else quat_normalize(jnp.asarray(q0, dt_))
    return MadgwickState(q=q, started=jnp.asarray(q0 is not None))


def _unit(v):
    return v / jnp.maximum(safe_norm(v), 1e-12)[..., None]


def _objective(q, a, m, use_mag: bool):
    qn = q / jnp.sqrt(jnp.sum(q * q))
    up = jnp.asarray([0.0, 0.0, 1.0], q.dtype)
    f = quat_rotate_inv(qn, up) - a
    out = 0.5 * jnp.sum(f * f)
    if use_mag:
        h = jax.lax.stop_gradient(quat_rotate(qn, m))
        b = jnp.stack([jnp.zeros_like(h[0]), jnp.sqrt(h[0] ** 2 + h[1] ** 2 + 1e-12), h[2]])
        fm = quat_rotate_inv(qn, b) - m
        out = out + 0.5 * jnp.sum(fm * fm)
    return out


def madgwick_step(params: MadgwickParams, state: MadgwickState, sample, calib=None, use_mag: bool = True):
    """One sample (``sample``: an :class:`acs_jax.filter.Inputs` step); ``calib`` is unused."""
    del calib
    dt = sample.dt
    a = _unit(sample.acc)
    m = _unit(sample.mag)
    q = state.q
    q_dot = 0.5 * quat_mul(q, jnp.concatenate([jnp.zeros(1, q.dtype), sample.gyr]))
    g = jax.grad(_objective)(q, a, m, use_mag)
    # the gradient w.r.t. the normalised q (tangent part)
    g = g - jnp.sum(g * q) * q
    g = g / jnp.maximum(safe_norm(g), 1e-12)
    q_new = quat_normalize(q + (q_dot - params.value("beta") * g) * dt)
    q_first = align_quat(sample.acc, sample.mag if use_mag else None)
    q_new = jnp.where(state.started, q_new, q_first)
    q_new = jnp.where(sample.valid, q_new, q)
    started = state.started | sample.valid
    return MadgwickState(q=q_new, started=started), MadgwickOutput(q=q_new)


@jax.jit
def _run9(params, inputs):
    return jax.lax.scan(lambda s, x: madgwick_step(params, s, x, None, True), madgwick_init(params), inputs)[1].q


@jax.jit
def _run6(params, inputs):
    return jax.lax.scan(lambda s, x: madgwick_step(params, s, x, None, False), madgwick_init(params), inputs)[1].q


def madgwick_run(params: MadgwickParams, inputs, use_mag: bool = True):
    """Quaternions (T, 4) body→ENU of one recording (jit-compiled)."""
    return (_run9 if use_mag else _run6)(params, inputs)
