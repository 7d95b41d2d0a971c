"""The one scan driver: ``scan(params, config, inputs, reducer)``.

Every caller — one recording, a padded batch, a P × R sweep, the tuner's loss — runs the
filter through :func:`scan`. It

1. saturates the inputs for the whole chunk (vectorised, outside the time loop);
2. scans :func:`acs_jax.filter.step.step` over the time axis (axis 0) of ``inputs``, with each
   sample's coefficients (:func:`~acs_jax.filter.ops.coefficients`: one ``exp`` per lane)
   computed inside the loop — a ``(T, P, R)`` array of them, built before the loop, cost
   5 % of the batched kernel's speed on a CPU (``benchmarks/RESULTS.md``, session 7);
3. hands every step's :class:`~acs_jax.filter.state.Output` to a **reducer**, which decides
   what survives the loop: every output (:class:`Outputs`, :class:`Quaternions`), the BROAD
   metric sums (:class:`MetricSums`) or the tuner's loss sums
   (:class:`acs_jax.tune.objective.LossSums`). Nothing else is kept per sample.

It is written for one lane; batches ``jax.vmap`` it (``vmap`` of a scan is a scan of the
``vmap``-ed step). Lanes that share the correction schedule (started together, one
``correct_every``) pass the shared ``clock`` (the schedule phase at the chunk's start,
unbatched) with ``aligned=True``: the driver then branches once per step for all lanes
(``lax.cond`` on the unbatched clock), instead of every lane computing both kinds of step.
``checkpoint=C`` scans in chunks of ``C`` samples with ``jax.checkpoint`` around each chunk
(reverse mode stores ``T/C`` states plus one chunk of residuals; for gradients).

A reducer has ``init(dtype) -> carry``, ``update(p, carry, out, sample, aux) -> (carry, y)``
(``p`` the unwrapped parameters, ``aux`` the reducer's per-sample data, ``y`` the per-sample
output or None) and ``finish(carry, ys) -> result``. Results of consecutive chunks combine
by :meth:`combine` (sums add, outputs concatenate).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from acs_jax.calibration.model import Calibration, prepare
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.inputs import Inputs
from acs_jax.filter.ops import coefficients, saturate
from acs_jax.filter.params import FilterParams
from acs_jax.filter.state import Output, State, init
from acs_jax.filter.step import schedule_tick, step
from acs_jax.metrics import atan2_nonneg, error_angles

__all__ = ["scan", "Reference", "Outputs", "Quaternions", "MetricSums", "Sums"]


class Reference(eqx.Module):
    """Reference attitude per sample: ``quat`` body→ENU (w,x,y,z; NaN where missing),
    ``mask`` True on the samples the metric averages over."""

    quat: Float[Array, "... 4"]
    mask: Bool[Array, "..."]


class Outputs(eqx.Module):
    """Keep every :class:`Output` (result: an ``Output`` with a leading time axis)."""

    def init(self, dtype):
        return ()

    def update(self, p, carry, out, sample, aux):
        return carry, out

    def finish(self, carry, ys):
        return ys

    @staticmethod
    def combine(a, b):
        return jax.tree.map(lambda x, y: jnp.concatenate([x, y], axis=0), a, b)


class Quaternions(Outputs):
    """Keep only the attitude (result: ``(T, 4)`` body→ENU): no diagnostics nobody asked for."""

    def update(self, p, carry, out, sample, aux):
        return carry, out.q


class Sums(eqx.Module):
    """Metric sums: ``sq`` (…, 3) Σ m e² in rad² of (total, heading, inclination), ``n`` Σ m."""

    sq: Float[Array, "... 3"]
    n: Float[Array, "..."]

    def __add__(self, other: "Sums") -> "Sums":
        return Sums(self.sq + other.sq, self.n + other.n)


class MetricSums(eqx.Module):
    """BROAD metric sums (Laidig et al. 2021; :mod:`acs_jax.metrics`): with the error
    angles ``e_k`` of sample ``k`` and the evaluation mask ``m_k`` (``aux``: a
    :class:`Reference`), ``S = Σ m_k e_k²`` and ``N = Σ m_k``; the RMSE is ``√(ΣS/ΣN)``.
    ``fast_atan2``: the polynomial atan2 of :func:`acs_jax.metrics.atan2_nonneg` (batch runs)."""

    fast_atan2: bool = eqx.field(static=True, default=True)

    def init(self, dtype):
        return Sums(jnp.zeros((3,), dtype), jnp.zeros((), dtype))

    def update(self, p, carry, out, sample, aux):
        kw = {"atan2": atan2_nonneg} if self.fast_atan2 else {}
        tot, hd, inc = error_angles(out.q, aux.quat, **kw)
        e = jnp.stack([tot, hd, inc], axis=-1)
        ok = aux.mask & jnp.isfinite(tot)
        return Sums(carry.sq + jnp.where(ok, e * e, 0.0), carry.n + ok.astype(carry.n.dtype)), None

    def finish(self, carry, ys):
        return carry

    @staticmethod
    def combine(a, b):
        return a + b


def scan(params: FilterParams, config: FilterConfig, inputs: Inputs, reducer=Quaternions(), aux=None, *,
         calib: Calibration | None = None, state: State | None = None, q0=None, aligned: bool = False,
         clock=None, checkpoint: int | None = None, unroll: int = 1):
    """Run the filter over ``inputs`` (time axis first) and reduce its outputs.

    Returns ``(final state, reducer result)``. ``state`` continues an earlier chunk
    (else :func:`~acs_jax.filter.state.init` with ``q0``). ``aux`` (time axis first) is the
    reducer's per-sample data. ``aligned`` (static) promises the state is aligned and has
    seen a sample (:func:`~acs_jax.filter.step.step`); with it ``clock`` (the shared schedule phase, unbatched) makes one ``lax.cond`` per step pick
    the kind of step for all lanes of a ``vmap``. ``checkpoint`` (static) is a chunk length
    dividing the time axis: ``jax.checkpoint`` around each chunk (memory for gradients).
    Not jitted: callers jit it with ``config``, ``reducer``, ``aligned``, ``checkpoint``
    static.
    """
    p = params.unwrap()
    corr = None if calib is None else prepare(calib)
    s0 = init(params, q0) if state is None else state
    x = saturate(inputs)
    dtype = x.dt.dtype

    def one(carry, xs):
        s, r, clk = carry
        xi, ai = xs
        ci = coefficients(p, xi.dt)
        if clk is not None and aligned:
            wrap, clk = schedule_tick(config, clk)
            s, out = jax.lax.cond(wrap, lambda s_: step(p, config, s_, xi, corr, ci, True, True),
                                  lambda s_: step(p, config, s_, xi, corr, ci, True, False), s)
        else:
            s, out = step(p, config, s, xi, corr, ci, aligned)
        r, y = reducer.update(p, r, out, xi, ai)
        return (s, r, clk), y

    clk0 = None if clock is None else jnp.asarray(clock, dtype)
    carry0 = (s0, reducer.init(dtype), clk0)
    xs = (x, aux)
    if checkpoint is None:
        (s, r, _), ys = jax.lax.scan(one, carry0, xs, unroll=unroll)
        return s, reducer.finish(r, ys)

    T = x.dt.shape[0]
    if T % checkpoint:
        raise ValueError(f"scan: time axis {T} is not a multiple of checkpoint={checkpoint}")
    xs = jax.tree.map(lambda a: a.reshape((T // checkpoint, checkpoint) + a.shape[1:]), xs)

    @jax.checkpoint
    def chunk(carry, xc):
        carry, ys = jax.lax.scan(one, carry, xc, unroll=unroll)
        return carry, ys

    (s, r, _), ys = jax.lax.scan(chunk, carry0, xs)
    if ys is not None:
        ys = jax.tree.map(lambda a: a.reshape((T,) + a.shape[2:]), ys)
    return s, reducer.finish(r, ys)
