"""The batched hot loop: one time chunk of the filter over a (P parameter sets × R
recordings) grid, with the BROAD metric reduced inside the scan.

Layout: the carried :class:`~acs_jax.filter.State` has leading axes ``(P, R)``; the inputs
of a chunk are time-major ``(Tc, R, ...)`` and shared by all P parameter sets (a sweep
never copies its recordings P times). One scan step is ``vmap_P(vmap_R(step))``.

Metric reduction (BROAD, Laidig et al. 2021): with the error angles
``e_k ∈ {total, heading, inclination}`` of sample ``k`` (see :mod:`acs_jax.metrics`), the
chunk returns ``S = Σ_k m_k e_k²`` (rad²) and ``N = Σ_k m_k`` per pair, where ``m_k`` is the
evaluation mask (and the reference is finite). The RMSE is ``√(ΣS / ΣN)`` over all chunks,
so no (P, R, T, 4) quaternion array is ever written: per sample the loop reads the
inputs and the reference and writes nothing.

``unroll`` is passed to :func:`jax.lax.scan` (several steps per loop iteration: fewer
loop-control round trips on CPU, and on GPU the steps of one iteration fuse into one
kernel so the state stays in registers between them).
"""

from __future__ import annotations

from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from acs_jax.batch.data import Reference
from acs_jax.filter.core import State, _saturate, coefficients, correction_interval, init, step
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.params import FilterParams
from acs_jax.metrics import atan2_nonneg, error_angles

__all__ = ["Sums", "init_grid", "chunk_metric", "chunk_quat", "grid_step", "shared_schedule", "advance_schedule"]


class Sums(eqx.Module):
    """Per-pair metric sums of one chunk: ``sq`` (P, R, 3) Σ m e² in rad² for
    (total, heading, inclination), ``n`` (P, R) Σ m."""

    sq: Float[Array, "P R 3"]
    n: Float[Array, "P R"]


def init_grid(params: FilterParams, R: int) -> State:
    """Initial state of every (p, r) pair: ``params`` has raw leaves of shape (P,)."""
    s = jax.vmap(lambda p: init(p))(params)
    return jax.tree.map(lambda a: jnp.broadcast_to(a[:, None], (a.shape[0], R) + a.shape[1:]), s)


def grid_step(params: FilterParams, state: State, x: Inputs, use_mag: bool, coeffs=None, aligned: bool = False,
              corr_now: bool | None = None):
    """One time step of all pairs: ``params`` (P,), ``state`` (P, R, ...), ``x`` (R, ...);
    ``coeffs`` (P, R) per-sample coefficients precomputed outside the loop (or None);
    ``corr_now`` as in :func:`acs_jax.filter.core.step`."""
    if coeffs is None:
        inner = jax.vmap(lambda p, s, xi: step(p, s, xi, None, use_mag, aligned=aligned, corr_now=corr_now),
                         in_axes=(None, 0, 0))
        return jax.vmap(inner, in_axes=(0, 0, None))(params, state, x)
    inner = jax.vmap(lambda p, s, xi, ci: step(p, s, xi, None, use_mag, ci, aligned=aligned, corr_now=corr_now),
                     in_axes=(None, 0, 0, 0))
    return jax.vmap(inner, in_axes=(0, 0, None, 0))(params, state, x, coeffs)


def shared_schedule(params: FilterParams, state: State):
    """The correction schedule ``[correct_every, phase]`` shared by every pair, or None.

    Pairs started together share it whenever they share ``correct_every`` (the schedule's
    clock runs on every sample, padded ones too). With it the kernels branch once per step
    for all pairs (one ``lax.cond`` on a replicated clock: no lane computes the kind of
    step it does not take) instead of computing both in every lane. Reads concrete (host)
    values: call it outside ``jit``; pass the result as the kernels' ``schedule``.
    """
    n = np.asarray(jax.device_get(correction_interval(params)), np.float64).reshape(-1)
    ph = np.asarray(jax.device_get(state.phase), np.float64).reshape(-1)
    if not (np.all(n == n[0]) and np.all(ph == ph[0])):
        return None
    return np.asarray([n[0], ph[0]], np.float32)


def advance_schedule(schedule, steps: int):
    """The shared schedule after ``steps`` more samples (its clock counts every sample)."""
    if schedule is None:
        return None
    n = float(schedule[0])
    return np.asarray([n, (float(schedule[1]) + steps) % n], np.float32)


def _synced_step(params: FilterParams, state: State, x: Inputs, use_mag: bool, coeffs, aligned: bool, clock):
    """:func:`grid_step`; with a shared schedule (``clock`` = [correct_every, phase], replicated)
    one ``lax.cond`` picks the correction or the propagation-only step for all pairs."""
    if clock is None or not aligned:
        return grid_step(params, state, x, use_mag, coeffs, aligned), clock
    n_every, phase = clock[0], clock[1] + 1.0
    wrap = phase >= n_every
    s, out = jax.lax.cond(wrap, lambda s: grid_step(params, s, x, use_mag, coeffs, True, corr_now=True),
                          lambda s: grid_step(params, s, x, use_mag, coeffs, True, corr_now=False), state)
    return (s, out), jnp.stack([n_every, jnp.where(wrap, 0.0, phase)])


def chunk_coeffs(params: FilterParams, inputs: Inputs):
    """Saturated inputs and their per-sample coefficients, time-major (Tc, P, R), computed
    vectorised before the time loop (as :func:`acs_jax.filter.scan_filter` does)."""
    inputs = _saturate(inputs)
    c = jax.vmap(lambda p: coefficients(p, inputs.dt))(params)  # (P, Tc, R)
    return inputs, jax.tree.map(lambda a: jnp.moveaxis(a, 0, 1), c)


def _metric_sums(q, ref_q, mask):
    tot, hd, inc = error_angles(q, ref_q[None], atan2=atan2_nonneg)
    e = jnp.stack([tot, hd, inc], axis=-1)
    ok = mask[None] & jnp.isfinite(tot)
    sq = jnp.where(ok[..., None], e * e, 0.0)
    return sq, ok.astype(sq.dtype)


@partial(jax.jit, static_argnames=("use_mag", "unroll", "aligned"), donate_argnums=(1,))
def chunk_metric(params: FilterParams, state: State, inputs: Inputs, ref: Reference, use_mag: bool = True,
                 unroll: int = 1, aligned: bool = False, schedule=None) -> tuple[State, Sums]:
    """Scan one chunk (inputs/ref time-major (Tc, R, ...)); returns the new state and the
    chunk's metric :class:`Sums`. ``state`` is donated (updated in place). ``schedule``
    (from :func:`shared_schedule` at this chunk's start; used with ``aligned``) lets every
    step compute only the kind of update it is."""
    P, R = state.t.shape
    dtype = state.t.dtype

    inputs, coeffs = chunk_coeffs(params, inputs)

    def body(carry, xr):
        s, sq, n, clock = carry
        x, c, r = xr
        (s, out), clock = _synced_step(params, s, x, use_mag, c, aligned, clock)
        dsq, dn = _metric_sums(out.q, r.quat, r.mask)
        return (s, sq + dsq, n + dn, clock), None

    clock = None if schedule is None else jnp.asarray(schedule, jnp.float32)
    z = (state, jnp.zeros((P, R, 3), dtype), jnp.zeros((P, R), dtype), clock)
    (state, sq, n, _), _ = jax.lax.scan(body, z, (inputs, coeffs, ref), unroll=unroll)
    return state, Sums(sq, n)


@partial(jax.jit, static_argnames=("use_mag", "unroll", "aligned"), donate_argnums=(1,))
def chunk_quat(params: FilterParams, state: State, inputs: Inputs, use_mag: bool = True,
               unroll: int = 1, aligned: bool = False, schedule=None) -> tuple[State, Float[Array, "Tc P R 4"]]:
    """Scan one chunk and emit the attitude of every sample, (Tc, P, R, 4) body→ENU."""


    inputs, coeffs = chunk_coeffs(params, inputs)

    def body(carry, xc):
        s, clock = carry
        x, c = xc
        (s, out), clock = _synced_step(params, s, x, use_mag, c, aligned, clock)
        return (s, clock), out.q

    clock = None if schedule is None else jnp.asarray(schedule, jnp.float32)
    (state, _), qs = jax.lax.scan(body, (state, clock), (inputs, coeffs), unroll=unroll)
    return state, qs
