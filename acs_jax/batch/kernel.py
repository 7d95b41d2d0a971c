"""The batched hot loop: one time chunk of the filter over a (P parameter sets × R
recordings) grid — ``jax.vmap`` over parameter sets and recordings of the one scan driver
(:func:`acs_jax.filter.scan.scan`) with its reducers.

Layout: the carried :class:`~acs_jax.filter.state.State` has leading axes ``(P, R)``; the
inputs of a chunk are time-major ``(Tc, R, ...)`` (:meth:`acs_jax.batch.data.Batch.chunk`)
and shared by all P parameter sets (a sweep never copies its recordings P times). ``vmap``
of the scan is a scan of ``vmap_P(vmap_R(step))`` (the inputs are saturated for the whole
chunk before the time loop, inside the driver).

Reducers: :class:`~acs_jax.filter.scan.MetricSums` (:func:`chunk_metric`: the BROAD metric
sums ``S = Σ_k m_k e_k²`` and ``N = Σ_k m_k`` per pair, Laidig et al. 2021, with the
polynomial atan2; the RMSE is ``√(ΣS / ΣN)`` over all chunks, so no (P, R, T, 4) quaternion
array is ever written) and :class:`~acs_jax.filter.scan.Quaternions` (:func:`chunk_quat`).

**The shared clock.** Lanes started together share the correction schedule (its clock
counts every sample from the first, padding included; the period is the static
``config.correct_every``). Once every lane has finished coarse alignment (and seen a
sample), the kernels get ``aligned=True`` and ``clock`` (the schedule phase at the chunk's
start, one unbatched scalar): one ``lax.cond`` per step then runs either the correction or the propagation-only
step for all lanes, instead of every lane computing both and selecting. ``clock=None``
with ``aligned=True`` lets every lane decide for itself (same results).

A calibration (``calib``: one :class:`~acs_jax.calibration.model.Calibration` for all
recordings) is applied on every path.

``unroll`` is passed to :func:`jax.lax.scan` (several steps per loop iteration: fewer
loop-control round trips on CPU; on GPU the steps of one iteration fuse into one kernel).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.filter.config import FilterConfig
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.params import FilterParams
from acs_jax.filter.scan import MetricSums, Quaternions, Reference, Sums, scan
from acs_jax.filter.state import State, init

__all__ = ["Sums", "init_grid", "chunk_metric", "chunk_quat", "grid_scan", "schedule_phase", "settled"]


def init_grid(params: FilterParams, R: int) -> State:
    """Initial state of every (p, r) pair: ``params`` has raw leaves of shape (P,)."""
    s = jax.vmap(lambda p: init(p))(params)
    return jax.tree.map(lambda a: jnp.broadcast_to(a[:, None], (a.shape[0], R) + a.shape[1:]), s)


def settled(state: State) -> bool:
    """Whether every lane of ``state`` may take the kernels' ``aligned=True`` (the promise of
    :func:`acs_jax.filter.step.step`: coarse alignment finished **and** a sample seen; a start
    from ``q0`` is aligned before its first sample). Reads the state back to the host."""
    return bool(jnp.all(state.aligned & state.started))


def schedule_phase(config: FilterConfig, samples: int) -> int:
    """The shared schedule clock after ``samples`` samples since the start (it counts every
    sample; corrections when it wraps at ``correct_every``)."""
    return int(samples) % int(config.samples_per_correction)


def grid_scan(params: FilterParams, config: FilterConfig, state: State, inputs: Inputs, reducer, aux=None, *,
              calib=None, aligned: bool = False, clock=None, unroll: int = 1, per_sample: bool = False):
    """``vmap_P vmap_R`` of :func:`~acs_jax.filter.scan.scan` (not jitted): ``params`` (P,),
    ``state`` (P, R, ...), ``inputs``/``aux`` time-major (Tc, R, ...) shared by all P.
    Returns ``(state (P, R, ...), result)``; per-lane results get leading axes (P, R), or
    with ``per_sample`` (a reducer with per-sample outputs) time-major (Tc, P, R, ...)."""

    def lane(p, s, x, a):
        return scan(p, config, x, reducer, a, calib=calib, state=s, aligned=aligned, clock=clock, unroll=unroll)

    out_axes = (0, 1) if per_sample else 0
    over_r = jax.vmap(lane, in_axes=(None, 0, 1, None if aux is None else 1), out_axes=out_axes)
    over_p = jax.vmap(over_r, in_axes=(0, 0, None, None), out_axes=out_axes)
    return over_p(params, state, inputs, aux)


@partial(jax.jit, static_argnames=("config", "unroll", "aligned"), donate_argnums=(2,))
def chunk_metric(params: FilterParams, config: FilterConfig, state: State, inputs: Inputs, ref: Reference,
                 calib=None, clock=None, unroll: int = 1, aligned: bool = False) -> tuple[State, Sums]:
    """Scan one chunk (inputs/ref time-major (Tc, R, ...)); returns the new state and the
    chunk's metric :class:`~acs_jax.filter.scan.Sums` (``sq`` (P, R, 3), ``n`` (P, R)).
    ``state`` is donated (updated in place). ``clock`` (with ``aligned``): the shared
    schedule phase at this chunk's start (:func:`schedule_phase`)."""
    return grid_scan(params, config, state, inputs, MetricSums(fast_atan2=True), ref, calib=calib, aligned=aligned,
                     clock=clock, unroll=unroll)


@partial(jax.jit, static_argnames=("config", "unroll", "aligned"), donate_argnums=(2,))
def chunk_quat(params: FilterParams, config: FilterConfig, state: State, inputs: Inputs, calib=None, clock=None,
               unroll: int = 1, aligned: bool = False):
    """Scan one chunk and emit the attitude of every sample, (Tc, P, R, 4) body→ENU."""
    return grid_scan(params, config, state, inputs, Quaternions(), None, calib=calib, aligned=aligned, clock=clock,
                     unroll=unroll, per_sample=True)


def clock_array(config: FilterConfig, samples: int, dtype=jnp.float32):
    """:func:`schedule_phase` as the unbatched scalar the kernels take."""
    return np.asarray(schedule_phase(config, samples), dtype)
