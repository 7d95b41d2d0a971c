"""Time windows of recordings processed in parallel, with warm-started filter states.

A batch of ``R`` recordings padded to ``n_s · L`` samples is cut into ``R·n_s`` windows
("segments") of ``L`` samples that are filtered *in parallel* (``vmap``): on a CPU or GPU
one ``lax.scan`` step over 300 segments costs little more than over 21 recordings, so a
gradient over all the data takes ``L`` sequential steps instead of ``n_s·L``.

**Warm start.** Segment ``k`` of a recording starts from the filter state at its first
sample, taken (without gradient) from a forward run: :func:`boundary_states` computes the
exact states with the current parameters (one sequential pass, also giving the exact
BROAD RMSE); after each gradient step the final state of segment ``k`` becomes the start
of segment ``k+1`` (:func:`advance_starts`), so the starts follow the parameters as they
move, and are recomputed exactly every ``refresh`` steps. Segment 0 starts from
`acs_jax.filter.state.init` (with gradient: the initial covariances are tunable).
The gradient is truncated at segment boundaries (truncated back-propagation through
time): effects that last longer than one window reach the loss only through the warm
start. With ``L = T`` (one segment) the gradient is exact.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from acs_jax.filter.config import FilterConfig
from acs_jax.filter.scan import MetricSums, Reference, scan
from acs_jax.filter.state import init
from acs_jax.tune.losses import LossSpec, reduce_losses
from acs_jax.tune.objective import TuneData, recording_sums

__all__ = ["SegData", "make_segments", "boundary_states", "segment_loss", "advance_starts"]


class SegData(eqx.Module):
    """Segments of a :class:`TuneData`: fields (R·n_s, L, …); ``rec`` (R·n_s,) recording index,
    ``first`` (R·n_s,) whether a segment is the first of its recording."""

    data: TuneData
    rec: jax.Array
    first: jax.Array
    n_rec: int = eqx.field(static=True)
    n_seg: int = eqx.field(static=True)


def make_segments(data: TuneData, seg_len: int) -> SegData:
    T = data.length
    if T % seg_len:
        raise ValueError(f"padded length {T} is not a multiple of the segment length {seg_len}")
    n_s = T // seg_len
    R = data.n
    cut = lambda a: a.reshape((R * n_s, seg_len) + a.shape[2:])
    inputs, q_ref, mask = jax.tree.map(cut, (data.inputs, data.q_ref, data.mask))
    has_ref = jnp.repeat(data.has_ref, n_s)
    rec = jnp.repeat(jnp.arange(R), n_s)
    first = jnp.tile(jnp.arange(n_s) == 0, R)
    return SegData(TuneData(inputs, q_ref, mask, has_ref), rec, first, R, n_s)


def boundary_states(params, config: FilterConfig, calib, data: TuneData, seg_len: int):
    """Exact filter state at the start of every segment (leading axis R·n_s) and the exact
    per-recording sums of squared (total, heading, inclination) error and the counts
    (one driver call per segment, :class:`~acs_jax.filter.scan.MetricSums`, state carried)."""
    n_s = data.length // seg_len

    def one_rec(inputs, q_ref, mask):
        xs = jax.tree.map(lambda a: a.reshape((n_s, seg_len) + a.shape[1:]), (inputs, q_ref, mask))

        def seg(carry, x):
            s, sums = carry
            inp, qr, m = x
            s_new, d = scan(params, config, inp, MetricSums(fast_atan2=False), Reference(qr, m), calib=calib, state=s)
            return (s_new, sums + d), s

        zero = MetricSums().init(q_ref.dtype)
        (_, sums), starts = jax.lax.scan(seg, (init(params), zero), xs)
        return starts, sums.sq, sums.n

    starts, sq, n = jax.vmap(one_rec)(data.inputs, data.q_ref, data.mask)
    starts = jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:]), starts)
    return starts, sq, n


def segment_loss(params, config: FilterConfig, calib, seg: SegData, idx, starts, spec: LossSpec, chunk: int,
                 rec_weights=None):
    """Loss over the segments ``idx`` (int array) warm-started from ``starts``.

    Returns ``(loss, (per-recording loss, final states of the segments))``.
    """
    sub = jax.tree.map(lambda a: a[idx], seg.data)
    st = jax.tree.map(lambda a: jax.lax.stop_gradient(a[idx]), starts)
    first = seg.first[idx]
    s_init = init(params)
    st = jax.tree.map(lambda a, b: jnp.where(first.reshape((-1,) + (1,) * (b.ndim - 1)), a[None], b), s_init, st)

    def f(i, q, m, h, s):
        return recording_sums(params, config, calib, i, q, m, h, spec, chunk, state=s)

    sums, counts, finals = jax.vmap(f)(sub.inputs, sub.q_ref, sub.mask, sub.has_ref, st)
    r = seg.rec[idx]
    rs = jax.ops.segment_sum(sums, r, num_segments=seg.n_rec)
    rc = jax.ops.segment_sum(counts, r, num_segments=seg.n_rec)
    loss, per = reduce_losses(spec, rs, rc, rec_weights)
    return loss, (per, finals)


def advance_starts(starts, finals, idx, n_seg: int):
    """Final state of segment ``k`` becomes the start of segment ``k+1`` (same recording)."""
    tgt = idx + 1
    total = jax.tree.leaves(starts)[0].shape[0]
    tgt = jnp.where((idx % n_seg) == n_seg - 1, total, tgt)  # out of range: dropped
    return jax.tree.map(lambda s, f: s.at[tgt].set(f.astype(s.dtype), mode="drop"), starts, finals)
