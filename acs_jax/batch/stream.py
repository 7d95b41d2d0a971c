"""Streaming drivers: the batched filter over a :class:`~acs_jax.batch.data.Batch`, chunk by chunk in time.

Memory on the device is bounded by one (or ``max_in_flight``) time chunk of inputs plus
the carried state, whatever the recording length: the :class:`~acs_jax.filter.State` is
carried from one chunk to the next (donated, so updated in place), and the outputs are
either reduced on the fly (:func:`run_grid`: BROAD metric sums, added up on the host in
float64) or copied to the host chunk by chunk (:func:`run_quats`).

Results equal those of :func:`acs_jax.filter.run` on each recording alone (the chunk
boundaries do not change the arithmetic: the scan is the same sequence of steps).

Every chunk is :func:`acs_jax.batch.kernel.chunk_metric` / :func:`~acs_jax.batch.kernel.chunk_quat`
(``vmap`` of the one scan driver). Until every lane has finished coarse alignment the
kernel with the alignment branch runs; from the first chunk after that, the aligned kernel
with the shared correction clock (``config.correct_every`` is static, so every lane of a
batch is on one schedule: a sweep over ``correct_every`` runs one batch per value).
"""

from __future__ import annotations

import sys
from collections import deque
from dataclasses import dataclass
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.batch import shard
from acs_jax.batch.data import Batch, Reference
from acs_jax.batch.kernel import chunk_metric, chunk_quat, clock_array, init_grid, schedule_phase, settled
from acs_jax.calibration.model import Calibration
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.params import FilterParams

__all__ = ["GridResult", "as_param_batch", "run_grid", "run_quats"]


@dataclass(frozen=True)
class GridResult:
    """Metric sums of every (parameter set, recording) pair: ``sq`` (P, R, 3) rad² for
    (total, heading, inclination), ``n`` (P, R) evaluated samples."""

    sq: np.ndarray
    n: np.ndarray

    @property
    def rmse_deg(self) -> np.ndarray:
        """(P, R, 3) RMSE in degrees: ``√(Σ m e² / Σ m)`` (0 where nothing was evaluated)."""
        return np.rad2deg(np.sqrt(self.sq / np.maximum(self.n, 1.0)[..., None]))


def as_param_batch(params: FilterParams) -> FilterParams:
    """A FilterParams whose raw leaves have shape (P,) (a single set becomes P = 1)."""
    return jax.tree.map(lambda a: jnp.reshape(jnp.asarray(a), (-1,)), params)


def _n_params(params: FilterParams) -> int:
    return int(np.shape(next(iter(params.raw.values())))[0])


def _progress(total: int, desc: str, enabled: bool | None):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="chunk", file=sys.stderr, disable=(enabled is False), leave=False)


def _layout(P: int, R: int, mesh, shard_axis: str | None) -> str | None:
    if mesh is None or mesh.size == 1 and shard_axis is None:
        return None
    if shard_axis is None:
        return "params" if P >= R else "recordings"
    if shard_axis not in ("params", "recordings"):
        raise ValueError(f"shard_axis must be 'params' or 'recordings', got {shard_axis!r}")
    return shard_axis


def _put_inputs(inp: Inputs, ref: Reference | None, mesh, layout):
    ax = 1 if layout == "recordings" else None  # (Tc, R, ...)
    m = mesh if layout else None
    i = jax.tree.map(lambda a: shard.put(a, m, ax), inp)
    r = None if ref is None else jax.tree.map(lambda a: shard.put(a, m, ax), ref)
    return i, r


def _prepare(params: FilterParams, batch: Batch, mesh, shard_axis):
    params = as_param_batch(params)
    P, R = _n_params(params), batch.R
    layout = _layout(P, R, mesh, shard_axis)
    n_dev = mesh.size if layout else 1
    raw = {k: np.asarray(v) for k, v in params.raw.items()}
    if layout == "params":
        raw = {k: shard.pad_axis(v, 0, n_dev) for k, v in raw.items()}
    if layout == "recordings" and R % n_dev:
        batch = batch.select(list(range(R)) + [R - 1] * ((-R) % n_dev))
    Pp, Rp = next(iter(raw.values())).shape[0], batch.R
    state_host = jax.device_get(init_grid(FilterParams.from_raw({k: jnp.asarray(v) for k, v in raw.items()}), Rp))
    m = mesh if layout else None
    p_ax = 0 if layout == "params" else None
    s_ax = {"params": 0, "recordings": 1, None: None}[layout]
    params_d = FilterParams.from_raw({k: shard.put(v, m, p_ax) for k, v in raw.items()})
    state_d = jax.tree.map(lambda a: shard.put(np.array(a), m, s_ax), state_host)
    return params_d, state_d, batch, layout, (P, R, Pp, Rp)


def _put_calib(calib: Calibration | None, mesh, layout):
    if calib is None:
        return None
    m = mesh if layout else None
    return jax.tree.map(lambda a: shard.put(np.asarray(a), m, None), calib)


class _Schedule:
    """When to switch to the aligned kernel, and the shared clock it gets."""

    def __init__(self, config: FilterConfig, dtype):
        self.config, self.dtype = config, dtype
        self.aligned, self.shared = False, False

    def kernel_args(self, state, start: int) -> dict:
        # once every pair has finished coarse alignment (and seen a sample: a start from q0 is
        # aligned at once), the kernel without the alignment branch gives the same result for
        # less work; with the shared correction clock it also computes only the kind of step
        # each sample is (one branch for all pairs)
        if not self.aligned and settled(state):
            self.aligned = True
            ph = np.asarray(jax.device_get(state.phase), np.float64).reshape(-1)
            # lanes started together share the clock; a state from elsewhere may not
            self.shared = bool(np.all(ph == schedule_phase(self.config, start)))
        clock = clock_array(self.config, start, self.dtype) if self.shared else None
        return {"aligned": self.aligned, "clock": clock}


def run_grid(params: FilterParams, config: FilterConfig, batch: Batch, *, calib: Calibration | None = None,
             chunk: int = 4096, unroll: int = 1, mesh=None, shard_axis: str | None = None,
             progress: bool | None = None, max_in_flight: int = 2) -> GridResult:
    """BROAD metric sums of every pair (P parameter sets × R recordings of ``batch``).

    ``params``: raw leaves of shape (P,) or scalars; ``config`` (static) is shared by all
    pairs (one correction schedule, one 6/9-axis mode; a schedule in Hz is resolved for the
    batch's rate, :meth:`Batch.resolve`). ``calib``: one calibration applied
    to every recording. ``chunk``: time steps per device call. ``mesh`` (from
    :func:`acs_jax.batch.shard.batch_mesh`): shard the ``shard_axis`` (``"params"`` or
    ``"recordings"``; default the longer one) over its devices.
    """
    config = batch.resolve(config)
    params_d, state, batch, layout, (P, R, Pp, Rp) = _prepare(params, batch, mesh, shard_axis)
    calib_d = _put_calib(calib, mesh, layout)
    sq = np.zeros((Pp, Rp, 3), np.float64)
    n = np.zeros((Pp, Rp), np.float64)
    pending: deque = deque()

    def drain(k):
        nonlocal sq, n
        while len(pending) > k:
            s = pending.popleft()
            sq += np.asarray(s.sq, np.float64)
            n += np.asarray(s.n, np.float64)

    starts = range(0, batch.T, chunk)
    sched = _Schedule(config, batch.dtype)
    with _progress(len(starts), "filter", progress) as bar:
        for start in starts:
            inp, ref = _put_inputs(*batch.chunk(start, chunk), mesh, layout)
            state, sums = chunk_metric(params_d, config, state, inp, ref, calib_d, unroll=unroll,
                                       **sched.kernel_args(state, start))
            pending.append(sums)
            drain(max_in_flight)  # bounded queue: at most max_in_flight chunks in flight
            bar.update(1)
        drain(0)
    return GridResult(sq[:P, :R], n[:P, :R])


def run_quats(params: FilterParams, config: FilterConfig, batch: Batch, *, calib: Calibration | None = None,
              chunk: int = 4096, unroll: int = 1, mesh=None, on_chunk: Callable[[int, np.ndarray], None] | None = None,
              progress: bool | None = None) -> np.ndarray | None:
    """Attitude of every sample of every recording with one parameter set.

    Returns (T, R, 4) body→ENU quaternions as NumPy, or, with ``on_chunk``, calls
    ``on_chunk(start, q)`` with each chunk's (n, R, 4) quaternions (n ≤ chunk; nothing
    past the batch end) and returns None — the host then never holds all of them.
    """
    if _n_params(as_param_batch(params)) != 1:
        raise ValueError("run_quats takes one parameter set; use run_grid for several")
    config = batch.resolve(config)
    params_d, state, batch_p, layout, (_, R, _, _) = _prepare(params, batch, mesh, "recordings" if mesh else None)
    calib_d = _put_calib(calib, mesh, layout)
    out = None if on_chunk else np.empty((batch.T, R, 4), np.float32)
    sched = _Schedule(config, batch.dtype)
    with _progress(-(-batch.T // chunk), "filter", progress) as bar:
        for start in range(0, batch.T, chunk):
            inp, _ = _put_inputs(batch_p.chunk(start, chunk)[0], None, mesh, layout)
            state, q = chunk_quat(params_d, config, state, inp, calib_d, unroll=unroll, **sched.kernel_args(state, start))
            stop = min(start + chunk, batch.T)
            qh = np.asarray(q[: stop - start, 0, :R])
            if on_chunk:
                on_chunk(start, qh)
            else:
                out[start:stop] = qh
            bar.update(1)
    return out
