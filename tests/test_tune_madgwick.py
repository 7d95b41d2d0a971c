"""Madgwick baseline against the `ahrs` package, and gradient tuning of β against a grid."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.filter import to_inputs
from acs_jax.metrics import error_angles
from acs_jax.tune.losses import LossSpec, reduce_losses, sample_loss
from acs_jax.tune.madgwick import MadgwickParams, madgwick_init, madgwick_run, madgwick_step
from acs_jax.tune.objective import make_data
from acs_jax.tune.search import grid_search, quasi_newton
from acs_jax.tune.synthetic import synthetic_recording


@pytest.fixture(scope="module")
def rec():
    return synthetic_recording(seconds=15.0, rate=100.0, seed=5, gyr_bias=(0.004, -0.003, 0.002), gyr_std=0.01,
                               acc_std=0.4)


def test_madgwick_6d_matches_ahrs(rec):
    ahrs = pytest.importorskip("ahrs")
    p = MadgwickParams.from_values({"beta": 0.08})
    q = np.asarray(madgwick_run(p, to_inputs(rec), use_mag=False), float)
    peer = ahrs.filters.Madgwick(gyr=rec.gyr, acc=rec.acc, frequency=100.0, gain=0.08, q0=q[0]).Q
    tot = np.asarray(error_angles(jnp.asarray(q), jnp.asarray(peer, q.dtype))[0])
    assert np.rad2deg(tot.max()) < 0.2  # float32 against float64
    other = ahrs.filters.Madgwick(gyr=rec.gyr, acc=rec.acc, frequency=100.0, gain=0.16, q0=q[0]).Q
    assert np.rad2deg(np.asarray(error_angles(jnp.asarray(q), jnp.asarray(other, q.dtype))[0]).max()) > 1.0
    # and it tracks the truth (sanity): inclination within a few degrees
    inc = np.asarray(error_angles(jnp.asarray(q), jnp.asarray(rec.quat_ref, q.dtype))[2])
    assert np.rad2deg(np.sqrt(np.mean(inc[rec.mask()] ** 2))) < 3.0


def test_gradient_reaches_grid_optimum_with_20x_fewer_evaluations(rec):
    spec = LossSpec.for_6d()
    data = make_data([rec], 100)

    x = jax.tree.map(lambda a: a[0], data.inputs)  # the one recording (padded to a multiple of 100)

    def loss(raw):
        # the tuner's loss (masked sum of the 6D sample loss, reduced per recording) over a
        # 6D Madgwick scan; the filter's driver serves FilterParams only
        p = MadgwickParams.from_raw({"beta": raw})
        q = jax.lax.scan(lambda st, xi: madgwick_step(p, st, xi, None, False), madgwick_init(p), x)[1].q
        m = data.mask[0]
        ell = jnp.sum(jnp.where(m, sample_loss(spec, q, data.q_ref[0]), 0.0))
        return reduce_losses(spec, ell[None], jnp.sum(m).astype(ell.dtype)[None])[0]

    vg = jax.jit(jax.value_and_grad(loss))
    batch = jax.jit(jax.vmap(loss))
    grid = np.linspace(np.log(0.003), np.log(1.0), 161)
    xg, fg, n_grid, F = grid_search(lambda X: batch(jnp.asarray(X[:, 0], jnp.float32)), [grid])
    assert 0 < np.argmin(F) < len(grid) - 1  # interior optimum
    def vg_np(x):
        v, g = vg(jnp.float32(x[0]))
        return float(v), np.atleast_1d(np.asarray(g, float))

    x, f, n_grad, _ = quasi_newton(vg_np,
                                   np.array([np.log(0.1)]), max_evals=8)
    assert f <= 1.02 * fg
    assert n_grid >= 20 * n_grad
