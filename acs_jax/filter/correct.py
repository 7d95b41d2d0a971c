"""Corrections: what runs on every ``correct_every``-th sample, for the time ``Δ`` since the
previous correction (``Δ = dt`` when correcting at every sample; noise figures are
densities, so the filter behaves alike for any schedule).

**Measurements.** The accelerometer and magnetometer interval means ``ā``, ``m̄``
(:mod:`acs_jax.filter.propagate`) are low-passed at the correction rate (``α = 1 − exp(−2π f_c Δ)``) and calibrated
(:func:`measure`).

**Prediction.** Tilt and heading variances grow by ``σ_g² Δ`` (``σ_g`` = ``gyr_noise``), the
bias variance by ``σ_b² Δ``. ``R = R(q_p)`` serves both updates and the bias feedback.

**Roll/pitch** (:func:`tilt_update`; a scalar-covariance Kalman filter on the 2-D tilt
error, isotropic in the horizontal plane so its 2×2 covariance stays ``p_t I``): the
specific force is taken to the earth frame and low-passed there by a 2nd-order filter
(cut-off ω/2π = ``acc_lp_earth_hz``, damping ζ; motion acceleration averages out while the
gravity direction does not move), semi-implicit Euler with step ``h = min(Δ, h_max)``::

    v ← v + h (ω² (R f − ā_e) − 2ζω v),   ā_e ← ā_e + h v,   u = ā_e / ‖ā_e‖
    δ = u × e_z = (u_y, −u_x, 0)                        (sine of the tilt error)
    d = | ‖f‖ − g |,   R_t = σ_a²/Δ · (1 + G_a · s(k_a (d − d_a))),   s(z) = ½ + ½ z/(1 + |z|)
    K = p_t / (p_t + R_t),   θ_t = K δ,   p_t ← (1 − K) p_t

(VQF low-passes in an almost-inertial frame with a 2nd-order Butterworth filter, Laidig &
Seel 2023.) ``ā_e`` and ``v`` are turned with the correction (``x ← x + θ_t × x``).

**Heading** (:func:`heading_update`; scalar Kalman filter): ``m_e = R m + θ_t × R m`` (the
field after the tilt correction); the heading error turns its horizontal part onto north
(+y), ``δψ = m_e,x / ‖(m_e,x, m_e,y)‖``. Disturbance from the norm and the dip,
``r_n = |‖m‖/n_ref − 1|``, ``r_d = |sin dip − s_ref|``, ``sin dip = −m_e,z/‖m‖``::

    R_ψ = σ_m²/Δ · (1 + G_m · (e(k_n (r_n − n_0); −k_n n_0) + e(k_d (r_d − d_0); −k_d d_0) + g_i))
    e(z; z₀) = (s(z) − s(z₀)) / (1 − s(z₀))     (ops.excess_step: 0 for a field at its reference)

and the references follow undisturbed readings with time constant ``mag_ref_tau``.

**Both corrections in one product**, then the step's only normalisation:
``q ← normalize(exp(θ) ⊗ q_p)``, ``θ = (θ_t,x, θ_t,y, K_ψ δψ)``.

**Gyro bias** (:func:`bias_update`): at rest (weight ``w`` from ‖ω − b‖ and ``d``, each through
a cubic step exactly 0 beyond 1.1× its threshold) a scalar Kalman update towards the
measured rate, gain ``w p_b / (p_b + σ_r²/Δ)``; in motion an integral term
``b ← b − k_b Rᵀ θ_b`` with ``θ_b = (θ_t,x, θ_t,y, (1 − min(gate_ψ, 1)) θ_ψ)``: the heading
correction feeds the bias only as far as the field is trusted.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from acs_jax.calibration.model import Correction, correct_acc, correct_mag
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.ops import REST_SHARPNESS, alpha, correction_coefficients, deviation_gate, hermite_step, mtv, mv, norm3, smooth_step, tilt_vec
from acs_jax.filter.params import FilterParams
from acs_jax.filter.propagate import Propagated, interval_mean, mag_interval_mean
from acs_jax.filter.state import Attitude, Gates, LowPass, MagRefs, State
from acs_jax.rotation import quat_exp_small, quat_mul, quat_normalize, quat_to_matrix

__all__ = ["Measured", "measure", "hold_measurements", "TiltResult", "tilt_update", "HeadingResult", "heading_update",
           "bias_update", "correct"]


class Measured(eqx.Module):
    """Low-pass states and the calibrated accelerometer / magnetometer of this sample."""

    lp_acc: Float[Array, "3"]
    lp_mag: Float[Array, "3"]
    acc: Float[Array, "3"]  # m/s²
    mag: Float[Array, "3"]  # µT


def _calibrate(corr, lp_acc, lp_mag, temp) -> Measured:
    if corr is None:
        return Measured(lp_acc, lp_mag, lp_acc, lp_mag)
    return Measured(lp_acc, lp_mag, correct_acc(corr, lp_acc, temp), correct_mag(corr, lp_mag))


def measure(p: FilterParams, state: State, prop: Propagated, x: Inputs, corr: Correction | None,
            started: bool = False) -> Measured:
    """Accelerometer and magnetometer (interval means) low-passed at the correction rate and
    calibrated (the first sample initialises the low-passes; ``started=True``, static,
    promises that ``state`` has seen a sample)."""
    dt_c = prop.since.dt

    def lp(y, v, cutoff_hz):
        new = y + alpha(cutoff_hz, dt_c) * (v - y)
        return new if started else jnp.where(~state.started, v, new)

    return _calibrate(corr, lp(state.lp.acc, interval_mean(prop.since), p.lp_acc_hz),
                      lp(state.lp.mag, mag_interval_mean(prop.since), p.lp_mag_hz), x.temp)


def hold_measurements(state: State, prop: Propagated, x: Inputs, corr: Correction | None,
                      started: bool = False) -> Measured:
    """:func:`measure` between corrections of an aligned filter: only a first sample (a start
    from a given ``q0``) touches the low-passes; with ``started=True`` (static: ``state`` has
    seen a sample) they pass through untouched."""
    if started:
        return _calibrate(corr, state.lp.acc, state.lp.mag, x.temp)
    first = ~state.started  # (a first sample is an interval of one: its means are the sample, interval_mean)
    return _calibrate(corr, jnp.where(first, x.acc, state.lp.acc), jnp.where(first, x.mag, state.lp.mag), x.temp)


class TiltResult(eqx.Module):
    tx: Float[Array, ""]  # tilt correction angles about east and north, rad
    ty: Float[Array, ""]
    p_tilt: Float[Array, ""]
    acc_earth: Float[Array, "3"]
    acc_earth_rate: Float[Array, "3"]
    gate: Float[Array, ""]
    dev: Float[Array, ""]  # | ‖f‖ − g |, m/s²


def tilt_update(p: FilterParams, state: State, rot: Float[Array, "3 3"], acc: Float[Array, "3"], cc, p_tilt,
                skip=None, restart=None) -> TiltResult:
    """Roll/pitch Kalman update (module docstring); ``p_tilt`` the predicted variance;
    ``skip`` (traced bool or None) sets the gain to 0 (a clipped accelerometer); ``restart``
    (traced bool or None) restarts the earth-frame low-pass from this measurement (after a
    clipped gyro its history was seen through a wrong attitude)."""
    dev = jnp.abs(norm3(acc) - p.gravity)
    f_e = mv(rot, acc)
    ae0, ar0 = state.lp.acc_earth, state.lp.acc_earth_rate
    if restart is not None:
        ae0 = jnp.where(restart, f_e, ae0)
        ar0 = jnp.where(restart, 0.0, ar0)
    v_e = ar0 + (cc.e_w2 * (f_e - ae0) - cc.e_z * ar0)
    acc_earth = ae0 + cc.e_h * v_e
    inv_e = 1.0 / norm3(acc_earth)
    gate = smooth_step(p.acc_gate_sharpness * (dev - p.acc_gate_threshold))
    r_t = p.acc_noise**2 * cc.inv_dt * (1.0 + p.acc_gate_gain * gate)
    k_t = p_tilt / (p_tilt + r_t)
    if skip is not None:  # a clipped accelerometer sample in the interval: no tilt update
        k_t = jnp.where(skip, 0.0, k_t)
    tx = k_t * (acc_earth[1] * inv_e)
    ty = -k_t * (acc_earth[0] * inv_e)
    return TiltResult(tx=tx, ty=ty, p_tilt=(1.0 - k_t) * p_tilt, acc_earth=tilt_vec(tx, ty, acc_earth),
                      acc_earth_rate=tilt_vec(tx, ty, v_e), gate=gate, dev=dev)


class HeadingResult(eqx.Module):
    tz: Float[Array, ""]  # heading correction about up, rad
    p_yaw: Float[Array, ""]
    refs: MagRefs
    gate: Float[Array, ""]


def heading_update(p: FilterParams, state: State, rot: Float[Array, "3 3"], mag: Float[Array, "3"], tilt: TiltResult,
                   cc, p_yaw, dt_c, skip=None, trust_compass=None) -> HeadingResult:
    """Heading Kalman update with disturbance gating and a new-field time-out (module
    docstring); ``skip`` (traced bool or None) sets the gain to 0 and keeps the references
    (a clipped magnetometer); ``trust_compass`` (traced bool or None) turns the innovation gate
    off (a clipped gyro in the interval)."""
    m_e = tilt_vec(tilt.tx, tilt.ty, mv(rot, mag))
    delta_y = m_e[0] / jnp.sqrt(m_e[0] * m_e[0] + m_e[1] * m_e[1] + 1e-12)
    m_norm = norm3(mag)
    sdip = -m_e[2] / m_norm
    refs0 = state.mag_ref
    unset = refs0.norm <= 0.0  # started from q0: take the first reading as reference
    n_ref0 = jnp.where(unset, m_norm, refs0.norm)
    s_ref0 = jnp.where(unset, sdip, refs0.dip)
    c_unset = refs0.cand_norm <= 0.0
    c_n0 = jnp.where(c_unset, m_norm, refs0.cand_norm)
    c_d0 = jnp.where(c_unset, sdip, refs0.cand_dip)

    def field_gates(n_ref, s_ref):
        r_n = jnp.abs(m_norm / jnp.maximum(n_ref, 1e-6) - 1.0)
        r_d = jnp.abs(sdip - s_ref)
        return (deviation_gate(r_n, p.mag_norm_sharpness, p.mag_norm_threshold),
                deviation_gate(r_d, p.mag_dip_sharpness, p.mag_dip_threshold))

    g_n, g_d = field_gates(n_ref0, s_ref0)
    # heading innovation beyond 3 σ of the heading estimate: a field turned in the horizontal
    # plane (norm and dip unchanged) disagrees with the gyro-propagated heading
    g_i = deviation_gate(jnp.abs(delta_y), p.mag_innov_sharpness, p.mag_innov_threshold + 3.0 * jnp.sqrt(p_yaw))
    if trust_compass is not None:  # after a clipped gyro the propagated heading is the suspect one
        g_i = jnp.where(trust_compass, 0.0, g_i)
    # new-field time-out: while the field is disturbed but steady (the candidate, a short
    # low-pass of norm and dip, agrees with the reading) the timer runs; past mag_new_time the
    # field is accepted (gates released, references set to the candidate)
    c_n, c_d = field_gates(c_n0, c_d0)
    steady = 1.0 - jnp.minimum(c_n + c_d, 1.0)
    disturbed = jnp.minimum(g_n + g_d + g_i, 1.0)
    new_t = jnp.where(disturbed * steady > 0.5, refs0.new_t + dt_c, 0.0)  # runs while disturbed and steady, else 0
    accept = hermite_step(2.0 * jnp.clip(new_t / p.mag_new_time - 1.0, 0.0, 1.0) - 1.0)
    gate = (g_n + g_d + g_i) * (1.0 - accept)
    r_y = p.mag_noise**2 * cc.inv_dt * (1.0 + p.mag_gate_gain * gate)
    k_y = p_yaw / (p_yaw + r_y)
    gam = cc.gam * (1.0 - 0.5 * jnp.minimum(gate, 2.0))
    gc = jnp.clip(dt_c / p.mag_cand_tau, 0.0, 1.0)
    if skip is not None:
        k_y = jnp.where(skip, 0.0, k_y)
        gam = jnp.where(skip, 0.0, gam)
        gc = jnp.where(skip, 0.0, gc)
        accept = jnp.where(skip, 0.0, accept)
        new_t = jnp.where(skip, refs0.new_t, new_t)
    n_ref = n_ref0 + gam * (m_norm - n_ref0)
    s_ref = s_ref0 + gam * (sdip - s_ref0)
    refs = MagRefs(norm=n_ref + accept * (c_n0 - n_ref), dip=s_ref + accept * (c_d0 - s_ref),
                   cand_norm=c_n0 + gc * (m_norm - c_n0), cand_dip=c_d0 + gc * (sdip - c_d0), new_t=new_t)
    return HeadingResult(tz=k_y * delta_y, p_yaw=(1.0 - k_y) * p_yaw, refs=refs, gate=gate)


def bias_update(p: FilterParams, state: State, gyr, rest, rot, theta, cc, p_bias):
    """``(b, p_b)`` after the rest-phase Kalman update and the motion-phase integral term."""
    r_b = p.bias_rest_noise**2 * cc.inv_dt
    k_b = rest * p_bias / (p_bias + r_b)
    bias = state.att.bias + k_b * (gyr - state.att.bias) - p.bias_motion_gain * mtv(rot, theta)
    return bias, (1.0 - k_b) * p_bias


def correct(p: FilterParams, state: State, prop: Propagated, m: Measured, use_mag: bool, acc_clip_known: bool = False,
            mag_clip=None, gyr_clip_known: bool = False):
    """One correction: ``(Attitude, LowPass, MagRefs, Gates, rest_acc)`` after it.
    ``acc_clip_known`` (static): the interval's clipped flag counts; ``mag_clip`` (traced bool
    or None): a magnetometer sample of the interval is clipped (its mean is then skipped)."""
    dt_c = prop.since.dt
    dev = jnp.abs(norm3(m.acc) - p.gravity)
    rest_acc = hermite_step(REST_SHARPNESS * (1.0 - dev / p.rest_acc_threshold))
    rest = prop.rest_gyr * rest_acc
    # materialise q_p and R(q_p) once: XLA would otherwise recompute them inside every
    # consumer fusion (measured on CPU: 1.7x slower kernel); a no-op for values and gradients
    q_p, rot = jax.lax.optimization_barrier((prop.q_p, quat_to_matrix(prop.q_p)))
    cc = correction_coefficients(p, dt_c)
    gq = p.gyr_noise**2 * dt_c
    skip_t = (prop.since.acc_clip > 0) if acc_clip_known else None
    if skip_t is not None:
        rest_acc = jnp.where(skip_t, 0.0, rest_acc)
        rest = prop.rest_gyr * rest_acc
    restart = (prop.since.gyr_clip > 0) if gyr_clip_known else None
    tilt = tilt_update(p, state, rot, m.acc, cc, state.att.p_tilt + gq, skip_t, restart)
    if use_mag:
        head = heading_update(p, state, rot, m.mag, tilt, cc, state.att.p_yaw + gq, dt_c, mag_clip, restart)
        tz, p_yaw, refs, mag_gate = head.tz, head.p_yaw, head.refs, head.gate
    else:
        tz = jnp.zeros_like(tilt.tx)
        p_yaw, refs, mag_gate = state.att.p_yaw + gq, state.mag_ref, jnp.zeros_like(tilt.tx)
    theta = jnp.stack([tilt.tx, tilt.ty, tz])
    q_c = quat_normalize(quat_mul(quat_exp_small(theta), q_p))
    # the bias feedback takes the heading correction only as far as the field is trusted: a
    # disturbed compass would otherwise wind its error into the gyro bias (and so the tilt)
    theta_b = jnp.stack([tilt.tx, tilt.ty, tz * (1.0 - jnp.minimum(mag_gate, 1.0))]) if use_mag else theta
    bias, p_bias = bias_update(p, state, prop.gyr, rest, rot, theta_b, cc, state.att.p_bias + p.bias_noise**2 * dt_c)
    dtype = dt_c.dtype
    att = Attitude(q=q_c, p_tilt=tilt.p_tilt, p_yaw=p_yaw, bias=bias, p_bias=p_bias)
    lp = LowPass(gyr=prop.lp_gyr, acc=m.lp_acc, mag=m.lp_mag, acc_earth=tilt.acc_earth, acc_earth_rate=tilt.acc_earth_rate)
    gates = Gates(acc=tilt.gate.astype(dtype), mag=jnp.asarray(mag_gate, dtype))
    return att, lp, refs, gates, rest_acc.astype(dtype)
