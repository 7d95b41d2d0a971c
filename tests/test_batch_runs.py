"""Batched, time-chunked runs (``vmap`` of the one scan driver) equal single runs of
``acs_jax.filter.run``; sweep metrics equal a direct computation with ``acs_jax.metrics``
(exact atan2) on the single-run quaternions; a calibration is applied on the batch paths."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.batch import GridResult, make_batch, run_grid, run_quats
from acs_jax.batch.sweep import grid_params
from acs_jax.filter import FilterConfig, FilterParams, run, to_inputs
from acs_jax.metrics import error_angles, rmse_deg
from batch_synth import synth

LENGTHS = (700, 450, 900)
T = max(LENGTHS)
CHUNK = 256  # 900 = 3 full chunks + a padded one
SWEEP_VALUES = (0.05, 0.5)  # acc_noise
CONFIG = FilterConfig()


@pytest.fixture(scope="module")
def recs():
    return [synth(n, seed) for seed, n in enumerate(LENGTHS)]


@pytest.fixture(scope="module")
def params():
    return FilterParams.default()


def single_q(p, r, config=CONFIG, calib=None):
    """One recording alone, through the filter's own driver (padded to T, one chunk: one compile)."""
    return np.asarray(run(p, config, to_inputs(r, length=T), calib, chunk=T).q)[: r.n]


@jax.jit
def _direct(q, q_ref, mask):
    return jnp.stack([rmse_deg(a, mask) for a in error_angles(q, q_ref)])


def direct_metric(q, r):
    """acs_jax.metrics on the single-run quaternions (padded to T: one compile)."""
    pad = T - r.n
    qq = np.pad(q, ((0, pad), (0, 0)), constant_values=1.0)
    qr = np.pad(r.quat_ref, ((0, pad), (0, 0)), constant_values=1.0).astype(np.float32)
    return np.asarray(_direct(jnp.asarray(qq), jnp.asarray(qr), jnp.asarray(np.pad(r.eval_mask, (0, pad)))))


def test_batched_chunked_equals_single(recs, params):
    q = run_quats(params, CONFIG, make_batch(recs), chunk=CHUNK, progress=False)
    assert q.shape == (T, len(recs), 4)
    for j, r in enumerate(recs):
        qs = single_q(params, r)
        np.testing.assert_allclose(q[: r.n, j], qs, atol=2e-6, rtol=0)
        # the filter moved away from the start, so the comparison is not vacuous
        assert np.abs(qs[-1] - qs[0]).max() > 0.1
        # padding samples leave the state untouched: the attitude holds after the end
        assert np.array_equal(q[r.n:, j], np.broadcast_to(q[r.n - 1, j], (T - r.n, 4)))


def test_streamed_to_callback_equals_in_memory(recs, params):
    got = {}
    run_quats(params, CONFIG, make_batch(recs), chunk=CHUNK, on_chunk=lambda s, q: got.__setitem__(s, q), progress=False)
    assert sorted(got) == list(range(0, T, CHUNK))
    assert got[768].shape == (T - 768, len(recs), 4)  # nothing past the end


@pytest.fixture(scope="module")
def sweep_grid(recs, params):
    grid, points = grid_params(params, {"acc_noise": np.asarray(SWEEP_VALUES)})
    return points, run_grid(grid, CONFIG, make_batch(recs), chunk=CHUNK, progress=False)


def test_sweep_pairs_equal_direct(recs, params, sweep_grid):
    points, g = sweep_grid
    assert points.shape == (2, 1) and isinstance(g, GridResult) and g.rmse_deg.shape == (2, len(recs), 3)
    for i, v in enumerate(points[:, 0]):
        p = params.replace(acc_noise=float(v))
        for j, r in enumerate(recs):
            if i == 1 and j == 1:
                continue  # a couple of pairs is enough; each costs a single run
            want = direct_metric(single_q(p, r), r)
            assert want[0] > 0.05  # a non-trivial error to compare
            np.testing.assert_allclose(g.rmse_deg[i, j], want, rtol=2e-4, atol=1e-5)
            assert g.n[i, j] == r.eval_mask.sum()
    # the two parameter sets really give different answers
    assert np.abs(g.rmse_deg[0] - g.rmse_deg[1]).max() > 1e-3


def test_shared_clock_branch_equals_every_lane_deciding():
    """The kernels' one-branch-per-step path (all pairs on the shared correction clock) gives
    what every lane deciding for itself (both kinds of step computed, then selected) gives,
    and the host's clock is the lanes' own."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from _common import synthetic_chunk

    from acs_jax.batch.kernel import chunk_metric, chunk_quat, clock_array, schedule_phase

    cfg = FilterConfig(correct_every=7)
    params, state, inp, ref = synthetic_chunk(3, 2, 300, seed=1)
    state, _ = chunk_metric(params, cfg, state, inp, ref)  # align every pair
    assert bool(jnp.all(state.aligned))
    assert np.all(np.asarray(state.phase) == schedule_phase(cfg, 300)) and schedule_phase(cfg, 300) == 300 % 7
    a = jax.tree.map(lambda x: x.copy(), state)
    sa, qa = chunk_quat(params, cfg, a, inp, clock=clock_array(cfg, 300), aligned=True)
    sb, qb = chunk_quat(params, cfg, state, inp, aligned=True)
    assert qa.shape == (300, 3, 2, 4)
    np.testing.assert_allclose(np.asarray(qa), np.asarray(qb), atol=2e-6, rtol=0)
    assert np.array_equal(np.asarray(sa.phase), np.asarray(sb.phase))
    assert np.all(np.asarray(sb.phase) == schedule_phase(cfg, 600))
    # a wrong clock really changes the answer (the comparison above is not vacuous)
    c = jax.tree.map(lambda x: x.copy(), sb)
    d = jax.tree.map(lambda x: x.copy(), sb)
    _, qc = chunk_quat(params, cfg, c, inp, clock=clock_array(cfg, 600), aligned=True)
    _, qd = chunk_quat(params, cfg, d, inp, clock=clock_array(cfg, 603), aligned=True)
    assert np.abs(np.asarray(qc) - np.asarray(qd)).max() > 1e-5


@pytest.mark.parametrize("n", [1, 5])
def test_batch_over_correct_every_equals_direct(recs, params, n):
    """correct_every is static: one batch per value; each equals single runs with that config."""
    cfg = CONFIG.replace(correct_every=n)
    g = run_grid(params, cfg, make_batch(recs[:1]), chunk=CHUNK, progress=False)
    r = recs[0]
    want = direct_metric(single_q(params, r, cfg), r)
    np.testing.assert_allclose(g.rmse_deg[0, 0], want, rtol=2e-4, atol=1e-5)


def test_sweep_over_correct_every_says_run_one_per_value(params):
    with pytest.raises(KeyError, match="one sweep per value"):
        grid_params(params, {"correct_every": np.asarray([1.0, 5.0])})


def test_batch_with_calibration_equals_single(recs, params):
    """A calibration applied on the batch paths (quaternions and metric) equals single runs with
    it, and really changes the answer."""
    import dataclasses

    from acs_jax.calibration.model import Calibration

    c = dataclasses.replace(Calibration.identity(), gyr_b=jnp.asarray([0.02, -0.01, 0.015], jnp.float32),
                            acc_M=jnp.asarray(np.diag([1.02, 0.99, 1.01]), jnp.float32))
    b = make_batch(recs)
    q = run_quats(params, CONFIG, b, calib=c, chunk=CHUNK, progress=False)
    g = run_grid(params, CONFIG, b, calib=c, chunk=CHUNK, progress=False)
    for j in (0, 2):
        r = recs[j]
        qs = single_q(params, r, calib=c)
        np.testing.assert_allclose(q[: r.n, j], qs, atol=2e-6, rtol=0)
        np.testing.assert_allclose(g.rmse_deg[0, j], direct_metric(qs, r), rtol=2e-4, atol=1e-5)
        assert np.abs(qs - single_q(params, r)).max() > 1e-3


def test_kernel_metric_angles_equal_the_exact_ones():
    """The batch kernels' polynomial atan2 against jnp.arctan2 (acs_jax.metrics.error_angles),
    float32, over random attitude pairs from near-equal to 180° apart."""
    from acs_jax.metrics import atan2_nonneg

    rng = np.random.default_rng(7)
    qa = rng.normal(size=(20000, 4)).astype(np.float32)
    qb = (qa + rng.normal(scale=rng.choice([1e-4, 1e-2, 1.0], size=(20000, 1)), size=(20000, 4))).astype(np.float32)
    qa /= np.linalg.norm(qa, axis=1, keepdims=True)
    qb /= np.linalg.norm(qb, axis=1, keepdims=True)
    qb[:100] = qa[:100]  # zero error
    qb[100:200] = np.array([0, 1, 0, 0], np.float32)  # large errors, up to 180°
    fast_all = error_angles(jnp.asarray(qa), jnp.asarray(qb), atan2=atan2_nonneg)
    for fast, exact in zip(fast_all, error_angles(jnp.asarray(qa), jnp.asarray(qb))):
        np.testing.assert_allclose(np.asarray(fast), np.asarray(exact), atol=1e-6, rtol=0)
    y = jnp.asarray(rng.uniform(0, 5, 10000).astype(np.float32))
    x = jnp.asarray(rng.uniform(0, 5, 10000).astype(np.float32))
    np.testing.assert_allclose(np.asarray(atan2_nonneg(y, x)), np.arctan2(np.asarray(y), np.asarray(x)), atol=3e-7, rtol=0)
    assert float(atan2_nonneg(jnp.float32(0.0), jnp.float32(0.0))) == 0.0
