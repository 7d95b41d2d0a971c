"""The filter state: one definition, grouped by what each part of the step owns.

=================== ================================================= ==================
group               fields                                            written by
=================== ================================================= ==================
:class:`Attitude`   ``q`` (body→ENU), tilt/heading/bias variances,    propagate, correct
                    gyro bias
:class:`LowPass`    body-frame low-pass states of gyro, accelerometer, propagate, correct
                    magnetometer; the earth-frame 2nd-order low-pass
                    of the specific force and its rate
:class:`MagRefs`    reference field norm (µT) and sin(dip)            correct (heading)
:class:`Interval`   sums since the last correction (samples, time,    propagate; reset by
                    rotation, Σa, Σφ×a) and the rest weight's         correct
                    accelerometer factor
:class:`Gates`      the last correction's R multipliers (diagnostics) correct
:class:`AlignSums`  coarse-alignment averages                         align
:class:`State`      the groups + ``t``, the schedule ``phase``,       step
                    ``aligned``, ``started``
=================== ================================================= ==================

The firmware's ``acs_state`` struct mirrors it field for field (:func:`flat_fields` gives
the flat names the C uses).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from acs_jax.filter.params import FilterParams
from acs_jax.rotation import quat_normalize

__all__ = ["Attitude", "LowPass", "MagRefs", "Interval", "Gates", "AlignSums", "State", "Output", "init", "flat_fields"]


class Attitude(eqx.Module):
    q: Float[Array, "4"]  # body→ENU quaternion
    p_tilt: Float[Array, ""]  # tilt error variance, rad²
    p_yaw: Float[Array, ""]  # heading error variance, rad²
    bias: Float[Array, "3"]  # gyro bias estimate, rad/s
    p_bias: Float[Array, ""]  # bias variance, (rad/s)²


class LowPass(eqx.Module):
    gyr: Float[Array, "3"]  # body-frame first-order low-pass states (rad/s, m/s², µT)
    acc: Float[Array, "3"]
    mag: Float[Array, "3"]
    acc_earth: Float[Array, "3"]  # earth-frame low-passed specific force, m/s²
    acc_earth_rate: Float[Array, "3"]  # its time derivative (2nd-order low-pass state), m/s³


class MagRefs(eqx.Module):
    norm: Float[Array, ""]  # reference field norm, µT (0: not yet set)
    dip: Float[Array, ""]  # reference sin(dip)
    cand_norm: Float[Array, ""]  # candidate (recent) field norm, µT (0: not yet set)
    cand_dip: Float[Array, ""]  # candidate sin(dip)
    new_t: Float[Array, ""]  # time the field has been disturbed and steady, s


class Interval(eqx.Module):
    """Since the last correction."""

    n: Float[Array, ""]  # aligned samples (a whole number)
    dt: Float[Array, ""]  # time, s
    phi: Float[Array, "3"]  # rotation (Σ of the step angles), rad
    acc_sum: Float[Array, "3"]  # Σ a_k, m/s²
    acc_x: Float[Array, "3"]  # Σ φ_k × a_k, rad·m/s²
    mag_sum: Float[Array, "3"]  # Σ m_k, µT
    phi_sum: Float[Array, "3"]  # Σ φ_k, rad
    rest_acc: Float[Array, ""]  # accelerometer factor of the rest weight at the last correction
    acc_clip: Float[Array, ""]  # 1 if an accelerometer sample of the interval was clipped (its tilt update is skipped)
    gyr_clip: Float[Array, ""]  # 1 if a gyro sample of the interval was clipped (the earth-frame low-pass restarts)
    mag_clip: Float[Array, ""]  # 1 if a magnetometer sample of the interval was clipped (its heading update is skipped)


class Gates(eqx.Module):
    acc: Float[Array, ""]  # R_t multiplier − 1 of the last correction, normalised to [0, 1]
    mag: Float[Array, ""]  # R_ψ multiplier − 1 of the last correction, normalised to [0, 2]


class AlignSums(eqx.Module):
    acc: Float[Array, "3"]  # Σ of corrected accelerometer samples in the averaging window
    mag: Float[Array, "3"]
    n: Float[Array, ""]
    gyr: Float[Array, "3"]  # Σ of corrected gyro samples (rad/s) in the window: the start-up bias


class State(eqx.Module):
    """Filter state (a fixed-size PyTree)."""

    att: Attitude
    lp: LowPass
    mag_ref: MagRefs
    since: Interval
    gates: Gates
    align: AlignSums
    t: Float[Array, ""]  # time since start, s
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
    clipped: Float[Array, ""]  # this sample's clipped readings: 1 gyro + 2 accelerometer + 4 magnetometer


def zeros_interval(like: Float[Array, ""]) -> Interval:
    z3 = jnp.zeros((3,), like.dtype)
    z = jnp.zeros((), like.dtype)
    return Interval(n=z, dt=z, phi=z3, acc_sum=z3, acc_x=z3, mag_sum=z3, phi_sum=z3, rest_acc=z, acc_clip=z, gyr_clip=z,
                    mag_clip=z)


def init(params: FilterParams, q0: Float[Array, "4"] | None = None) -> State:
    """Initial state. Without ``q0`` the filter starts with coarse alignment; with
    ``q0`` (body→ENU) it starts filtering at once from that attitude."""
    p = params.unwrap()
    dt_ = params.dtype
    z3 = jnp.zeros(3, dt_)
    z = jnp.zeros((), dt_)
    q = jnp.asarray([1.0, 0.0, 0.0, 0.0], dt_) if q0 is None else quat_normalize(jnp.asarray(q0, dt_))
    return State(
        att=Attitude(q=q, p_tilt=p.init_tilt_std**2, p_yaw=p.init_yaw_std**2, bias=z3, p_bias=p.init_bias_std**2),
        lp=LowPass(gyr=z3, acc=z3, mag=z3, acc_earth=jnp.asarray([0.0, 0.0, 1.0], dt_) * p.gravity, acc_earth_rate=z3),
        mag_ref=MagRefs(norm=z, dip=z, cand_norm=z, cand_dip=z, new_t=z),
        since=zeros_interval(z),
        gates=Gates(acc=z, mag=z),
        align=AlignSums(acc=z3, mag=z3, n=z, gyr=z3),
        t=z,
        phase=z,
        aligned=jnp.asarray(q0 is not None),
        started=jnp.asarray(False),
    )


# flat name (as in the C struct ``acs_state``) → path in State
_FLAT = {
    "q": ("att", "q"), "p_tilt": ("att", "p_tilt"), "p_yaw": ("att", "p_yaw"), "bias": ("att", "bias"),
    "p_bias": ("att", "p_bias"), "lp_gyr": ("lp", "gyr"), "lp_acc": ("lp", "acc"), "lp_mag": ("lp", "mag"),
    "acc_earth": ("lp", "acc_earth"), "acc_earth_rate": ("lp", "acc_earth_rate"),
    "mag_norm_ref": ("mag_ref", "norm"), "mag_dip_ref": ("mag_ref", "dip"), "mag_cand_norm": ("mag_ref", "cand_norm"),
    "mag_cand_dip": ("mag_ref", "cand_dip"), "mag_new_t": ("mag_ref", "new_t"), "t": ("t",),
    "align_acc": ("align", "acc"), "align_mag": ("align", "mag"), "align_n": ("align", "n"), "align_gyr": ("align", "gyr"),
    "n_since": ("since", "n"), "dt_since": ("since", "dt"), "phi": ("since", "phi"), "acc_sum": ("since", "acc_sum"),
    "acc_x": ("since", "acc_x"), "mag_sum": ("since", "mag_sum"), "phi_sum": ("since", "phi_sum"), "rest_acc": ("since", "rest_acc"), "acc_clip": ("since", "acc_clip"),
    "gyr_clip": ("since", "gyr_clip"), "mag_clip": ("since", "mag_clip"), "acc_gate": ("gates", "acc"),
    "mag_gate": ("gates", "mag"), "phase": ("phase",), "aligned": ("aligned",), "started": ("started",),
}


def flat_fields(state: State) -> dict:
    """The state as ``{flat name: array}`` with the names of the C struct ``acs_state``."""
    out = {}
    for name, path in _FLAT.items():
        x = state
        for k in path:
            x = getattr(x, k)
        out[name] = x
    return out


def flat_names() -> tuple[str, ...]:
    return tuple(_FLAT)


def where_state(pred, a: State, b: State) -> State:
    """``a`` where ``pred`` else ``b``, field by field (``pred`` a scalar bool)."""
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)
