"""Propagation: the part of the step that runs at every sample.

With ``ω`` the low-passed, calibrated gyro and ``b`` the bias estimate::

    r = limit₁((ω − b) h dt),   q_p = q ⊗ exp(r)          (4th-order Taylor exponential)
    h = 1 − rest_hold · w                                  (w: rest weight, 1 = at rest)

``q_p`` is not normalised here (it stays within 1e-9 of unit; a correction normalises it,
otherwise one Newton step ``q_p (3 − ‖q_p‖²)/2`` does). The rest weight's gyro factor
comes from this sample, ``w_g = h₃(10 (1 − ‖ω − b‖ / ω_rest))``; its accelerometer factor
from the last correction. Gyro low-pass: ``y ← y + α (x − y)``, ``α = 1 − exp(−2π f_c dt)``
(the first sample initialises it).

It also accumulates the interval sums of the multi-rate correction: with the rotation
since the last correction ``φ_k = Σ_{j≤k} r_j``::

    S_a = Σ a_k,   S_x = Σ φ_k × a_k,   ā = (S_a + (S_x − φ_n × S_a)) / n

the interval mean of the accelerometer in the body frame of the current sample (sample k
seen in frame n is ``a_k − (φ_n − φ_k) × a_k`` to first order): a box filter with no
aliasing of vibration near multiples of the correction rate and without the lag of a
plain mean (``ā = a`` when ``n = 1``).

The magnetometer enters the same way, as its interval mean, with two plain sums per
sample instead of a cross product (six additions: the firmware's per-sample cost), the
field's own change within the interval taken as small (``Σ φ_k × m_k ≈ (Σ φ_k) × m̄``,
exact to first order in the interval's rotation)::

    S_m = Σ m_k,   S_φ = Σ φ_k,   m̄ = S_m/n − (φ_n − S_φ/n) × S_m/n

(the error is the covariance of ``φ_k`` and ``m_k`` within the interval, second order; for
the accelerometer, whose motion part changes within an interval, the same shortcut costs
0.1° of BROAD 9D and 0.05° of 6D, so it keeps ``S_x``). The heading update then sees
the mean of every sample, not one sample in ``n``: its noise variance is the per-sample
variance over ``n``, i.e. ``σ_m²/Δ`` for a white-noise density, as ``R_ψ`` assumes at any
sample rate; with the current sample alone it would be the per-sample variance at every
rate (measured: the simulated dipole passes at 300 Hz, ``n = 12``, heading 2.5× VQF
online's with one sample, 1.8× with the mean).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from acs_jax.calibration.model import Correction, correct_gyr
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.ops import REST_SHARPNESS, Coeffs, cross, hermite_step, limit_angle, norm3
from acs_jax.filter.params import FilterParams
from acs_jax.filter.state import Interval, State
from acs_jax.rotation import quat_exp_small, quat_mul

__all__ = ["Propagated", "propagate", "interval_mean"]


class Propagated(eqx.Module):
    """What the propagation hands to the corrections and to the next state."""

    q_p: Float[Array, "4"]  # propagated attitude (unnormalised, |q_p| = 1 ± 1e-9)
    lp_gyr: Float[Array, "3"]  # new gyro low-pass state, rad/s
    gyr: Float[Array, "3"]  # low-passed, calibrated gyro, rad/s
    rest_gyr: Float[Array, ""]  # gyro factor of the rest weight, [0, 1]
    since: Interval  # interval sums including this sample


def propagate(p: FilterParams, state: State, x: Inputs, c: Coeffs, corr: Correction | None, acc_clip=None,
              gyr_clip=None, mag_clip=None, started: bool = False) -> Propagated:
    """Gyro low-pass, calibration, attitude propagation and interval sums for one sample.
    ``p`` unwrapped parameters, ``x`` a saturated sample, ``c`` its coefficients,
    ``acc_clip``/``gyr_clip``/``mag_clip`` whether its readings are clipped (None: no range known);
    ``started=True`` (static) promises that ``state`` has seen a sample (no first-sample
    initialisation of the low-pass is traced)."""
    lp_gyr = state.lp.gyr + c.a_gyr * (x.gyr - state.lp.gyr)
    if not started:
        lp_gyr = jnp.where(~state.started, x.gyr, lp_gyr)
    gyr = lp_gyr if corr is None else correct_gyr(corr, lp_gyr, x.temp)
    omega = gyr - state.att.bias
    rest_gyr = hermite_step(REST_SHARPNESS * (1.0 - norm3(omega) / p.rest_gyr_threshold))
    hold = 1.0 - jnp.clip(p.rest_hold, 0.0, 1.0) * (rest_gyr * state.since.rest_acc)  # 1 unless rest_hold > 0 and at rest
    r_step = limit_angle(omega * (hold * x.dt))
    q_p = quat_mul(state.att.q, quat_exp_small(r_step))

    s = state.since
    n = s.n + 1.0  # samples in this interval (fewer right after alignment)
    phi = s.phi + r_step
    acc_sum = s.acc_sum + x.acc
    acc_x = s.acc_x + cross(phi, x.acc)
    mag_sum = s.mag_sum + x.mag
    phi_sum = s.phi_sum + phi
    def flag(old, new):
        return old if new is None else jnp.maximum(old, new.astype(old.dtype))

    since = Interval(n=n, dt=s.dt + x.dt, phi=phi, acc_sum=acc_sum, acc_x=acc_x, mag_sum=mag_sum, phi_sum=phi_sum,
                     rest_acc=s.rest_acc,
                     acc_clip=flag(s.acc_clip, acc_clip), gyr_clip=flag(s.gyr_clip, gyr_clip),
                     mag_clip=flag(s.mag_clip, mag_clip))
    return Propagated(q_p=q_p, lp_gyr=lp_gyr, gyr=gyr, rest_gyr=rest_gyr, since=since)


def interval_mean(since: Interval) -> Float[Array, "3"]:
    """``ā = (S_a + (S_x − φ_n × S_a)) / n``: the rotation-compensated interval mean of the
    accelerometer in the frame of the interval's last sample, m/s² (computed only where a
    correction or the alignment reads it; for an interval of one sample it is that sample
    exactly: ``S_x`` and ``φ × S_a`` are then the same product)."""
    return (since.acc_sum + (since.acc_x - cross(since.phi, since.acc_sum))) * (1.0 / since.n)


def mag_interval_mean(since: Interval) -> Float[Array, "3"]:
    """``m̄ = S_m/n − (φ_n − S_φ/n) × S_m/n``: the magnetometer's interval mean in the frame
    of the interval's last sample, µT (the module docstring; computed only where a correction
    or the alignment reads it; for one sample it is that sample exactly: ``φ_n − S_φ/1 = 0``)."""
    inv_n = 1.0 / since.n
    m_bar = since.mag_sum * inv_n
    return m_bar - cross(since.phi - since.phi_sum * inv_n, m_bar)
