"""One filter step: ``step(params, config, state, sample) -> (state, out)``, composed of named parts.

One step, in the paper's order (docs/PAPER.md §2, §4, §5)::

    low-pass  →  temperature + calibration correction  →  coarse alignment (start-up)
              →  gyro propagation  →  roll/pitch Kalman update (accelerometer)
              →  yaw Kalman update (magnetometer)  →  gyro-bias update

Notation: ``q`` body→ENU quaternion, ``R(q)`` its matrix, ``dt`` the sample's time step.

**Parts** (each with its maths in its own module): :func:`~acs_jax.filter.propagate.propagate`
(every sample), :func:`~acs_jax.filter.correct.measure` and :func:`~acs_jax.filter.correct.correct`
(tilt, heading, bias; on correction samples), :func:`~acs_jax.filter.alignment.align_update` (start-up).
The step branches on the schedule with ``lax.cond`` (under ``vmap`` with per-lane clocks
it becomes a select; the driver, :mod:`acs_jax.filter.scan`, branches once for lanes that
share a clock), and on ``state.aligned``.

**Multi-rate** (``FilterConfig.correct_every`` = N): the gyro path (low-pass, calibration, propagation)
runs at every sample; the accelerometer and magnetometer paths (their low-passes and
calibration), the rest detector, both Kalman updates and the bias update run on every N-th
sample (a clock from the first sample, wrapping at N; the first interval after alignment
may be shorter; while aligning they run at every sample), for the time ``Δ`` since the
previous correction (``Δ = dt`` when N = 1, which is the per-sample filter exactly). Lanes
started together share the clock, so batch kernels branch once per step for all of them. Because noise
figures are densities (``σ² Δ``, ``σ²/Δ``) the filter behaves alike for any N; on a
microcontroller it costs the propagation per sample plus one correction per N samples.
Between corrections ``q ← q_p (3 − ‖q_p‖²)/2`` (one Newton step to unit norm).

The accelerometer enters as the **interval mean in the body frame of the correction
sample** (a box filter: no aliasing of vibration near multiples of the correction rate into
the earth-frame low-pass)::

    φ_k = Σ_{j≤k} r_j,   S_a = Σ a_k,   S_x = Σ φ_k × a_k,   ā = (S_a + (S_x − φ_n × S_a)) / n

(sample ``k`` seen in the frame of sample ``n`` is ``a_k − (φ_n − φ_k) × a_k`` to first order;
``r_j`` the propagation angles below). The magnetometer enters as its interval mean too,
``m̄ = S_m/n − (φ_n − S_φ/n) × S_m/n`` (``S_m = Σ m_k``, ``S_φ = Σ φ_k``;
:mod:`acs_jax.filter.propagate`), so the heading update's noise is
``σ_m²/Δ`` at any sample rate. Both low-passes run at the correction rate,
``α = 1 − exp(−2π f_c Δ)``.

**Low-pass** (per channel, cut-off ``f_c``): ``y ← y + α (x − y)``, ``α = 1 − exp(−2π f_c dt)``.

**Propagation**: ``q_p = q ⊗ exp(r)``, ``r = (ω − b) h dt``, ``h = 1 − rest_hold · w`` with
the rest weight ``w`` (its gyro factor from this sample, its accelerometer factor from the
last correction; ``h = 1`` by default) (4th-order Taylor
exponential, the angle limited to 1 rad per step; ``q_p`` is not normalised: it is within
1e-9 of unit). ``R = R(q_p)`` serves both updates and the bias feedback.
At a correction, tilt and heading variances grow by ``σ_g² Δ`` (``σ_g`` = ``gyr_noise``);
the bias variance by ``σ_b² Δ``.

**Roll/pitch update** (a scalar-covariance Kalman filter on the 2-D tilt error, isotropic
in the horizontal plane so its 2×2 covariance stays ``p_t I``): the specific force is
taken to the earth frame (``R f``) and low-passed there by a 2nd-order filter (cut-off
``acc_lp_earth_hz`` = ω/2π, damping ``ζ`` = ``acc_lp_earth_damping``; motion acceleration
averages out while the gravity direction does not move), semi-implicit Euler with step
``h = min(Δ, h_max)``::

    v ← v + h (ω² (R f − ā_e) − 2ζω v),   ā_e ← ā_e + h v

and ``u = ā_e / ‖ā_e‖``. (VQF low-passes in an almost-inertial frame with a 2nd-order
Butterworth filter, Laidig & Seel 2023; tuned on BROAD this filter prefers ζ ≈ 0.4.) The tilt
error is the rotation that takes ``u`` to up, ``δ = u × e_z = (u_y, −u_x, 0)`` (its norm is
the sine of the tilt error). The measurement variance rises when the accelerometer norm
leaves ``g``::

    d = | ‖f‖ − g |,   R_t = σ_a²/Δ · (1 + G_a · s(k_a (d − d_a))),   s(z) = ½ + ½ z/(1 + |z|)
    K = p_t / (p_t + R_t),   θ_t = K δ,   p_t ← (1 − K) p_t

**Yaw update** (scalar Kalman filter on the heading error): ``m_e = R m + θ_t × R m``
(the field after the tilt correction, to first order in the angle); the heading
error is the rotation about up that turns the horizontal field onto north (+y),
``δψ = m_e,x / ‖(m_e,x, m_e,y)‖``. Magnetic disturbance is detected from the norm and the
dip: ``r_n = |‖m‖/n_ref − 1|``, ``r_d = |sin dip − s_ref|`` with ``sin dip = −m_e,z/‖m‖``::

    R_ψ = σ_m²/Δ · (1 + G_m · (e(k_n (r_n − n_0); −k_n n_0) + e(k_d (r_d − d_0); −k_d d_0) + g_i))

with ``e(z; z₀) = (s(z) − s(z₀)) / (1 − s(z₀))`` (:func:`~acs_jax.filter.ops.excess_step`: 0 for a
field at its reference, so an undisturbed compass has ``R_ψ = σ_m²/Δ``) and ``g_i`` the same
step of the heading innovation beyond ``mag_innov_threshold`` + 3σ,

and the references ``n_ref``, ``s_ref`` follow undisturbed readings with time constant
``mag_ref_tau``.

After the correction both ``ā_e`` and ``v`` are turned with it (``x ← x + θ_t × x``).

**Correction**: both updates are applied in one product from the propagated attitude,
``q ← normalize(exp(θ) ⊗ q_p)`` with ``θ = (θ_t,x, θ_t,y, K_ψ δψ)``.

**Gyro bias** (the paper's future work): at rest (weight ``w`` ∈ [0, 1] from ‖ω − b‖ and
``d``, each through a cubic step that is exactly 0 beyond 1.1× its threshold), a scalar Kalman update towards the measured rate, gain ``w p_b / (p_b + σ_r²/Δ)``;
in motion, an integral term ``b ← b − k_b Rᵀ θ`` from the correction ``θ``.

**Coarse alignment**: until ``align_settle_s + align_avg_s`` seconds have passed, the
corrected accelerometer (and magnetometer) are averaged over the last ``align_avg_s``
seconds; then ``q`` is set from :func:`acs_jax.filter.alignment.align_quat`. During
alignment the output is the alignment of the current sample.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from acs_jax.calibration.model import Calibration, Correction, prepare
from acs_jax.filter.alignment import align_update
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.correct import correct, hold_measurements, measure
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.ops import GYR_CLIP_STD, Coeffs, clip_flags, coefficients, renormalize, saturate
from acs_jax.filter.params import FilterParams
from acs_jax.filter.propagate import propagate
from acs_jax.filter.state import Attitude, Interval, LowPass, Output, State

__all__ = ["step", "schedule_tick"]



def schedule_tick(config: FilterConfig, phase):
    """``(wrap, next phase)``: the schedule clock counts every sample (padding too) and a
    correction happens when ``phase + 1`` reaches ``correct_every``."""
    nxt = phase + 1.0
    wrap = nxt >= float(config.samples_per_correction)
    return wrap, jnp.where(wrap, 0.0, nxt).astype(jnp.asarray(phase).dtype)


def step(
    params: FilterParams,
    config: FilterConfig,
    state: State,
    sample: Inputs,
    calib: Calibration | Correction | None = None,
    coeffs: Coeffs | None = None,
    aligned: bool = False,
    corr_now: bool | None = None,
) -> tuple[State, Output]:
    """Advance the filter by one sample (see the module docstring for the maths).

    ``params`` stored or unwrapped (:meth:`~acs_jax.params.ParamSet.unwrap`);
    ``config`` static. ``coeffs`` (from :func:`~acs_jax.filter.ops.coefficients` of the
    saturated ``dt``) promises that ``sample`` is already saturated
    (:func:`~acs_jax.filter.ops.saturate`), as the driver does for a whole chunk.
    ``aligned=True`` (static) promises that ``state`` has finished coarse alignment and has
    seen a sample (``state.started``; a start from ``q0`` is aligned before its first sample
    and does not qualify): the alignment part and the first-sample initialisation of the
    low-passes are then not traced at all, and the leaves they would write pass through.
    ``corr_now`` (static) promises that this sample is (True) or is not (False) a correction
    sample; None decides with ``lax.cond``.
    """
    p = params.unwrap()
    if coeffs is None:
        sample = saturate(sample)
        coeffs = coefficients(p, sample.dt)
    corr = None if calib is None else (calib if isinstance(calib, Correction) else prepare(calib))
    use_mag = bool(config.use_mag)

    state_in = state
    wrap, phase = schedule_tick(config, state.phase)
    clip_g, clip_a, clip_m = clip_flags(config, sample)
    if clip_g is not None:  # a clipped gyro: the rate beyond the range is unknown, trust the attitude less
        v = jnp.where(clip_g, (GYR_CLIP_STD * config.gyr_range * sample.dt) ** 2, 0.0)
        att0 = state.att
        state = eqx.tree_at(lambda s_: (s_.att.p_tilt, s_.att.p_yaw), state, (att0.p_tilt + v, att0.p_yaw + v))
    settled = bool(aligned)  # aligned and started (a static promise): no first sample to handle
    prop = propagate(p, state, sample, coeffs, corr, clip_a, clip_g, clip_m, started=settled)
    t_new = state.t + sample.dt if settled else jnp.where(state.started, state.t + sample.dt, 0.0)
    started = state.started if settled else jnp.asarray(True)

    def held(new: State) -> State:
        """A missing (invalid) sample leaves the state as it was; the schedule's clock runs on.
        Only the leaves a branch changed are selected (a leaf passed through is the same
        traced value: selecting it would cost a copy of the whole state per sample)."""
        new = jax.tree.map(lambda n_, o_: n_ if n_ is o_ else jnp.where(sample.valid, n_, o_), new, state_in)
        return State(att=new.att, lp=new.lp, mag_ref=new.mag_ref, since=new.since, gates=new.gates, align=new.align,
                     t=new.t, phase=phase, aligned=new.aligned, started=new.started)

    def corrected(_):
        m = measure(p, state, prop, sample, corr, started=settled)
        skip_m = None if clip_m is None else prop.since.mag_clip > 0  # a clipped magnetometer sample in the interval
        att, lp, refs, gates, rest_acc = correct(p, state, prop, m, use_mag, clip_a is not None, skip_m, clip_g is not None)
        z, z3 = jnp.zeros_like(t_new), jnp.zeros_like(prop.since.acc_sum)
        since = Interval(n=z, dt=z, phi=z3, acc_sum=z3, acc_x=z3, mag_sum=z3, phi_sum=z3, rest_acc=rest_acc, acc_clip=z,
                         gyr_clip=z, mag_clip=z)
        return held(State(att=att, lp=lp, mag_ref=refs, since=since, gates=gates, align=state.align, t=t_new,
                          phase=phase, aligned=state.aligned, started=started))

    def between(_):
        # an aligned filter between corrections: only the propagation counts
        # (reached only by aligned states: only a first sample, a start from q0, moves the low-passes)
        m = hold_measurements(state, prop, sample, corr, started=settled)
        att = Attitude(q=renormalize(prop.q_p), p_tilt=state.att.p_tilt, p_yaw=state.att.p_yaw,
                                  bias=state.att.bias, p_bias=state.att.p_bias)
        lp = LowPass(gyr=prop.lp_gyr, acc=m.lp_acc, mag=m.lp_mag, acc_earth=state.lp.acc_earth,
                     acc_earth_rate=state.lp.acc_earth_rate)
        return held(State(att=att, lp=lp, mag_ref=state.mag_ref, since=prop.since, gates=state.gates,
                          align=state.align, t=t_new, phase=phase, aligned=state.aligned, started=started))

    def filtered(_):
        if corr_now is True:
            return corrected(None)
        if corr_now is False:
            return between(None)
        return jax.lax.cond(wrap, corrected, between, None)

    if aligned:
        new = filtered(None)
    else:
        def aligning(_):
            m = measure(p, state, prop, sample, corr)
            return held(align_update(p, state, prop, m, t_new, phase, use_mag))

        new = jax.lax.cond(state.aligned, filtered, aligning, None)


    state = state_in
    zero = jnp.zeros_like(prop.rest_gyr)
    out = Output(
        q=new.att.q,
        acc_gate=jnp.where(state.aligned, new.gates.acc, zero),
        mag_gate=jnp.where(state.aligned, new.gates.mag, zero),
        # (an invalid sample says nothing about rest: 0)
        rest=jnp.where(state.aligned & sample.valid, prop.rest_gyr * new.since.rest_acc, zero),
        bias=new.att.bias,
        clipped=_clip_code(clip_g, clip_a, clip_m, zero),
    )
    return new, out


def _clip_code(g, a, m, zero):
    """1·gyro + 2·accelerometer + 4·magnetometer clipped (0 where no range is known)."""
    code = zero
    for flag, w in ((g, 1.0), (a, 2.0), (m, 4.0)):
        if flag is not None:
            code = code + w * flag.astype(zero.dtype)
    return code
