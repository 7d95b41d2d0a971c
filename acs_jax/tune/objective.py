"""The tuning objective: the filter scanned over whole recordings, with bounded memory.

**Chunked, checkpointed scan** (the one driver, :func:`acs_jax.filter.scan.scan` with
``checkpoint=C`` and the :class:`LossSums` reducer). A recording of ``T`` samples is padded (invalid samples)
to ``n_c · C`` and reshaped to ``(n_c, C)``. An outer ``lax.scan`` runs over the ``n_c``
chunks; its body — an inner ``lax.scan`` of :func:`acs_jax.filter.step.step` over ``C``
samples that accumulates the masked loss sum — is wrapped in ``jax.checkpoint``. Reverse
mode then stores only the filter state at each chunk boundary (``n_c`` states) and, while
back-propagating through one chunk, that chunk's per-step residuals (``C`` steps)::

    memory ≈ T·(input + reference bytes)  +  n_c·|state|  +  C·|residuals of one step|

instead of ``T·|residuals|`` for a plain scan. With ``C ≈ √T`` both terms are small; the
cost is one extra forward pass (≈ 1.3–1.5× the plain gradient's time). No per-sample
output is ever materialised: the loss is summed inside the scan.

**Batches.** :class:`TuneData` holds recordings padded to a common length (``valid``
mask); the per-recording sums are computed with ``vmap`` and combined by
:func:`acs_jax.tune.losses.reduce_losses` with per-recording weights (mini-batches).
"""

from __future__ import annotations

from typing import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.model import Calibration
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.inputs import Inputs, to_inputs
from acs_jax.filter.params import FilterParams
from acs_jax.filter.scan import scan
from acs_jax.recording import Recording
from acs_jax.tune.losses import LossSpec, gravity_loss, reduce_losses, sample_loss

__all__ = ["TuneData", "make_data", "LossSums", "recording_sums", "dataset_loss"]


class TuneData(eqx.Module):
    """A padded batch of recordings for tuning; leading axis = recording, then time.

    inputs: the filter's :class:`Inputs` (B, T); q_ref (B, T, 4) reference body→ENU
    (identity where missing); mask (B, T) evaluation mask ∧ finite reference ∧ valid;
    has_ref (B,) whether a recording has a reference (else only the gravity loss).
    """

    inputs: Inputs
    q_ref: jax.Array
    mask: jax.Array
    has_ref: jax.Array
    names: tuple = eqx.field(static=True, default=())

    @property
    def n(self) -> int:
        return int(self.mask.shape[0])

    @property
    def length(self) -> int:
        return int(self.mask.shape[1])

    def take(self, idx) -> "TuneData":
        idx = np.asarray(idx)
        sub = jax.tree.map(lambda a: a[idx], (self.inputs, self.q_ref, self.mask, self.has_ref))
        return TuneData(*sub, names=tuple(self.names[i] for i in idx))


def make_data(recs: Sequence[Recording], chunk: int, dtype=jnp.float32, length: int | None = None) -> TuneData:
    """Stack recordings, padded to a multiple of ``chunk`` samples (and at least ``length``)."""
    T = max(r.n for r in recs) if length is None else max(length, max(r.n for r in recs))
    T = int(-(-T // chunk) * chunk)
    ins, qs, ms, hs = [], [], [], []
    for r in recs:
        ins.append(to_inputs(r, dtype=dtype, length=T))
        pad = T - r.n
        if r.quat_ref is not None:
            q = np.asarray(r.quat_ref, np.float64)
            ok = np.all(np.isfinite(q), axis=1) & r.mask()
            q = np.where(ok[:, None], q, np.array([1.0, 0, 0, 0]))
            hs.append(True)
        else:
            q = np.tile([1.0, 0, 0, 0], (r.n, 1))
            ok = np.zeros(r.n, bool)
            hs.append(False)
        qs.append(np.concatenate([q, np.tile([1.0, 0, 0, 0], (pad, 1))]))
        ms.append(np.concatenate([ok, np.zeros(pad, bool)]))
    inputs = Inputs(*(jnp.stack([getattr(i, f) for i in ins]) for f in ("gyr", "acc", "mag", "temp", "dt", "valid")))
    return TuneData(inputs, jnp.asarray(np.stack(qs), dtype), jnp.asarray(np.stack(ms)), jnp.asarray(hs),
                    names=tuple(r.name for r in recs))


class LossSums(eqx.Module):
    """Reducer of the one scan driver (:func:`acs_jax.filter.scan.scan`) for tuning: per
    recording ``Σ m ℓ``, ``Σ m`` (``aux = (q_ref, mask)``) and, when the loss has a gravity term,
    ``Σ w g`` and ``Σ w`` over rest samples (:func:`~acs_jax.tune.losses.sample_loss`,
    :func:`~acs_jax.tune.losses.gravity_loss`). No per-sample output leaves the loop."""

    spec: LossSpec = eqx.field(static=True)

    def init(self, dtype):
        z = jnp.zeros((), dtype)
        return (z, z, z, z)

    def update(self, p, carry, out, sample, aux):
        s, n, g, gn = carry
        q_ref, m = aux
        s = s + jnp.where(m, sample_loss(self.spec, out.q, q_ref), 0.0)
        n = n + m.astype(n.dtype)
        if self.spec.w_gravity > 0:
            gv, rest = gravity_loss(self.spec, out.q, sample.gyr, sample.acc, p.gravity)
            w = (rest & sample.valid).astype(s.dtype)
            g, gn = g + w * gv, gn + w
        return (s, n, g, gn), None

    def finish(self, carry, ys):
        return carry

    @staticmethod
    def combine(a, b):
        return tuple(x + y for x, y in zip(a, b))


def recording_sums(params: FilterParams, config: FilterConfig, calib: Calibration | None, inputs: Inputs, q_ref, mask,
                   has_ref, spec: LossSpec, chunk: int, state=None, checkpoint: bool = True):
    """``(Σ M ℓ, Σ M, final state)`` of one recording (time axis a multiple of ``chunk``).

    ``state`` (optional) is the filter state at the first sample (a warm start for a time
    window); otherwise the filter starts from :func:`acs_jax.filter.state.init`. One call of
    the scan driver with the :class:`LossSums` reducer, checkpointed every ``chunk`` samples.
    """
    s, (tot, cnt, g, gn) = scan(params, config, inputs, LossSums(spec), (q_ref, mask), calib=calib, state=state,
                                checkpoint=chunk if checkpoint else None)
    if spec.w_gravity > 0:
        # recordings with reference: gravity term added with its weight; without: alone
        g_mean = g / jnp.maximum(gn, 1.0)
        sup = jnp.where(has_ref, tot / jnp.maximum(cnt, 1.0), 0.0)
        per = sup + spec.w_gravity * g_mean
        cnt1 = jnp.where((cnt > 0) | (gn > 0), 1.0, 0.0)
        return per * cnt1, cnt1, s
    return tot, cnt, s


def dataset_loss(params: FilterParams, config: FilterConfig, calib: Calibration | None, data: TuneData, spec: LossSpec,
                 chunk: int, weights=None, checkpoint: bool = True):
    """Scalar loss over a batch and the per-recording losses (see :mod:`acs_jax.tune.losses`)."""
    f = lambda i, q, m, h: recording_sums(params, config, calib, i, q, m, h, spec, chunk, checkpoint=checkpoint)[:2]
    sums, counts = jax.vmap(f)(data.inputs, data.q_ref, data.mask, data.has_ref)
    return reduce_losses(spec, sums, counts, weights)
