"""Running the filter over whole recordings, in fixed-shape chunks (:func:`acs_jax.filter.scan.scan`).

* :func:`run` — one recording (an :class:`Inputs` with a time axis). The recording is cut
  into chunks of ``chunk`` samples (the last padded with invalid samples), so one compiled
  kernel serves every length and memory stays bounded: only the reducer's result (by
  default every :class:`Output`; :class:`~acs_jax.filter.scan.Quaternions` for the attitude
  alone) leaves the loop.
* :func:`run_batch` — ``vmap`` over a padded batch (leading recording axis).
* :func:`scan_filter` — the un-jitted single-shot scan (for gradients).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.model import Calibration
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.params import FilterParams
from acs_jax.filter.scan import Outputs, scan
from acs_jax.filter.state import Output, State, init

__all__ = ["run", "run_batch", "scan_filter", "resolve_schedule", "DEFAULT_CHUNK"]

DEFAULT_CHUNK = 8192  # samples per compiled chunk


def scan_filter(params: FilterParams, config: FilterConfig, inputs: Inputs, calib: Calibration | None = None,
                q0=None, state: State | None = None) -> tuple[State, Output]:
    """Un-jitted: every output of one scan over the whole of ``inputs``; ``(final state, outputs)``."""
    return scan(params, config, inputs, Outputs(), calib=calib, q0=q0, state=state)


@partial(jax.jit, static_argnames=("config", "reducer"))
def _chunk(params, config, inputs, aux, calib, state, reducer):
    return scan(params, config, inputs, reducer, aux, calib=calib, state=state)


def _pad(a, n: int, fill):
    a = jnp.asarray(a)
    if a.shape[0] == n:
        return a
    pad = jnp.broadcast_to(jnp.asarray(fill, a.dtype), (n - a.shape[0],) + a.shape[1:])
    return jnp.concatenate([a, pad], axis=0)


def run(params: FilterParams, config: FilterConfig, inputs: Inputs, calib: Calibration | None = None, q0=None,
        reducer=Outputs(), aux=None, chunk: int = DEFAULT_CHUNK, state: State | None = None,
        return_state: bool = False):
    """Filter one recording in chunks of ``chunk`` samples; returns the reducer's result
    (by default an :class:`Output` with a leading time axis of the recording's length).

    ``aux`` (time axis first) is passed to the reducer chunk by chunk (padding has
    ``valid = False``; a metric reducer's mask must be False there: pad ``aux`` yourself
    or use :class:`~acs_jax.filter.scan.Reference` with NaN / False fill, done here).
    """
    T = inputs.length
    config = resolve_schedule(config, inputs)
    s = init(params, q0) if state is None else state
    result = None
    for start in range(0, max(T, 1), chunk):
        n = min(chunk, T - start)
        part = jax.tree.map(lambda a: a[start:start + n], inputs)
        if n < chunk:
            last_dt = part.dt[-1] if n else jnp.zeros((), part.dt.dtype)
            part = Inputs(gyr=_pad(part.gyr, chunk, 0.0), acc=_pad(part.acc, chunk, 0.0), mag=_pad(part.mag, chunk, 0.0),
                          temp=_pad(part.temp, chunk, 25.0), dt=_pad(part.dt, chunk, last_dt),
                          valid=_pad(part.valid, chunk, False))
        a = None
        if aux is not None:
            a = jax.tree.map(lambda x: x[start:start + n], aux)
            a = jax.tree.map(lambda x: _pad(x, chunk, False if x.dtype == jnp.bool_ else jnp.nan), a)
        s, r = _chunk(params, config, part, a, calib, s, reducer)
        if n < chunk and isinstance(reducer, Outputs):
            r = jax.tree.map(lambda x: x[:n], r)
        result = r if result is None else reducer.combine(result, r)
    return (s, result) if return_state else result


@partial(jax.jit, static_argnames=("config", "reducer"))
def _batch(params, config, inputs, aux, calib, reducer):
    return jax.vmap(lambda x, a: scan(params, config, x, reducer, a, calib=calib)[1])(inputs, aux)


def run_batch(params: FilterParams, config: FilterConfig, inputs: Inputs, calib: Calibration | None = None,
              reducer=Outputs(), aux=None):
    """Filter a padded batch (``inputs`` fields have a leading recording axis, then time).
    A schedule set in Hz is resolved from the batch's median time step (one rate per batch:
    group recordings by rate, :func:`resolve_schedule` per recording, for mixed rates)."""
    return _batch(params, resolve_schedule(config, inputs), inputs, aux, calib, reducer)


def resolve_schedule(config: FilterConfig, inputs: Inputs) -> FilterConfig:
    """``config`` with ``correct_every`` derived from the valid samples' median time step
    when the schedule is set in Hz (:meth:`FilterConfig.for_dt`); host code, concrete inputs."""
    if config.resolved:
        return config
    dt = np.asarray(inputs.dt)
    valid = np.asarray(inputs.valid)
    return config.for_dt(dt[valid] if valid.any() else dt)
