"""The attitude filter: ``init(params) -> state``, ``step(params, state, sample) -> (state, out)``.

One step, in the paper's order (ACS_SPEC §2, §4, §5)::

    low-pass  →  temperature + calibration correction  →  coarse alignment (start-up)
              →  gyro propagation  →  roll/pitch Kalman update (accelerometer)
              →  yaw Kalman update (magnetometer)  →  gyro-bias update

Notation: ``q`` body→ENU quaternion, ``R(q)`` its matrix, ``dt`` the sample's time step.

**Multi-rate** (``correct_every`` = N): the gyro path (low-pass, calibration, propagation)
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
``r_j`` the propagation angles below). Its low-pass runs at the correction rate,
``α = 1 − exp(−2π f_c Δ)``; so does the magnetometer's, on the current sample.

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

    R_ψ = σ_m²/Δ · (1 + G_m · (s(k_n (r_n − n_0)) + s(k_d (r_d − d_0))))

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
from jaxtyping import Array, Bool, Float

from acs_jax.calibration.model import Calibration, Correction, correct_acc, correct_gyr, correct_mag, prepare
from acs_jax.filter.alignment import align_quat
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.params import FilterParams
from acs_jax.rotation import quat_exp_small, quat_mul, quat_normalize, quat_rotate, quat_to_matrix

__all__ = ["State", "Output", "Coeffs", "CorrCoeffs", "coefficients", "correction_coefficients", "correction_interval", "init", "step"]

_TWO_PI = 6.283185307179586
_REST_SHARPNESS = 10.0  # dimensionless steepness of the rest-detection smooth steps

# Input saturation (mirrored by the exported firmware): finite inputs beyond these bounds
# are clipped, so no intermediate overflows float32; a no-op for any real sensor.
_GYR_MAX = 1.0e4  # rad/s
_ACC_MAX = 1.0e4  # m/s²
_MAG_MAX = 1.0e5  # µT
_TEMP_MIN, _TEMP_MAX = -100.0, 200.0  # °C
_DT_MAX = 10.0  # s (dt = 0 is fine: R = σ²/dt = inf gives a zero Kalman gain)


def _saturate(x: Inputs) -> Inputs:
    """Clip every input to the bounds above (``dt`` to ``[0, _DT_MAX]``)."""
    return Inputs(gyr=jnp.clip(x.gyr, -_GYR_MAX, _GYR_MAX), acc=jnp.clip(x.acc, -_ACC_MAX, _ACC_MAX),
                  mag=jnp.clip(x.mag, -_MAG_MAX, _MAG_MAX), temp=jnp.clip(x.temp, _TEMP_MIN, _TEMP_MAX),
                  dt=jnp.clip(x.dt, 0.0, _DT_MAX), valid=x.valid)


class State(eqx.Module):
    """Filter state (a fixed-size PyTree; the firmware's state struct mirrors it)."""

    q: Float[Array, "4"]  # body→ENU quaternion
    p_tilt: Float[Array, ""]  # tilt error variance, rad²
    p_yaw: Float[Array, ""]  # heading error variance, rad²
    bias: Float[Array, "3"]  # gyro bias estimate, rad/s
    p_bias: Float[Array, ""]  # bias variance, (rad/s)²
    lp_gyr: Float[Array, "3"]  # low-pass states
    lp_acc: Float[Array, "3"]
    lp_mag: Float[Array, "3"]
    acc_earth: Float[Array, "3"]  # earth-frame low-passed specific force, m/s²
    acc_earth_rate: Float[Array, "3"]  # its time derivative (2nd-order low-pass state), m/s³
    mag_norm_ref: Float[Array, ""]  # reference field norm, µT
    mag_dip_ref: Float[Array, ""]  # reference sin(dip)
    t: Float[Array, ""]  # time since start, s
    align_acc: Float[Array, "3"]  # alignment sums
    align_mag: Float[Array, "3"]
    align_n: Float[Array, ""]
    n_since: Float[Array, ""]  # aligned samples since the last correction (a whole number)
    dt_since: Float[Array, ""]  # time since the last correction, s
    phi: Float[Array, "3"]  # rotation since the last correction (Σ of the step angles), rad
    acc_sum: Float[Array, "3"]  # Σ a_k since the last correction, m/s²
    acc_x: Float[Array, "3"]  # Σ φ_k × a_k since the last correction, rad·m/s²
    rest_acc: Float[Array, ""]  # accelerometer factor of the rest weight at the last correction
    acc_gate: Float[Array, ""]  # gates of the last correction (diagnostics, Output)
    mag_gate: Float[Array, ""]
    phase: Float[Array, ""]  # samples since start modulo correct_every: corrections when it wraps
    aligned: Bool[Array, ""]
    started: Bool[Array, ""]


class Output(eqx.Module):
    """Per-sample outputs: the attitude and the filter's diagnostics (the gates and the rest
    weight are those of the last correction, i.e. of the low-passed measurements it used)."""

    q: Float[Array, "4"]  # body→ENU quaternion
    acc_gate: Float[Array, ""]  # R_t multiplier − 1, normalised to [0, 1]
    mag_gate: Float[Array, ""]  # R_ψ multiplier − 1, normalised to [0, 2]
    rest: Float[Array, ""]  # rest weight in [0, 1]
    bias: Float[Array, "3"]  # gyro bias estimate, rad/s


def init(params: FilterParams, q0: Float[Array, "4"] | None = None) -> State:
    """Initial state. Without ``q0`` the filter starts with coarse alignment; with
    ``q0`` (body→ENU) it starts filtering at once from that attitude."""
    dt_ = params.dtype
    z3 = jnp.zeros(3, dt_)
    z = jnp.zeros((), dt_)
    aligned = q0 is not None
    q = jnp.asarray([1.0, 0.0, 0.0, 0.0], dt_) if q0 is None else quat_normalize(jnp.asarray(q0, dt_))
    return State(
        q=q,
        p_tilt=params.init_tilt_std**2,
        p_yaw=params.init_yaw_std**2,
        bias=z3,
        p_bias=params.init_bias_std**2,
        lp_gyr=z3,
        lp_acc=z3,
        lp_mag=z3,
        acc_earth=jnp.asarray([0.0, 0.0, 1.0], dt_) * params.gravity,
        acc_earth_rate=z3,
        mag_norm_ref=z,
        mag_dip_ref=z,
        t=z,
        align_acc=z3,
        align_mag=z3,
        align_n=z,
        n_since=z,
        dt_since=z,
        phi=z3,
        acc_sum=z3,
        acc_x=z3,
        rest_acc=z,
        acc_gate=z,
        mag_gate=z,
        phase=z,
        aligned=jnp.asarray(aligned),
        started=jnp.asarray(False),
    )


def smooth_step(z):
    """``s(z) = ½ + ½ z / (1 + |z|)``: a smooth step from 0 to 1, ``s(0) = ½``, slope ¼ at 0.

    Used for every gate (R rise, rest detection) instead of the logistic function: the same
    shape near the threshold, heavier tails, and one division instead of an exponential,
    which matters on an FPU-less microcontroller.
    """
    return 0.5 + 0.5 * z / (1.0 + jnp.abs(z))


def hermite_step(z):
    """``h(z) = u² (3 − 2u)``, ``u = clip((z + 1)/2, 0, 1)``: 0 for ``z ≤ −1``, 1 for ``z ≥ 1``.

    The rest detector needs exact zeros away from rest (a heavy tail would let the gyro
    bias follow real rotation); this cubic is C¹, cheap and exactly 0 or 1 outside ±1.
    """
    u = jnp.clip(0.5 * (z + 1.0), 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def _alpha(cutoff_hz, dt):
    return 1.0 - jnp.exp(-_TWO_PI * cutoff_hz * dt)


class Coeffs(eqx.Module):
    """Per-sample low-pass coefficients: they depend only on the parameters and ``dt``.

    :func:`acs_jax.filter.run.scan_filter` computes them for a whole recording at once
    (vectorised, outside the time loop); :func:`step` computes them itself when not given.
    The firmware computes the same numbers per sample, cached while ``dt`` repeats.
    """

    a_gyr: Float[Array, "..."]  # gyro low-pass α (the accelerometer's and magnetometer's run at the correction rate)


class CorrCoeffs(eqx.Module):
    """Coefficients of one correction, from the time ``Δ`` since the previous one (``dt``
    when correcting at every sample)."""

    e_h: Float[Array, "..."]  # step of the earth-frame 2nd-order low-pass, min(Δ, h_max), s
    e_w2: Float[Array, "..."]  # ω² h, 1/s
    e_z: Float[Array, "..."]  # 2 ζ ω h, -
    inv_dt: Float[Array, "..."]  # 1/Δ (inf at Δ = 0: zero Kalman gain)
    gam: Float[Array, "..."]  # Δ / mag_ref_tau clipped to [0, 1]


def earth_lp_constants(params: FilterParams):
    """``(ω², 2ζω, h_max)`` of the earth-frame 2nd-order low-pass (``ω = 2π f_c``, ``ζ`` the
    damping ratio): the step is limited to ``h_max = 1/(4 ω (1 + ζ))`` so the semi-implicit
    Euler update stays stable for any ``dt`` (a no-op below 0.5 s at the default cut-off)."""
    om = _TWO_PI * params.acc_lp_earth_hz
    zeta = params.acc_lp_earth_damping
    return om * om, 2.0 * zeta * om, 0.25 / (om * (1.0 + zeta))


def coefficients(params: FilterParams, dt) -> Coeffs:
    """:class:`Coeffs` for time steps ``dt`` (any shape)."""
    p = params
    dt = jnp.asarray(dt)
    return Coeffs(_alpha(p.lp_gyr_hz, dt))


def correction_interval(params: FilterParams):
    """``correct_every`` as the whole number ≥ 1 the schedule uses (the raw value rounded)."""
    return jnp.maximum(jnp.round(params.correct_every), 1.0)


def correction_coefficients(params: FilterParams, delta) -> CorrCoeffs:
    """:class:`CorrCoeffs` for ``delta`` seconds since the previous correction (any shape)."""
    p = params
    delta = jnp.asarray(delta)
    inv_dt = jnp.where(delta > 0, 1.0 / jnp.where(delta > 0, delta, 1.0), jnp.inf)
    w2, z2, h_max = earth_lp_constants(p)
    h = jnp.minimum(delta, h_max)
    return CorrCoeffs(h, w2 * h, z2 * h, inv_dt.astype(delta.dtype), jnp.clip(delta / p.mag_ref_tau, 0.0, 1.0))


def _norm3(v):
    """``‖v‖`` of a 3-vector, written out (no reduction op: it fuses better in XLA)."""
    return jnp.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + 1e-12)


def _limit_angle(r):
    """``r`` scaled down to at most 1 rad (``r / ‖r‖`` where ``‖r‖² > 1``).

    A no-op for any real sensor (1 rad per sample is 57 °/s at 1 Hz sampling, 5700 °/s at
    100 Hz); it keeps the Taylor exponential, and so the unnormalised propagated attitude,
    bounded for absurd inputs (saturated gyro times a huge ``dt``).
    """
    a2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    big = a2 > 1.0
    return r * jnp.where(big, 1.0 / jnp.sqrt(jnp.where(big, a2, 1.0)), 1.0)


def _renormalize(q):
    """``q (3 − ‖q‖²)/2``: one Newton step towards unit norm, for a quaternion within ~1e-4
    of unit (the propagation between corrections); leaves an error ~1.5 ε² of ε = ‖q‖² − 1.
    Cheaper than a square root and a division on a microcontroller."""
    n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]
    return q * (1.5 - 0.5 * n2)


def _cross(a, b):
    """``a × b`` of two 3-vectors, written out."""
    return jnp.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _mv(rot, v):
    """``R v`` for a 3×3 ``rot``, written out (no reduction op: it fuses better in XLA)."""
    return jnp.stack([rot[i, 0] * v[0] + rot[i, 1] * v[1] + rot[i, 2] * v[2] for i in range(3)])


def _mtv(rot, v):
    """``Rᵀ v`` for a 3×3 ``rot``."""
    return jnp.stack([rot[0, i] * v[0] + rot[1, i] * v[1] + rot[2, i] * v[2] for i in range(3)])


def _tilt(tx, ty, v):
    """``v + θ × v`` for the horizontal tilt correction ``θ = (tx, ty, 0)``: an earth-frame
    vector seen after the correction, to first order in the (per-sample, < 1e-2 rad) angle."""
    return jnp.stack([v[0] + ty * v[2], v[1] - tx * v[2], v[2] + tx * v[1] - ty * v[0]])


def _mag_refs(q, m):
    """Field norm (µT) and sin(dip) of ``m`` seen through attitude ``q``."""
    me = quat_rotate(q, m)
    n = jnp.sqrt(jnp.sum(m * m) + 1e-12)
    return n, -me[2] / n


def step(
    params: FilterParams,
    state: State,
    sample: Inputs,
    calib: Calibration | Correction | None = None,
    use_mag: bool = True,
    coeffs: Coeffs | None = None,
    aligned: bool = False,
    corr_now: bool | None = None,
) -> tuple[State, Output]:
    """Advance the filter by one sample (see the module docstring for the maths).

    ``coeffs`` (from :func:`coefficients` of the saturated ``dt``) promises that ``sample``
    is already saturated (:func:`_saturate`), as the scan drivers do for a whole chunk.
    ``aligned=True`` (static) promises that ``state`` has finished coarse alignment: the
    alignment branch is then not computed at all (same result, less work; batch kernels
    switch to it once every state is aligned). ``corr_now`` (static) promises that this
    sample is (True) or is not (False) a correction sample (``state.phase + 1`` reaching
    ``correct_every``): the other branch is then not computed (batch kernels whose lanes
    share one schedule branch on it once per step); None decides per lane.
    """
    p = params
    if coeffs is None:
        sample = _saturate(sample)
        c = coefficients(p, sample.dt)
    else:  # the caller saturated the inputs when it computed the coefficients
        c = coeffs
    dt = sample.dt
    corr = None if calib is None else (calib if isinstance(calib, Correction) else prepare(calib))

    # ---- multi-rate schedule: corrections when the sample clock wraps at ``correct_every`` --
    first = ~state.started
    phase_next = state.phase + 1.0
    wrap = phase_next >= correction_interval(p)
    phase = jnp.where(wrap, 0.0, phase_next)
    do_corr = wrap if corr_now is None else bool(corr_now)
    n_since = state.n_since + 1.0  # samples in this interval (fewer right after alignment)
    dt_c = state.dt_since + dt  # time since the last correction (= dt when correcting every sample)
    # the accelerometer and magnetometer paths run on correction samples, on every sample
    # while aligning, and on the first sample (it initialises the low-passes)
    if do_corr is True:
        slow = True
    else:
        slow = (do_corr | first) if aligned else (do_corr | first | ~state.aligned)

    def lp(y, x, alpha, run=True):
        return jnp.where(run, jnp.where(first, x, y + alpha * (x - y)), y)

    def lp_slow(y, x, cutoff_hz):
        if do_corr is False and aligned:  # only a first sample can touch it: no α needed
            return jnp.where(first, x, y)
        return lp(y, x, _alpha(cutoff_hz, dt_c), slow)

    # ---- gyro: low-pass, calibration, propagation (every sample) ---------------------------
    lp_gyr = lp(state.lp_gyr, sample.gyr, c.a_gyr)
    if corr is None:
        gyr = lp_gyr
    else:
        gyr = correct_gyr(corr, lp_gyr, sample.temp)
    omega = gyr - state.bias
    # rest weight = (gyro factor, from this sample) × (accelerometer factor, from the last
    # correction: the new one needs this step's interval mean, which needs the propagation)
    rest_gyr = hermite_step(_REST_SHARPNESS * (1.0 - _norm3(omega) / p.rest_gyr_threshold))
    hold = 1.0 - jnp.clip(p.rest_hold, 0.0, 1.0) * (rest_gyr * state.rest_acc)  # 1 unless rest_hold > 0 and at rest
    r_step = _limit_angle(omega * (hold * dt))
    q_p = quat_mul(state.q, quat_exp_small(r_step))  # left unnormalised (normalised once, at the end)

    # ---- accelerometer: interval mean in the body frame of this sample ---------------------
    # φ_k = Σ r (the rotation since the interval began); sample k seen in this sample's frame
    # is a_k − (φ_n − φ_k) × a_k to first order, so the mean is (S_a + (S_x − φ_n × S_a)) / n
    # with S_a = Σ a_k, S_x = Σ φ_k × a_k (exactly a when n = 1)
    phi = state.phi + r_step
    acc_sum = state.acc_sum + sample.acc
    acc_x = state.acc_x + _cross(phi, sample.acc)
    acc_mean = (acc_sum + (acc_x - _cross(phi, acc_sum))) * (1.0 / n_since)

    # ---- accelerometer and magnetometer low-pass at the correction rate, calibration ------
    lp_acc = lp_slow(state.lp_acc, acc_mean, p.lp_acc_hz)
    lp_mag = lp_slow(state.lp_mag, sample.mag, p.lp_mag_hz)
    if corr is None:
        acc, mag = lp_acc, lp_mag
    else:
        acc, mag = correct_acc(corr, lp_acc, sample.temp), correct_mag(corr, lp_mag)

    t_new = jnp.where(first, 0.0, state.t + dt)
    if not aligned:
        # ---- coarse alignment phase ---------------------------------------------------------
        in_avg = t_new >= p.align_settle_s
        w_avg = in_avg.astype(dt.dtype)
        align_acc = state.align_acc + w_avg * acc
        align_mag = state.align_mag + w_avg * mag
        align_n = state.align_n + w_avg
        done_now = (~state.aligned) & (t_new >= p.align_settle_s + p.align_avg_s) & (align_n > 0)
        # one alignment per sample: of the running means once averaging has begun, else of
        # the current sample (the output while aligning)
        have = align_n > 0
        inv_n = 1.0 / jnp.maximum(align_n, 1.0)
        a_mean = jnp.where(have, align_acc * inv_n, acc)
        m_mean = jnp.where(have, align_mag * inv_n, mag)
        q_align = align_quat(a_mean, m_mean if use_mag else None)

    if do_corr is not False:
        # ---- rest weight at this correction (its accelerometer factor is held until the next) --
        dev = jnp.abs(_norm3(acc) - p.gravity)
        rest_acc = hermite_step(_REST_SHARPNESS * (1.0 - dev / p.rest_acc_threshold))
        rest = rest_gyr * rest_acc

        # materialise q_p and R(q_p) once: XLA would otherwise recompute them inside every
        # consumer fusion (measured on CPU: 1.7x slower kernel); a no-op for the values and gradients
        q_p, rot = jax.lax.optimization_barrier((q_p, quat_to_matrix(q_p)))  # R(q_p), |q_p| = 1 ± 1e-9
        cc = correction_coefficients(p, dt_c)
        gq = p.gyr_noise**2 * dt_c
        p_tilt = state.p_tilt + gq
        p_yaw = state.p_yaw + gq
        p_bias = state.p_bias + p.bias_noise**2 * dt_c

        # ---- roll/pitch Kalman update --------------------------------------------------------
        f_e = _mv(rot, acc)
        v_e = state.acc_earth_rate + (cc.e_w2 * (f_e - state.acc_earth) - cc.e_z * state.acc_earth_rate)
        acc_earth = state.acc_earth + cc.e_h * v_e
        inv_e = 1.0 / _norm3(acc_earth)
        acc_gate = smooth_step(p.acc_gate_sharpness * (dev - p.acc_gate_threshold))
        r_t = p.acc_noise**2 * cc.inv_dt * (1.0 + p.acc_gate_gain * acc_gate)
        k_t = p_tilt / (p_tilt + r_t)
        tx = k_t * (acc_earth[1] * inv_e)
        ty = -k_t * (acc_earth[0] * inv_e)
        p_tilt = (1.0 - k_t) * p_tilt
        acc_earth = _tilt(tx, ty, acc_earth)
        v_e = _tilt(tx, ty, v_e)

        # ---- yaw Kalman update ----------------------------------------------------------------
        if use_mag:
            m_e = _tilt(tx, ty, _mv(rot, mag))
            delta_y = m_e[0] / jnp.sqrt(m_e[0] * m_e[0] + m_e[1] * m_e[1] + 1e-12)
            m_norm = _norm3(mag)
            sdip = -m_e[2] / m_norm
            unset = state.mag_norm_ref <= 0.0  # started from q0: take the first reading as reference
            n_ref0 = jnp.where(unset, m_norm, state.mag_norm_ref)
            s_ref0 = jnp.where(unset, sdip, state.mag_dip_ref)
            r_n = jnp.abs(m_norm / jnp.maximum(n_ref0, 1e-6) - 1.0)
            r_d = jnp.abs(sdip - s_ref0)
            g_n = smooth_step(p.mag_norm_sharpness * (r_n - p.mag_norm_threshold))
            g_d = smooth_step(p.mag_dip_sharpness * (r_d - p.mag_dip_threshold))
            mag_gate = g_n + g_d
            r_y = p.mag_noise**2 * cc.inv_dt * (1.0 + p.mag_gate_gain * mag_gate)
            k_y = p_yaw / (p_yaw + r_y)
            tz = k_y * delta_y
            p_yaw = (1.0 - k_y) * p_yaw
            gam = cc.gam * (1.0 - 0.5 * mag_gate)
            mag_norm_ref = n_ref0 + gam * (m_norm - n_ref0)
            mag_dip_ref = s_ref0 + gam * (sdip - s_ref0)
        else:
            tz = jnp.zeros_like(k_t)
            mag_gate = jnp.zeros_like(k_t)
            mag_norm_ref, mag_dip_ref = state.mag_norm_ref, state.mag_dip_ref

        # ---- both corrections in one product, then the step's only normalisation ----------
        theta = jnp.stack([tx, ty, tz])
        q_c = quat_normalize(quat_mul(quat_exp_small(theta), q_p))

        # ---- gyro bias ----------------------------------------------------------------------
        r_b = p.bias_rest_noise**2 * cc.inv_dt
        k_b = rest * p_bias / (p_bias + r_b)
        bias = state.bias + k_b * (gyr - state.bias) - p.bias_motion_gain * _mtv(rot, theta)
        p_bias = (1.0 - k_b) * p_bias

    # ---- between corrections only the propagation counts ---------------------------------
    keep = dict(p_tilt=state.p_tilt, p_yaw=state.p_yaw, bias=state.bias, p_bias=state.p_bias,
                acc_earth=state.acc_earth, acc_earth_rate=state.acc_earth_rate, mag_norm_ref=state.mag_norm_ref,
                mag_dip_ref=state.mag_dip_ref, rest_acc=state.rest_acc, acc_gate=state.acc_gate, mag_gate=state.mag_gate,
                phi=phi, acc_sum=acc_sum, acc_x=acc_x, n_since=n_since, dt_since=dt_c)
    if do_corr is False:
        upd, q_new = keep, _renormalize(q_p)
    else:
        z3_ = jnp.zeros_like(phi)
        z_ = jnp.zeros_like(dt_c)
        done = dict(p_tilt=p_tilt, p_yaw=p_yaw, bias=bias, p_bias=p_bias, acc_earth=acc_earth, acc_earth_rate=v_e,
                    mag_norm_ref=mag_norm_ref, mag_dip_ref=mag_dip_ref, rest_acc=rest_acc,
                    acc_gate=acc_gate.astype(dt.dtype), mag_gate=jnp.asarray(mag_gate, dt.dtype),
                    phi=z3_, acc_sum=z3_, acc_x=z3_, n_since=z_, dt_since=z_)
        if do_corr is True:
            upd, q_new = done, q_c
        else:
            upd = {k: jnp.where(do_corr, done[k], keep[k]).astype(jnp.asarray(keep[k]).dtype) for k in keep}
            q_new = jnp.where(do_corr, q_c, _renormalize(q_p))

    filtered = State(
        q=q_new, lp_gyr=lp_gyr, lp_acc=lp_acc, lp_mag=lp_mag, t=t_new,
        align_acc=state.align_acc, align_mag=state.align_mag, align_n=state.align_n,
        phase=phase, aligned=state.aligned, started=jnp.asarray(True), **upd,
    )

    if aligned:
        new = filtered
    else:
        # state at the end of alignment: attitude from the averages, references from it
        n_ref, s_ref = _mag_refs(q_align, m_mean)
        just_aligned = State(
            q=q_align, p_tilt=p.init_tilt_std**2, p_yaw=p.init_yaw_std**2, bias=state.bias,
            p_bias=state.p_bias, lp_gyr=lp_gyr, lp_acc=lp_acc, lp_mag=lp_mag,
            acc_earth=quat_rotate(q_align, a_mean), acc_earth_rate=jnp.zeros_like(a_mean), mag_norm_ref=n_ref, mag_dip_ref=s_ref, t=t_new,
            align_acc=align_acc, align_mag=align_mag, align_n=align_n,
            n_since=jnp.zeros_like(t_new), dt_since=jnp.zeros_like(t_new), phi=jnp.zeros_like(a_mean),
            acc_sum=jnp.zeros_like(a_mean), acc_x=jnp.zeros_like(a_mean), rest_acc=jnp.zeros_like(t_new),
            acc_gate=jnp.zeros_like(t_new), mag_gate=jnp.zeros_like(t_new), phase=phase,
            aligned=jnp.asarray(True), started=jnp.asarray(True),
        )
        aligning = State(
            q=q_align, p_tilt=state.p_tilt, p_yaw=state.p_yaw, bias=state.bias, p_bias=state.p_bias,
            lp_gyr=lp_gyr, lp_acc=lp_acc, lp_mag=lp_mag, acc_earth=state.acc_earth, acc_earth_rate=state.acc_earth_rate,
            mag_norm_ref=state.mag_norm_ref, mag_dip_ref=state.mag_dip_ref, t=t_new,
            align_acc=align_acc, align_mag=align_mag, align_n=align_n,
            n_since=state.n_since, dt_since=state.dt_since, phi=state.phi, acc_sum=state.acc_sum, acc_x=state.acc_x,
            rest_acc=state.rest_acc, acc_gate=state.acc_gate, mag_gate=state.mag_gate, phase=phase,
            aligned=jnp.asarray(False), started=jnp.asarray(True),
        )

        def pick(a, b, c):
            return jnp.where(state.aligned, a, jnp.where(done_now, b, c))

        new = jax.tree.map(pick, filtered, just_aligned, aligning)
        # a started-but-uninitialised state must survive an aligned q0 start: if the user gave
        # q0 (aligned from the beginning) the first sample only initialises the low-passes.
    new = jax.tree.map(lambda n_, o_: jnp.where(sample.valid, n_, o_), new, state)
    new = eqx.tree_at(lambda s_: s_.phase, new, phase)  # the schedule's clock runs on invalid samples too

    zero = jnp.zeros_like(rest_gyr)
    out = Output(
        q=new.q,
        acc_gate=jnp.where(state.aligned, new.acc_gate, zero),
        mag_gate=jnp.where(state.aligned, new.mag_gate, zero),
        rest=jnp.where(state.aligned, rest_gyr * new.rest_acc, zero),
        bias=new.bias,
    )
    return new, out
