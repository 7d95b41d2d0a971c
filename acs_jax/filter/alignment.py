"""Coarse alignment (docs/PAPER.md §4): roll/pitch from gravity, yaw from the magnetometer.

With the body→ENU rotation ``R = Rz(ψ) Ry(θ) Rx(φ)`` and an accelerometer that reads
``f = Rᵀ (0, 0, g)`` at rest (specific force, +g *up*)::

    f = g (−sin θ, sin φ cos θ, cos φ cos θ)
    φ = atan2(f_y, f_z)                    (paper eq. 4, in this axis convention)
    θ = atan2(−f_x, √(f_y² + f_z²))        (paper eq. 5)

Yaw: the magnetometer is levelled, ``m_l = Ry(θ) Rx(φ) m``, and the heading that turns
its horizontal part onto north (+y in ENU) is ``ψ = atan2(m_l,x, m_l,y)``. Without a
magnetometer ``ψ = 0``.

:func:`align_quat` builds the same rotation without trigonometry (TRIAD): with the body-frame
up ``u = f/‖f‖``, east ``e = normalize(m × u)`` (without a magnetometer: the body x axis made
horizontal, ``e = normalize(x̂ − u_x u)``, which is the yaw = 0 of the angles above) and north
``n = u × e``, the body→ENU matrix has rows ``e, n, u``. It is what the filter step (and the
firmware) computes every sample during alignment; :func:`align_rpy` is the reference.

The paper discards a settling period (140 samples at 50 Hz) and averages the next 10
samples; :func:`coarse_alignment` takes both durations in seconds. The filter step's
alignment (:func:`align_update`) also takes the window's mean gyro rate as a measurement of
the gyro bias: the window is static by the same assumption that gives roll and pitch.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from acs_jax.filter.state import AlignSums, Attitude, Gates, LowPass, MagRefs, State, zeros_interval
from acs_jax.rotation import matrix_to_quat, quat_from_rpy, quat_rotate, safe_atan2, safe_norm

__all__ = ["align_quat", "align_rpy", "coarse_alignment", "alignment_window", "align_update"]


def align_rpy(acc: Float[Array, "... 3"], mag: Float[Array, "... 3"] | None = None) -> Float[Array, "... 3"]:
    """``(roll, pitch, yaw)`` in rad from a static specific force and magnetic field."""
    fx, fy, fz = acc[..., 0], acc[..., 1], acc[..., 2]
    roll = safe_atan2(fy, fz)
    pitch = safe_atan2(-fx, safe_norm(jnp.stack([fy, fz], -1)))
    if mag is None:
        yaw = jnp.zeros_like(roll)
    else:
        mx, my, mz = mag[..., 0], mag[..., 1], mag[..., 2]
        cr, sr = jnp.cos(roll), jnp.sin(roll)
        cp, sp = jnp.cos(pitch), jnp.sin(pitch)
        # Rx(φ) m, then Ry(θ) of that
        y1 = cr * my - sr * mz
        z1 = sr * my + cr * mz
        lx = cp * mx + sp * z1
        ly = y1
        yaw = safe_atan2(lx, ly)
    return jnp.stack([roll, pitch, yaw], axis=-1)


def _unit(v, eps=1e-20):
    n2 = jnp.sum(v * v, axis=-1, keepdims=True)
    return v / jnp.sqrt(jnp.maximum(n2, eps))


def align_quat(acc: Float[Array, "... 3"], mag: Float[Array, "... 3"] | None = None) -> Float[Array, "... 4"]:
    """Body→ENU quaternion of :func:`align_rpy`, computed trig-free (TRIAD, module docstring).

    Degenerate inputs stay finite: a zero accelerometer reads as level; a magnetometer
    parallel to gravity (or zero) falls back to yaw = 0.
    """
    up = _unit(acc)
    up = jnp.where(jnp.sum(acc * acc, -1, keepdims=True) > 1e-20, up, jnp.asarray([0.0, 0.0, 1.0], acc.dtype))
    x = jnp.zeros_like(up).at[..., 0].set(1.0)
    e0 = x - up[..., :1] * up
    # pitch ±90°: body x is vertical, use the body y axis to define the heading instead
    y = jnp.zeros_like(up).at[..., 1].set(1.0)
    e_alt = jnp.cross(y, up)
    e6 = jnp.where(jnp.sum(e0 * e0, -1, keepdims=True) > 1e-12, e0, e_alt)
    if mag is not None:
        e9 = jnp.cross(mag, up)
        e = jnp.where(jnp.sum(e9 * e9, -1, keepdims=True) > 1e-12 * jnp.maximum(jnp.sum(mag * mag, -1, keepdims=True), 1e-30), e9, e6)
    else:
        e = e6
    e = _unit(e)
    n = jnp.cross(up, e)
    m = jnp.stack([e, n, up], axis=-2)
    return matrix_to_quat(m)


def alignment_window(t_rel, settle_s, avg_s):
    """Boolean mask of the samples averaged: ``settle_s ≤ t_rel < settle_s + avg_s``."""
    return (t_rel >= settle_s) & (t_rel < settle_s + avg_s)


def coarse_alignment(
    t: Float[Array, "T"],
    acc: Float[Array, "T 3"],
    mag: Float[Array, "T 3"] | None = None,
    settle_s: float = 2.8,
    avg_s: float = 0.2,
) -> Float[Array, "4"]:
    """The paper's coarse alignment over a whole (static) start of a recording.

    Discards ``t − t[0] < settle_s``, averages ``acc`` (and ``mag``) over the next
    ``avg_s`` seconds and returns the body→ENU quaternion.
    """
    t_rel = t - t[0]
    w = alignment_window(t_rel, settle_s, avg_s).astype(acc.dtype)
    n = jnp.maximum(jnp.sum(w), 1.0)
    a = jnp.sum(acc * w[:, None], axis=0) / n
    m = None if mag is None else jnp.sum(mag * w[:, None], axis=0) / n
    return align_quat(a, m)


# ----------------------------------------------------------------- the step's alignment part
def _mag_refs(q, m):
    """Field norm (µT) and sin(dip) of ``m`` seen through attitude ``q``."""
    me = quat_rotate(q, m)
    n = jnp.sqrt(jnp.sum(m * m) + 1e-12)
    return n, -me[2] / n


def align_update(p, state, prop, meas, t_new, phase, use_mag: bool):
    """The filter step while coarse alignment runs (``p`` unwrapped parameters).

    Until ``align_settle_s + align_avg_s`` seconds have passed, the corrected accelerometer
    (and magnetometer) are summed from ``align_settle_s`` on; the output is the alignment
    of the running means (of the current sample before averaging begins). When the time
    is up the state is set from the means: ``q`` by :func:`align_quat`, the earth-frame
    specific force and the magnetic references seen through it, the variances to their
    initial values, and the gyro bias from the mean rate ``ω̄`` of the same static window
    (one scalar Kalman update per axis, the prior ``b, p_b`` = 0, ``init_bias_std²``)::

        r₀ = σ_g² / T,   K = p_b / (p_b + r₀),   b ← b + K (ω̄ − b),   p_b ← (1 − K) p_b

    (``σ_g`` = ``gyr_noise``, ``T`` the time since ``align_settle_s``): a MEMS gyro's turn-on
    bias of several °/s is then known before the first motion, where the rest-phase update
    would never see it (its rest test is on ``‖ω − b‖``). Returns the new
    :class:`~acs_jax.filter.state.State`.
    """
    w_avg = (t_new >= p.align_settle_s).astype(t_new.dtype)
    sums = AlignSums(acc=state.align.acc + w_avg * meas.acc, mag=state.align.mag + w_avg * meas.mag,
                     n=state.align.n + w_avg, gyr=state.align.gyr + w_avg * prop.gyr)
    done_now = (t_new >= p.align_settle_s + p.align_avg_s) & (sums.n > 0)
    have = sums.n > 0
    inv_n = 1.0 / jnp.maximum(sums.n, 1.0)
    a_mean = jnp.where(have, sums.acc * inv_n, meas.acc)
    m_mean = jnp.where(have, sums.mag * inv_n, meas.mag)
    q_align = align_quat(a_mean, m_mean if use_mag else None)
    lp = LowPass(gyr=prop.lp_gyr, acc=meas.lp_acc, mag=meas.lp_mag, acc_earth=state.lp.acc_earth,
                 acc_earth_rate=state.lp.acc_earth_rate)
    true = jnp.asarray(True)

    # still aligning: only the attitude output, the low-passes and the sums move
    aligning = State(att=Attitude(q=q_align, p_tilt=state.att.p_tilt, p_yaw=state.att.p_yaw, bias=state.att.bias,
                                  p_bias=state.att.p_bias),
                     lp=lp, mag_ref=state.mag_ref, since=state.since, gates=state.gates, align=sums, t=t_new,
                     phase=phase, aligned=jnp.asarray(False), started=true)
    # alignment done: attitude from the averages, references seen through it
    n_ref, s_ref = _mag_refs(q_align, m_mean)
    zero = jnp.zeros_like(t_new)
    # start-up gyro bias: the window is static (as the accelerometer's alignment assumes), so its
    # mean rate is one Kalman measurement of the bias with variance σ_g² / T (T the window's time)
    g_mean = sums.gyr * inv_n
    r0 = p.gyr_noise**2 / jnp.maximum(t_new - p.align_settle_s, 1e-6)
    k0 = state.att.p_bias / (state.att.p_bias + r0)
    bias0 = state.att.bias + k0 * (g_mean - state.att.bias)
    p_bias0 = (1.0 - k0) * state.att.p_bias
    just = State(att=Attitude(q=q_align, p_tilt=p.init_tilt_std**2, p_yaw=p.init_yaw_std**2,
                              bias=bias0, p_bias=p_bias0),
                 lp=LowPass(gyr=prop.lp_gyr, acc=meas.lp_acc, mag=meas.lp_mag, acc_earth=quat_rotate(q_align, a_mean),
                            acc_earth_rate=jnp.zeros_like(a_mean)),
                 mag_ref=MagRefs(norm=n_ref, dip=s_ref, cand_norm=n_ref, cand_dip=s_ref, new_t=zero), since=zeros_interval(zero), gates=Gates(acc=zero, mag=zero),
                 align=sums, t=t_new, phase=phase, aligned=true, started=true)
    return jax.tree.map(lambda a, b: jnp.where(done_now, a, b), just, aligning)
