"""The frozen constants of the exported firmware, computed by JAX in float32.

Every number the C filter uses is produced here by the *same* float32 operations the JAX
step (:mod:`acs_jax.filter`) performs on the parameters, so the C and JAX see
bit-identical constants:

* constrained values ``exp(raw)`` (or ``lo + (hi − lo) σ(raw)``), as ``params.<name>``;
* squares of the noise densities ``σ²`` (``p.gyr_noise**2`` …);
* low-pass exponent factors ``w = (−2π) · f_c`` (the step computes ``exp(w · dt)``);
* the alignment end time ``align_settle_s + align_avg_s``;
* the inverted calibration matrices of :func:`acs_jax.calibration.model.prepare`.

Per-sample quantities (``α = 1 − exp(w dt)``, ``R = σ²/dt``) stay in the C, which performs
the same arithmetic on each sample's ``dt``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.export.frozen import Constant
from acs_jax.calibration.model import Calibration, Correction, prepare
from acs_jax.filter.params import FilterParams

try:  # the filter split into parts (acs_jax.filter.ops holds the shared constants)
    from acs_jax.filter import ops as _ops

    _K = dict(TWO_PI=_ops.TWO_PI, REST_SHARPNESS=_ops.REST_SHARPNESS, GYR_MAX=_ops.GYR_MAX, ACC_MAX=_ops.ACC_MAX,
              MAG_MAX=_ops.MAG_MAX, TEMP_MIN=_ops.TEMP_MIN, TEMP_MAX=_ops.TEMP_MAX, DT_MAX=_ops.DT_MAX)
    _earth_lp_constants = _ops.earth_lp_constants
    _K["CLIP_FRACTION"] = getattr(_ops, "CLIP_FRACTION", 0.999)
    _K["GYR_CLIP_STD"] = getattr(_ops, "GYR_CLIP_STD", 10.0)
except ImportError:  # the one-module filter (acs_jax.filter.core)
    from acs_jax.filter import core as _core

    _K = dict(TWO_PI=_core._TWO_PI, REST_SHARPNESS=_core._REST_SHARPNESS, GYR_MAX=_core._GYR_MAX,
              ACC_MAX=_core._ACC_MAX, MAG_MAX=_core._MAG_MAX, TEMP_MIN=_core._TEMP_MIN, TEMP_MAX=_core._TEMP_MAX,
              DT_MAX=_core._DT_MAX)
    _earth_lp_constants = _core.earth_lp_constants

__all__ = ["Constant", "filter_constants", "calibration_constants", "REST_SHARPNESS"]

REST_SHARPNESS = _K["REST_SHARPNESS"]
SATURATION = {k: _K[k] for k in ("GYR_MAX", "ACC_MAX", "MAG_MAX", "TEMP_MIN", "TEMP_MAX", "DT_MAX")}


def _values(p):
    """The parameters as read by the filter: ``p.unwrap()`` where parameter sets have it."""
    return p.unwrap() if hasattr(type(p), "unwrap") else p


@jax.jit
def _derived(params: FilterParams) -> dict:
    two_pi = _K["TWO_PI"]
    w2, z2, h_max = _earth_lp_constants(params)
    p = _values(params)
    return {
        "values": {n: params.value(n) for n in type(params).names()},
        "LP_GYR_W": -two_pi * p.lp_gyr_hz,
        "LP_ACC_W": -two_pi * p.lp_acc_hz,
        "LP_MAG_W": -two_pi * p.lp_mag_hz,
        "ACC_LP_EARTH_W2": w2,
        "ACC_LP_EARTH_Z2": z2,
        "ACC_LP_EARTH_HMAX": h_max,
        "ALIGN_END_S": p.align_settle_s + p.align_avg_s,
        "GYR_NOISE2": p.gyr_noise**2,
        "BIAS_NOISE2": p.bias_noise**2,
        "ACC_NOISE2": p.acc_noise**2,
        "MAG_NOISE2": p.mag_noise**2,
        "BIAS_REST_NOISE2": p.bias_rest_noise**2,
        "INIT_TILT_VAR": p.init_tilt_std**2,
        "INIT_YAW_VAR": p.init_yaw_std**2,
        "INIT_BIAS_VAR": p.init_bias_std**2,
    }


# Parameters the C reads directly (the others enter through a derived constant; a
# correct_every parameter is informational: the C takes it from its settings struct).
_USED_DIRECT = {
    "gravity", "align_settle_s", "acc_gate_threshold", "acc_gate_sharpness", "acc_gate_gain",
    "mag_norm_threshold", "mag_norm_sharpness", "mag_dip_threshold", "mag_dip_sharpness",
    "mag_gate_gain", "mag_ref_tau", "mag_innov_threshold", "mag_innov_sharpness", "mag_new_time", "mag_cand_tau",
    "rest_gyr_threshold", "rest_acc_threshold", "rest_hold", "bias_motion_gain",
}

_DERIVED_DOC = {
    "LP_GYR_W": ("1/s", "gyro low-pass exponent factor -2*pi*lp_gyr_hz (alpha = 1 - exp(w dt))"),
    "LP_ACC_W": ("1/s", "accelerometer low-pass exponent factor -2*pi*lp_acc_hz"),
    "LP_MAG_W": ("1/s", "magnetometer low-pass exponent factor -2*pi*lp_mag_hz"),
    "ACC_LP_EARTH_W2": ("1/s^2", "earth-frame 2nd-order low-pass omega^2, omega = 2*pi*acc_lp_earth_hz"),
    "ACC_LP_EARTH_Z2": ("1/s", "earth-frame low-pass 2*damping*omega"),
    "ACC_LP_EARTH_HMAX": ("s", "largest earth-frame low-pass step 1/(4 omega (1 + damping))"),
    "ALIGN_END_S": ("s", "end of coarse alignment: align_settle_s + align_avg_s"),
    "GYR_NOISE2": ("rad^2/s", "gyr_noise^2: tilt/heading variance added per second"),
    "BIAS_NOISE2": ("rad^2/s^3", "bias_noise^2: bias variance added per second"),
    "ACC_NOISE2": ("rad^2 s", "acc_noise^2: tilt measurement variance times dt"),
    "MAG_NOISE2": ("rad^2 s", "mag_noise^2: heading measurement variance times dt"),
    "BIAS_REST_NOISE2": ("rad^2/s", "bias_rest_noise^2: rest-phase bias measurement variance times dt"),
    "INIT_TILT_VAR": ("rad^2", "init_tilt_std^2: tilt variance after alignment"),
    "INIT_YAW_VAR": ("rad^2", "init_yaw_std^2: heading variance after alignment"),
    "INIT_BIAS_VAR": ("(rad/s)^2", "init_bias_std^2: bias variance at start-up"),
}


def _f32(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float32)


def filter_constants(params: FilterParams) -> list[Constant]:
    """All filter constants (user values, then the derived ones the C uses)."""
    p = params.astype(jnp.float32)
    d = jax.device_get(_derived(p))
    out = []
    for s in FilterParams.SPECS:
        out.append(Constant(s.name.upper(), _f32(d["values"][s.name]), s.unit, s.doc, s.name in _USED_DIRECT))
    out.append(Constant("REST_SHARPNESS", _f32(REST_SHARPNESS), "-", "steepness of the rest-detection smooth steps"))
    for name, v, unit, doc in (
        ("GYR_MAX", _K["GYR_MAX"], "rad/s", "input saturation: |gyr| per axis"),
        ("ACC_MAX", _K["ACC_MAX"], "m/s^2", "input saturation: |acc| per axis"),
        ("MAG_MAX", _K["MAG_MAX"], "uT", "input saturation: |mag| per axis"),
        ("TEMP_MIN", _K["TEMP_MIN"], "degC", "input saturation: lowest temperature"),
        ("TEMP_MAX", _K["TEMP_MAX"], "degC", "input saturation: highest temperature"),
        ("DT_MAX", _K["DT_MAX"], "s", "input saturation: longest time step (dt is clipped to [0, DT_MAX])"),
        ("CLIP_FRACTION", _K.get("CLIP_FRACTION", 0.999), "-",
         "a reading at >= this fraction of its sensor's range is clipped (ops.CLIP_FRACTION)"),
        ("GYR_CLIP_STD", _K.get("GYR_CLIP_STD", 10.0), "-",
         "a clipped gyro's unknown excess rate as a standard deviation, in units of its range (ops.GYR_CLIP_STD)"),
    ):
        out.append(Constant(name, _f32(v), unit, doc))
    for k, (unit, doc) in _DERIVED_DOC.items():
        out.append(Constant(k, _f32(d[k]), unit, doc))
    return out


@jax.jit
def _prepare32(c: Calibration) -> Correction:
    return prepare(c)


def calibration_constants(calib: Calibration | Correction | None) -> tuple[bool, int, list[Constant]]:
    """``(enabled, temperature degree K, constants)`` of a calibration (None: identity, off)."""
    if calib is None:
        return False, 0, []
    corr = calib if isinstance(calib, Correction) else _prepare32(calib.astype(jnp.float32))
    corr = jax.device_get(jax.tree.map(lambda a: jnp.asarray(a, jnp.float32), corr))
    k = int(np.asarray(corr.acc_temp_bias).shape[-1])
    items = [
        ("GYR_MINV", corr.gyr_Minv, "-", "inverse gyro scale/misalignment matrix M_g^-1 (row-major)"),
        ("GYR_B", corr.gyr_b, "rad/s", "gyro bias b_g"),
        ("GYR_TEMP_BIAS", corr.gyr_temp_bias, "rad/s/degC^(k+1)", "gyro bias temperature polynomial c[axis][k]"),
        ("GYR_TEMP_SCALE", corr.gyr_temp_scale, "1/degC^(k+1)", "gyro relative scale temperature polynomial s[axis][k]"),
        ("ACC_MINV", corr.acc_Minv, "-", "inverse accelerometer scale/misalignment matrix M_a^-1 (row-major)"),
        ("ACC_B", corr.acc_b, "m/s^2", "accelerometer bias b_a"),
        ("ACC_TEMP_BIAS", corr.acc_temp_bias, "m/s^2/degC^(k+1)", "accelerometer bias temperature polynomial c[axis][k]"),
        ("ACC_TEMP_SCALE", corr.acc_temp_scale, "1/degC^(k+1)", "accelerometer relative scale temperature polynomial"),
        ("MAG_MINV", corr.mag_Minv, "-", "inverse soft-iron matrix M_m^-1 (row-major)"),
        ("MAG_B", corr.mag_b, "uT", "hard-iron offset b_m"),
        ("TEMP_REF", corr.temp_ref, "degC", "reference temperature of the polynomials"),
    ]
    consts = [Constant(n, _f32(v).reshape(-1) if _f32(v).ndim else _f32(v), u, doc) for n, v, u, doc in items]
    return True, k, consts
