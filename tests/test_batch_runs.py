"""Batched, time-chunked runs equal single runs of ``acs_jax.filter.run``; sweep metrics
equal a direct computation with ``acs_jax.metrics`` on the single-run quaternions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.batch import GridResult, host_batch, run_grid, run_quats
from acs_jax.batch.sweep import grid_params
from acs_jax.filter import FilterParams, run, to_inputs
from acs_jax.metrics import error_angles, rmse_deg
from batch_synth import synth

LENGTHS = (700, 450, 900)
T = max(LENGTHS)
CHUNK = 256  # 900 = 3 full chunks + a padded one
SWEEP_VALUES = (0.05, 0.5)  # acc_noise; the first is the default


@pytest.fixture(scope="module")
def recs():
    return [synth(n, seed) for seed, n in enumerate(LENGTHS)]


@pytest.fixture(scope="module")
def params():
    return FilterParams.default()


def single_q(p, r):
    """One recording alone, through the unchunked jitted scan (padded to T: one compile)."""
    return np.asarray(run(p, to_inputs(r, length=T)).q)[: r.n]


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
    q = run_quats(params, host_batch(recs), chunk=CHUNK, progress=False)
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
    run_quats(params, host_batch(recs), chunk=CHUNK, on_chunk=lambda s, q: got.__setitem__(s, q), progress=False)
    assert sorted(got) == list(range(0, T, CHUNK))
    assert got[768].shape == (T - 768, len(recs), 4)  # nothing past the end


@pytest.fixture(scope="module")
def sweep_grid(recs, params):
    grid, points = grid_params(params, {"acc_noise": np.asarray(SWEEP_VALUES)})
    return points, run_grid(grid, host_batch(recs), chunk=CHUNK, progress=False)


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


def test_shared_schedule_branch_equals_every_lane_deciding():
    """The kernels' one-branch-per-step path (all pairs on one correction schedule) gives what
    every lane deciding for itself (both kinds of step computed, then selected) gives."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from _common import synthetic_chunk

    from acs_jax.batch.kernel import advance_schedule, chunk_metric, chunk_quat, shared_schedule

    params, state, inp, ref = synthetic_chunk(3, 2, 300, seed=1)
    state, _ = chunk_metric(params, state, inp, ref)  # align every pair
    assert bool(jnp.all(state.aligned))
    sched = shared_schedule(params, state)
    assert sched is not None and sched[0] == 12
    a = jax.tree.map(lambda x: x.copy(), state)
    sa, qa = chunk_quat(params, a, inp, aligned=True, schedule=sched)
    sb, qb = chunk_quat(params, state, inp, aligned=True)
    np.testing.assert_allclose(np.asarray(qa), np.asarray(qb), atol=2e-6, rtol=0)
    assert np.array_equal(np.asarray(sa.phase), np.asarray(sb.phase))
    assert advance_schedule(sched, 300)[1] == float(np.asarray(sb.phase).reshape(-1)[0])
    # parameter sets on different schedules: no shared one
    p2 = jax.tree.map(lambda x: x, params)
    p2.raw["correct_every"] = jnp.asarray([12.0, 5.0, 12.0])
    assert shared_schedule(p2, sb) is None


def test_sweep_over_correct_every_equals_direct(recs, params):
    """A sweep over the correction interval (pairs on different schedules) equals single runs."""
    grid, points = grid_params(params, {"correct_every": np.asarray([1.0, 5.0])})
    g = run_grid(grid, host_batch(recs), chunk=CHUNK, progress=False)
    for i, v in enumerate(points[:, 0]):
        r = recs[0]
        want = direct_metric(single_q(params.replace(correct_every=int(v)), r), r)
        np.testing.assert_allclose(g.rmse_deg[i, 0], want, rtol=2e-4, atol=1e-5)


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
