"""Gradients of the tuning objective: central finite differences on a real BROAD excerpt
(float64), and joint calibration recovering a known gyro bias on synthetic data."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import data_root, free_compiled_code, needs_data
from acs_jax.calibration.model import Calibration
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.params import FilterParams
from acs_jax.tune.free import FreeSet
from acs_jax.tune.losses import LossSpec
from acs_jax.tune.objective import dataset_loss, make_data
from acs_jax.tune.search import quasi_newton
from acs_jax.tune.synthetic import synthetic_recording

T = 2000
CHUNK = 100
FREE = FreeSet(("acc_noise", "gyr_noise", "mag_noise", "acc_gate_threshold"), ("gyr_b",))
SPEC = LossSpec(w_total=1.0, reduce="rmse")
CFG = FilterConfig(dtype="float64")  # default schedule (correct_every 12), 9-axis


@pytest.fixture(scope="module")
def vg():
    """One compiled float64 value_and_grad, shared by the tests (theta, data) -> (loss, grad).

    float64 is switched on for this module's tests only (restored at teardown). It starts
    from empty JAX caches: in a full-suite run, compiling this float64 gradient after
    everything the earlier modules compiled crashed inside XLA (tests/conftest.py)."""
    free_compiled_code()
    ctx = jax.enable_x64(True)
    ctx.__enter__()
    # the filter's own online bias estimate is frozen: it would absorb part of the calibration
    # bias (how much depends on correct_every), and the test is about the calibration gradient
    base = FilterParams.default(jnp.float64).replace(bias_motion_gain=1e-9, init_bias_std=1e-6, bias_noise=1e-9)
    calib = Calibration.identity(jnp.float64)

    @jax.jit
    def f(theta, data):
        def loss(th):
            p, c = FREE.merge(th, base, calib)
            return dataset_loss(p, CFG, c, data, SPEC, CHUNK)[0]

        return jax.value_and_grad(loss)(theta)

    yield f, FREE.theta(base, calib)
    ctx.__exit__(None, None, None)


def _data(rec):
    return make_data([rec], CHUNK, dtype=jnp.float64, length=T)


@needs_data("broad/02_undisturbed_slow_rotation_B.hdf5")
def test_gradient_matches_central_differences_on_broad(vg):
    from acs_jax.io.broad import load_broad

    rec = load_broad(data_root() / "broad/02_undisturbed_slow_rotation_B.hdf5").slice(10500, 10500 + T)
    assert rec.mask().sum() > 500
    f, theta = vg
    data = _data(rec)
    assert data.q_ref.dtype == jnp.float64
    theta = jax.tree.map(lambda a: a + 0.0, theta)
    theta["calib"]["gyr_b"] = jnp.asarray([0.002, -0.001, 0.003])
    v, g = f(theta, data)
    assert np.isfinite(float(v)) and float(v) > 0
    leaves, td = jax.tree.flatten(theta)
    gl = jax.tree.leaves(g)
    h = 1e-6
    for li, (x, gx) in enumerate(zip(leaves, gl)):
        x = np.asarray(x)
        for k in range(x.size):
            def at(d):
                xs = x.copy().reshape(-1)
                xs[k] += d
                new = list(leaves)
                new[li] = jnp.asarray(xs.reshape(x.shape))
                return float(f(jax.tree.unflatten(td, new), data)[0])

            fd = (at(h) - at(-h)) / (2 * h)
            an = float(np.asarray(gx).reshape(-1)[k])
            assert abs(an - fd) <= 1e-5 * max(abs(fd), 1e-3) + 1e-9, (li, k, an, fd)


def test_joint_calibration_recovers_known_gyro_bias(vg):
    f, theta = vg
    true_b = np.array([0.01, -0.02, 0.015])
    rec = synthetic_recording(seconds=T / 100.0, gyr_bias=tuple(true_b), seed=3)
    data = _data(rec)

    def vg_b(x):
        th = {"filter": theta["filter"], "calib": {"gyr_b": jnp.asarray(x)}}
        v, g = f(th, data)
        return float(v), np.asarray(g["calib"]["gyr_b"])

    f0 = vg_b(np.zeros(3))[0]
    x, fbest, n, _ = quasi_newton(vg_b, np.zeros(3), max_evals=25, max_step=0.02)
    assert fbest < 0.3 * f0
    np.testing.assert_allclose(x, true_b, atol=1e-3)  # measured: within 2.5e-4 (N = 1 and N = 12)
