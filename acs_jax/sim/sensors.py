"""The sensor error model: ideal motion → a realistic :class:`~acs_jax.Recording`.

Pure JAX, differentiable in every error parameter (:class:`SensorErrors`), ``vmap``-able
over units. For each triad (accelerometer, gyro, magnetometer), with true input ``x``
(specific force, rate or field, body frame), ``ΔT = T − T_ref`` (true temperature)::

    y₁ = M x + b + β(t) [+ G f  for the gyro]       (docs/PAPER.md §3, eqs. 1–2; β: bias random walk,
                                                     β_k = β_{k−1} + K √dt ξ; G: g-sensitivity)
    y₂ = (1 + s(ΔT)) ⊙ y₁ + c(ΔT)                   (temperature: s, c polynomials without
                                                     constant term, as in calibration.model)
    y₃ = y₂ + N/√dt · ξ                             (white noise, density N)
    y₄ = LP(y₃)   y_k = a y_{k−1} + (1 − a) x_k,  a = exp(−2π f_c dt)   (analog anti-alias)
    y₅ = y₄(t₀ + k/f_out)                            (sampling at the output data rate: at exact
                                                     times, linear between simulation samples)
    y  = lsb · round(clip(y₅ + σ_adc ξ, −range, range) / lsb)   (saturation, quantisation)

(the magnetometer has no temperature term: ``M`` is its soft iron, ``b`` its hard iron).
The thermometer reads ``T + offset + noise``, quantised. Rounding uses a straight-through
gradient (identity), so gradients flow through the quantiser.

The inverse of the deterministic part is exactly :mod:`acs_jax.calibration.model`, so
:func:`errors_to_calibration` gives the perfect calibration of a unit (it cannot undo
noise, random walk, g-sensitivity, low-pass, quantisation or clipping).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from acs_jax.calibration.model import Calibration, _poly
from acs_jax.recording import Recording
from acs_jax.sim.ideal import IdealMotion
from acs_jax.sim.sensor_spec import SensorSpec, TriadSpec, load_sensor_preset

__all__ = [
    "TriadErrors", "SensorErrors", "SensorModel", "draw_unit", "nominal_unit", "take_unit", "corrupt",
    "corrupt_arrays", "errors_to_calibration", "errors_to_extras", "errors_from_extras", "output_indices",
    "output_samples",
    "load_sensor_preset", "lowpass",
]

_TWO_PI = 6.283185307179586


class TriadErrors(eqx.Module):
    """Error parameters of one triad of one unit (units as in :class:`TriadSpec`)."""

    M: Float[Array, "3 3"]
    b: Float[Array, "3"]
    temp_bias: Float[Array, "3 K"]
    temp_scale: Float[Array, "3 K"]
    noise: Float[Array, "3"]  # white noise density, unit/√Hz
    bias_rw: Float[Array, "3"]  # unit/√s
    lp_hz: Float[Array, "3"]  # 0 = no low-pass
    range: Float[Array, "3"]
    lsb: Float[Array, "3"]  # 0 = no quantisation
    adc_noise: Float[Array, "3"]  # rms, unit


class SensorErrors(eqx.Module):
    """All error parameters of one unit (a batch of units when the leaves have a leading axis)."""

    acc: TriadErrors
    gyr: TriadErrors
    mag: TriadErrors
    gyr_gsens: Float[Array, "3 3"]  # rad/s per m/s²
    temp_ref: Float[Array, ""]  # °C
    temp_offset: Float[Array, ""]  # °C, thermometer offset
    temp_noise: Float[Array, ""]  # °C rms
    temp_lsb: Float[Array, ""]  # °C
    rate_hz: float = eqx.field(static=True, default=100.0)
    has_mag: bool = eqx.field(static=True, default=True)
    name: str = eqx.field(static=True, default="sensor")


# ------------------------------------------------------------------ drawing units
def _triad_draws(degree: int) -> int:
    return 3 + 9 + 3 + 6 * degree


def _draw_triad(t: TriadSpec, z, degree: int) -> TriadErrors:
    """Triad errors from ``z``: :func:`_triad_draws` standard normal numbers."""
    f = jnp.float32
    off = z[3:12].reshape(3, 3) * (1.0 - jnp.eye(3, dtype=f))
    M = jnp.eye(3, dtype=f) + jnp.diag(jnp.asarray(t.scale_std, f) * z[0:3]) + t.misalign_std * off
    b = jnp.asarray(t.bias, f) + jnp.asarray(t.bias_std, f) * z[12:15]
    k = 3 * degree
    tb = jnp.asarray(t.temp_bias_std, f) * z[15:15 + k].reshape(3, degree)
    ts = jnp.asarray(t.temp_scale_std, f) * z[15 + k:15 + 2 * k].reshape(3, degree)
    return TriadErrors(M, b, tb, ts, jnp.asarray(t.noise_density, f), jnp.asarray(t.bias_rw, f),
                       jnp.asarray(t.lowpass_hz, f), jnp.asarray(t.range, f), jnp.asarray(t.lsb, f),
                       jnp.asarray(t.adc_noise_lsb * t.lsb, f))


def _zero_triad(degree: int) -> TriadErrors:
    z3 = jnp.zeros(3)
    zk = jnp.zeros((3, degree))
    return TriadErrors(jnp.eye(3), z3, zk, zk, z3, z3, z3, jnp.full(3, 1e9), z3, z3)


_DRAW_CACHE: dict[int, tuple] = {}


def draw_unit(spec: SensorSpec, key) -> SensorErrors:
    """One unit's errors drawn from the spec's spread (normal, zero mean, the given std).

    ``jax.vmap(lambda k: draw_unit(spec, k))(jax.random.split(key, n))`` is a population.
    Outside a trace the draw is jit-compiled once per spec.
    """
    if isinstance(key, jax.core.Tracer):
        return _draw_unit(spec, key)
    hit = _DRAW_CACHE.get(id(spec))
    if hit is None or hit[0] is not spec:
        hit = (spec, jax.jit(lambda k: _draw_unit(spec, k)))
        _DRAW_CACHE[id(spec)] = hit
    return hit[1](key)


def _draw_unit(spec: SensorSpec, key) -> SensorErrors:
    d = spec.temp_degree
    m = _triad_draws(d)
    f = jnp.float32
    z = jax.random.normal(key, (3 * m + 10,), f)  # one draw: one small kernel to compile
    mag = _draw_triad(spec.mag, z[2 * m:3 * m], d) if spec.mag is not None else _zero_triad(d)
    return SensorErrors(
        acc=_draw_triad(spec.acc, z[0:m], d),
        gyr=_draw_triad(spec.gyr, z[m:2 * m], d),
        mag=mag,
        gyr_gsens=spec.gyr.g_sens_std * z[3 * m:3 * m + 9].reshape(3, 3),
        temp_ref=jnp.asarray(spec.temp_ref, f),
        temp_offset=spec.temp.offset_std * z[3 * m + 9],
        temp_noise=jnp.asarray(spec.temp.noise_std, f),
        temp_lsb=jnp.asarray(spec.temp.lsb, f),
        rate_hz=float(spec.rate_hz),
        has_mag=spec.mag is not None,
        name=spec.name,
    )


def nominal_unit(spec: SensorSpec) -> SensorErrors:
    """The spec's nominal unit: no unit-to-unit spread (deterministic errors at their means)."""
    e = draw_unit(spec, jax.random.PRNGKey(0))

    def nom(tr: TriadErrors, t: TriadSpec | None):
        b = jnp.zeros(3) if t is None else jnp.asarray(t.bias, jnp.float32)
        return eqx.tree_at(lambda x: (x.M, x.b, x.temp_bias, x.temp_scale), tr,
                           (jnp.eye(3), b, jnp.zeros_like(tr.temp_bias), jnp.zeros_like(tr.temp_scale)))

    return eqx.tree_at(lambda x: (x.acc, x.gyr, x.mag, x.gyr_gsens, x.temp_offset), e,
                       (nom(e.acc, spec.acc), nom(e.gyr, spec.gyr), nom(e.mag, spec.mag), jnp.zeros((3, 3)),
                        jnp.zeros(())))


# ------------------------------------------------------------------ the signal chain
def lowpass(x: Float[Array, "N C"], cutoff_hz: Float[Array, "C"], dt) -> Float[Array, "N C"]:
    """First-order low-pass ``y_k = a y_{k−1} + (1 − a) x_k`` (``y_0 = x_0``), per column,
    ``a = exp(−2π f_c dt)``; ``cutoff_hz = 0`` passes the signal through (``lax.scan``)."""
    a = jnp.where(cutoff_hz > 0, jnp.exp(-_TWO_PI * cutoff_hz * dt), 0.0)

    def body(y, xk):
        y = a * y + (1.0 - a) * xk
        return y, y

    return jax.lax.scan(body, x[0], x)[1]


def _quantise(x, lsb):
    safe = jnp.where(lsb > 0, lsb, 1.0)
    q = jnp.where(lsb > 0, jnp.round(x / safe) * safe, x)
    return x + jax.lax.stop_gradient(q - x)


def _analog(e: TriadErrors, x, extra, dT, dt, z, temp_on: bool):
    """Steps y₁–y₃ of the module docstring (before the low-pass); ``z``: (N, 6) standard normals."""
    rw = jnp.cumsum(e.bias_rw * jnp.sqrt(dt) * z[:, :3], axis=0)
    y = jnp.einsum("ij,nj->ni", e.M, x) + e.b + rw + extra
    if temp_on:
        y = (1.0 + _poly(e.temp_scale, dT)) * y + _poly(e.temp_bias, dT)
    return y + e.noise / jnp.sqrt(dt) * z[:, 3:]


def _convert(e: TriadErrors, y, z):
    """Steps after sampling: converter noise, saturation, quantisation; ``z`` standard normals."""
    y = y + e.adc_noise * z
    return _quantise(jnp.clip(y, -e.range, e.range), e.lsb)


def corrupt_arrays(errors: SensorErrors, gyr, acc, mag, temp, dt, key, idx, frac=None):
    """The pure-JAX chain on arrays at the simulation rate (step ``dt``, s); returns the
    readings ``(gyr, acc, mag, temp)`` at the output samples ``idx`` (with ``frac``: at
    ``idx + frac`` simulation steps, linear between samples ``idx`` and ``idx + 1``; see
    :func:`output_samples`). Differentiable in ``errors``; ``jax.vmap`` over a batch of units."""
    k = jax.random.split(key, 2)
    zs = jax.random.normal(k[0], (gyr.shape[0], 18), gyr.dtype)
    zo = jax.random.normal(k[1], (idx.shape[0], 10), gyr.dtype)
    dT = (temp - errors.temp_ref)[:, None]
    yg = _analog(errors.gyr, gyr, jnp.einsum("ij,nj->ni", errors.gyr_gsens, acc), dT, dt, zs[:, 0:6], True)
    ya = _analog(errors.acc, acc, 0.0, dT, dt, zs[:, 6:12], True)
    ym = _analog(errors.mag, mag, 0.0, dT, dt, zs[:, 12:18], False)
    lp = lowpass(jnp.concatenate([yg, ya, ym], axis=1),
                 jnp.concatenate([errors.gyr.lp_hz, errors.acc.lp_hz, errors.mag.lp_hz]), dt)
    temp_o = temp[idx]
    if frac is None:
        lp = lp[idx]
    else:  # the ADC samples between two simulation samples (frac = 0 gives sample idx exactly)
        nxt = jnp.minimum(idx + 1, lp.shape[0] - 1)
        f = frac[:, None].astype(lp.dtype)
        lp = lp[idx] * (1.0 - f) + lp[nxt] * f
        temp_o = temp_o * (1.0 - frac) + temp[nxt] * frac
    g = _convert(errors.gyr, lp[:, 0:3], zo[:, 0:3])
    a = _convert(errors.acc, lp[:, 3:6], zo[:, 3:6])
    m = _convert(errors.mag, lp[:, 6:9], zo[:, 6:9])
    t = temp_o + errors.temp_offset + errors.temp_noise * zo[:, 9]
    return g, a, m, _quantise(t, errors.temp_lsb)


_corrupt_jit = jax.jit(corrupt_arrays)


def _bucket(n: int) -> int:
    """Smallest 2^k ≥ n, and at least 4096 (short runs all share one compiled shape)."""
    return max(4096, 1 << int(np.ceil(np.log2(max(n, 1)))))


def output_indices(t: np.ndarray, rate_hz: float | None) -> np.ndarray:
    """Indices of the simulation samples the ADC takes at ``rate_hz`` (all if ``None`` or
    not below the simulation rate): the nearest sample to ``t₀ + k / rate_hz``."""
    n = t.shape[0]
    if n < 2 or rate_hz is None:
        return np.arange(n)
    fs = 1.0 / float(np.median(np.diff(t)))
    if rate_hz >= fs * (1 - 1e-9):
        return np.arange(n)
    dur = t[-1] - t[0]
    k = np.arange(int(np.floor(dur * rate_hz + 1e-9)) + 1)
    idx = np.round(k * fs / rate_hz).astype(np.int64)
    return np.unique(idx[idx < n])


def output_samples(t: np.ndarray, rate_hz: float | None):
    """Where the ADC samples at ``rate_hz``: ``(idx, frac, t_out)``, the exact times
    ``t_out = t₀ + k / rate_hz`` (s, from ``t₀``; ``k = 0, 1, …`` while within the
    simulation) and, for each, the simulation sample ``idx`` at or before it and the
    fraction ``frac`` ∈ [0, 1) of the step to the next one.

    A real ADC samples on a steady clock: at a rate that does not divide the simulation
    rate (107 Hz from 600 Hz) the nearest simulation sample (:func:`output_indices`) would
    put the samples 5 or 6 steps apart, a recording whose median rate is 100 or 120 Hz and
    whose gyro a fixed-step peer integrates with the wrong step. ``frac`` is ``None`` where
    the rate divides the simulation rate (``f_sim / rate`` within 10⁻³ of an integer ``m``:
    every ``m``-th simulation sample is a steady clock in the simulation's own time, whose
    steps may carry rounding, e.g. the hexapod's float32 clock); the samples are then those
    of :func:`output_indices`, exactly.
    """
    t = np.asarray(t, np.float64)
    n = t.shape[0]
    idx = output_indices(t, rate_hz)
    if n < 2 or rate_hz is None or len(idx) == n:
        return idx, None, t[idx] - t[0]
    ratio = 1.0 / (float(np.median(np.diff(t))) * float(rate_hz))
    if abs(ratio - round(ratio)) < 1e-3:
        return idx, None, t[idx] - t[0]
    k = np.arange(int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1)
    t_out = k / float(rate_hz)
    pos = np.interp(t_out, t - t[0], np.arange(n, dtype=np.float64))  # fractional sample index
    i0 = np.clip(np.floor(pos + 1e-6), 0, n - 1).astype(np.int64)
    frac = np.clip(pos - i0, 0.0, None)
    frac[frac < 1e-6] = 0.0
    return i0, frac, t_out


def _nlerp(q: np.ndarray, idx: np.ndarray, frac: np.ndarray | None) -> np.ndarray:
    """Unit quaternions at ``idx + frac`` samples (normalised linear interpolation on the
    short arc; ``q[idx]`` itself where ``frac`` is 0)."""
    q0 = q[idx]
    if frac is None:
        return q0
    q1 = q[np.minimum(idx + 1, q.shape[0] - 1)]
    q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
    qi = q0 * (1.0 - frac[:, None]) + q1 * frac[:, None]
    qi /= np.linalg.norm(qi, axis=1, keepdims=True)
    return np.where((frac > 0)[:, None], qi, q0)


def _remap_sections(extras: dict, idx: np.ndarray, n: int) -> dict:
    """Extras at the output samples: per-sample arrays (first axis = ``n``) are sampled
    at ``idx``, ``sections`` re-indexed."""
    ex = {k: (v[idx] if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == n else v) for k, v in extras.items()}
    if "sections" in ex:
        ex["sections"] = [[s, int(np.searchsorted(idx, a)), int(np.searchsorted(idx, b))] for s, a, b in ex["sections"]]
    return ex


def errors_to_extras(errors: SensorErrors) -> dict[str, np.ndarray]:
    """Flat ``{"err_<path>": array}`` of every error parameter (saved by ``save_npz``)."""
    out = {}
    for tri in ("acc", "gyr", "mag"):
        te = getattr(errors, tri)
        for f in TriadErrors.__dataclass_fields__:
            out[f"err_{tri}_{f}"] = np.asarray(getattr(te, f), np.float64)
    for f in ("gyr_gsens", "temp_ref", "temp_offset", "temp_noise", "temp_lsb"):
        out[f"err_{f}"] = np.asarray(getattr(errors, f), np.float64)
    return out


def errors_from_extras(extras: dict, rate_hz: float = 100.0, name: str = "sensor") -> SensorErrors:
    """Inverse of :func:`errors_to_extras` (e.g. from a loaded recording's ``extras``)."""
    f = jnp.float32

    def tri(p):
        return TriadErrors(*(jnp.asarray(extras[f"err_{p}_{k}"], f) for k in TriadErrors.__dataclass_fields__))

    return SensorErrors(tri("acc"), tri("gyr"), tri("mag"), *(jnp.asarray(extras[f"err_{k}"], f) for k in
                        ("gyr_gsens", "temp_ref", "temp_offset", "temp_noise", "temp_lsb")),
                        rate_hz=float(extras.get("rate_hz", rate_hz)), has_mag=bool(extras.get("has_mag", True)),
                        name=str(extras.get("sensor", name)))


def corrupt(errors: SensorErrors, ideal: IdealMotion, key, rate_hz: float | None = None) -> Recording:
    """A :class:`Recording` of ``ideal`` seen by the unit ``errors``.

    ``rate_hz``: output data rate (default: the unit's ``rate_hz``); the readings are taken at
    the exact times ``k / rate_hz`` (:func:`output_samples`: linear between simulation samples
    where the rate does not divide the simulation rate; the truth ``quat_ref`` likewise, by
    normalised linear interpolation; per-sample extras and ``eval_mask`` from the nearest
    simulation sample). ``quat_ref`` is the truth; ``extras`` holds
    the ideal extras (``sections`` re-indexed to the output samples), the true error
    parameters (``err_*``, see :func:`errors_to_extras`) and ``sensor``, ``rate_hz``,
    ``sim_rate_hz``. Per-sample arrays in the ideal extras are sampled like the signals.
    """
    t = np.asarray(ideal.t, np.float64)
    rate = errors.rate_hz if rate_hz is None else float(rate_hz)
    idx, frac, t_out = output_samples(t, rate)
    near = idx if frac is None else np.minimum(idx + (frac >= 0.5), t.shape[0] - 1)  # per-sample extras
    dt = float(np.median(np.diff(t))) if t.shape[0] > 1 else 1.0 / rate
    # pad to power-of-two buckets (edge values), so runs of similar length share one compile
    n, m = t.shape[0], idx.shape[0]
    nb, mb = _bucket(n), _bucket(m)

    def pad(x):
        x = np.asarray(x, np.float32)
        return jnp.asarray(np.pad(x, [(0, nb - n)] + [(0, 0)] * (x.ndim - 1), mode="edge"))

    idx_p = jnp.asarray(np.pad(idx, (0, mb - m), mode="edge"))
    frac_p = None if frac is None else jnp.asarray(np.pad(frac, (0, mb - m), mode="edge"), jnp.float32)
    g, a, m_, T = _corrupt_jit(errors, pad(ideal.gyr), pad(ideal.acc), pad(ideal.mag), pad(ideal.temp),
                               jnp.asarray(dt, jnp.float32), key, idx_p, frac_p)
    g, a, m_, T = g[:m], a[:m], m_[:m], T[:m]
    ex = _remap_sections(ideal.extras, near, t.shape[0])
    ex.update(errors_to_extras(errors))
    true_temp = np.asarray(ideal.temp, np.float64)
    true_temp = true_temp[idx] if frac is None else np.interp(t_out, t - t[0], true_temp)
    ex.update({"sensor": errors.name, "rate_hz": rate, "sim_rate_hz": 1.0 / dt, "has_mag": errors.has_mag,
               "true_temp": true_temp})
    return Recording(
        t=t_out,
        gyr=np.asarray(g, np.float64),
        acc=np.asarray(a, np.float64),
        mag=np.asarray(m_, np.float64) if errors.has_mag else None,
        temp=np.asarray(T, np.float64),
        quat_ref=_nlerp(np.asarray(ideal.quat, np.float64), idx, frac),
        eval_mask=None if ideal.eval_mask is None else np.asarray(ideal.eval_mask, bool)[near],
        name=ideal.name,
        frame="enu",
        source=f"sim:{ideal.name}:{errors.name}",
        extras=ex,
    )


def errors_to_calibration(errors: SensorErrors) -> Calibration:
    """The perfect :class:`Calibration` of a unit: its true ``M``, ``b`` and temperature
    polynomials, with ``temp_ref`` shifted by the thermometer offset (the correction sees
    the *measured* temperature)."""
    return Calibration(
        acc_M=errors.acc.M, acc_b=errors.acc.b, gyr_M=errors.gyr.M, gyr_b=errors.gyr.b,
        mag_M=errors.mag.M, mag_b=errors.mag.b, temp_ref=errors.temp_ref + errors.temp_offset,
        acc_temp_bias=errors.acc.temp_bias, acc_temp_scale=errors.acc.temp_scale,
        gyr_temp_bias=errors.gyr.temp_bias, gyr_temp_scale=errors.gyr.temp_scale,
    )


def take_unit(population: SensorErrors, k: int) -> SensorErrors:
    """Unit ``k`` of a population (leaves with a leading unit axis)."""
    return jax.tree.map(lambda a: a[k], population)


class SensorModel:
    """Convenience wrapper: ``SensorModel("nesl_ars").draw(key)`` / ``.population(key, n)``."""

    def __init__(self, spec: SensorSpec | str):
        self.spec = load_sensor_preset(spec) if isinstance(spec, str) else spec

    def draw(self, key) -> SensorErrors:
        return draw_unit(self.spec, key)

    def population(self, key, n: int) -> SensorErrors:
        """``n`` units (leaves with a leading axis of size ``n``)."""
        return jax.vmap(lambda k: draw_unit(self.spec, k))(jax.random.split(key, n))

    def corrupt(self, errors: SensorErrors, ideal: IdealMotion, key, rate_hz=None) -> Recording:
        return corrupt(errors, ideal, key, rate_hz)
