"""Gradients of a loss through the whole filter: finite, and equal to central finite
differences for every parameter (float64)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.filter import FilterConfig, FilterParams, scan_filter, to_inputs
from acs_jax.metrics import error_angles

from synth import constant_rate

CFG = FilterConfig()  # the default schedule (corrections every 12th sample), 9-axis


@pytest.fixture(scope="module")
def x64():
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", False)


def make_problem():
    rng = np.random.default_rng(3)
    rec = constant_rate((0.6, -0.4, 0.8), seconds=8.0, fs=100.0, t_static=2.0, rpy0=(0.2, -0.1, 0.4))
    acc = rec.acc + 0.05 * rng.normal(size=rec.acc.shape)
    acc[(rec.t > 4) & (rec.t < 5), 1] += 4.0  # external acceleration: exercises the R gate
    mag = rec.mag + 0.5 * rng.normal(size=rec.mag.shape)
    mag[(rec.t > 5.5) & (rec.t < 6.5)] += np.array([8.0, -3.0, 6.0])  # magnetic disturbance
    gyr = rec.gyr + np.array([0.01, -0.005, 0.008]) + 0.003 * rng.normal(size=rec.gyr.shape)
    return rec.replace(acc=acc, mag=mag, gyr=gyr)


# parameters moved away from saturated regions so every one has a real effect;
# alignment times sit between sample instants so a small step does not cross one
ACTIVE = dict(lp_gyr_hz=40.0, lp_acc_hz=20.0, lp_mag_hz=10.0, align_settle_s=0.513, align_avg_s=0.3055,
              acc_gate_threshold=1.5, acc_gate_sharpness=2.0, mag_norm_sharpness=10.0, mag_dip_sharpness=10.0,
              acc_lp_earth_hz=0.5, mag_ref_tau=5.0, bias_motion_gain=1e-2, rest_gyr_threshold=0.05, acc_noise=0.005,
              bias_noise=1e-3)


def test_gradient_matches_central_differences(x64):
    rec = make_problem()
    x = to_inputs(rec, dtype=jnp.float64)
    qref = jnp.asarray(rec.quat_ref)
    p0 = FilterParams.from_values(ACTIVE, dtype=jnp.float64)

    def loss(raw):
        out = scan_filter(FilterParams.from_raw(raw), CFG.replace(dtype="float64"), x)[1]
        tot, head, inc = error_angles(out.q, qref)
        return jnp.mean(inc**2) + 0.5 * jnp.mean(head**2)

    lf = jax.jit(loss)
    g = jax.jit(jax.grad(loss))(p0.raw)
    for name in FilterParams.names():
        gv = float(g[name])
        assert np.isfinite(gv), name
        eps = 1e-5
        up = dict(p0.raw, **{name: p0.raw[name] + eps})
        dn = dict(p0.raw, **{name: p0.raw[name] - eps})
        fd = (float(lf(up)) - float(lf(dn))) / (2 * eps)
        scale = max(abs(fd), abs(gv), 1e-9)
        assert abs(gv - fd) <= 1e-4 * scale + 1e-12, f"{name}: grad {gv:.6e} vs finite difference {fd:.6e}"


def test_gradients_finite_in_float32_default_params():
    rec = make_problem()
    x = to_inputs(rec)
    qref = jnp.asarray(rec.quat_ref, jnp.float32)

    def loss(p):
        tot, _, _ = error_angles(scan_filter(p, CFG, x)[1].q, qref)
        return jnp.mean(tot**2)

    g = jax.jit(jax.grad(loss))(FilterParams.default())
    for k, v in g.raw.items():
        assert np.isfinite(float(v)), k
    # the influential parameters really have a gradient
    assert abs(float(g.raw["acc_noise"])) > 0 and abs(float(g.raw["gyr_noise"])) > 0
