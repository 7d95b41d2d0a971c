"""THE padded batch of recordings: :class:`Batch` (one type for every batched path).

R recordings padded to one length ``T``. The arrays live in host (NumPy) memory, laid out
**time-major** — ``(T, R, ...)`` (time, recording, component) — because the batch kernels
(:mod:`acs_jax.batch.kernel`) stream time chunks to the device and ``vmap`` the scan driver
(:func:`acs_jax.filter.scan.scan`) over the recording axis 1 of a chunk: the samples of one
time step of all recordings are then contiguous.

* padding samples have ``valid = False`` (the filter state is held, only the correction
  clock runs) and ``mask = False`` (left out of the metric);
* ``mask`` is each recording's evaluation mask (:meth:`Recording.mask`: all samples when it
  has none) and a finite reference; False everywhere for a recording without reference;
* ``quat_ref`` is NaN where the reference is missing (or ``None`` when no recording has one).

Views:

* :meth:`Batch.chunk` — the time window ``[start, start + n)`` as time-major NumPy
  ``(Inputs, Reference)``, padded past the end so every chunk has one compiled shape: a
  batch of 10⁶-sample recordings never has to fit the device at once;
* :meth:`Batch.inputs` / :meth:`Batch.reference` — **batch-major** ``(R, T, ...)`` JAX arrays
  for ``jax.vmap`` users (:func:`acs_jax.filter.run.run_batch`, the tuner);
* :meth:`Batch.select`, :meth:`Batch.pad_recordings` — sub-batches and fixed batch sizes
  (added lanes are all padding).

:func:`buckets` groups recordings of different lengths into a few padded lengths (one
compile per length), minimising ``compiles · C + Σ padded samples``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from acs_jax.filter.inputs import Inputs
from acs_jax.filter.scan import Reference
from acs_jax.recording import Recording, RecordingError

__all__ = ["Batch", "make_batch", "buckets", "Reference", "COMPILE_COST_SAMPLES"]

COMPILE_COST_SAMPLES = 200_000  # on a 2-core CPU one compile costs about as long as filtering this many samples


@dataclass(frozen=True)
class Batch:
    """Time-major padded NumPy arrays of R recordings (``dtype`` float32 unless built otherwise).

    gyr, acc, mag: (T, R, 3) (mag zeros where a recording has none); temp, dt: (T, R);
    valid: (T, R) bool; quat_ref: (T, R, 4) (NaN where missing) or None; mask: (T, R) bool;
    lengths: (R,) int; names: R strings; has_mag, has_ref: (R,) bool.
    """

    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray
    temp: np.ndarray
    dt: np.ndarray
    valid: np.ndarray
    quat_ref: np.ndarray | None
    mask: np.ndarray
    lengths: np.ndarray
    names: tuple[str, ...]
    has_mag: np.ndarray
    has_ref: np.ndarray

    # ---------------------------------------------------------------- sizes
    @property
    def T(self) -> int:
        return int(self.dt.shape[0])

    @property
    def R(self) -> int:
        return int(self.dt.shape[1])

    @property
    def n_samples(self) -> int:
        """Number of real (unpadded) samples."""
        return int(self.lengths.sum())

    @property
    def dtype(self):
        return self.dt.dtype

    # ---------------------------------------------------------------- views
    def chunk(self, start: int, n: int) -> tuple[Inputs, Reference]:
        """Samples ``[start, start + n)`` time-major ``(n, R, ...)`` as NumPy-backed PyTrees,
        padded past the end with invalid samples so every chunk has exactly ``n`` time steps
        (one compiled shape)."""
        stop = min(start + n, self.T)
        f = self.dtype.type

        def cut(a, fill):
            part = a[start:stop]
            if stop - start < n:
                pad = np.broadcast_to(np.asarray(fill, a.dtype), (n - (stop - start),) + a.shape[1:])
                part = np.concatenate([part, pad], axis=0)
            return part

        inp = Inputs(gyr=cut(self.gyr, f(0)), acc=cut(self.acc, f(0)), mag=cut(self.mag, f(0)),
                     temp=cut(self.temp, f(25)), dt=cut(self.dt, self.dt[-1]), valid=cut(self.valid, False))
        if self.quat_ref is not None:
            q = cut(self.quat_ref, f(np.nan))
        else:
            q = np.full((n, self.R, 4), np.nan, self.dtype)
        return inp, Reference(quat=q, mask=cut(self.mask, False))

    def inputs(self, dtype=None) -> Inputs:
        """The filter inputs batch-major ``(R, T, ...)`` as JAX arrays (for ``jax.vmap`` users)."""
        import jax.numpy as jnp

        dt_ = self.dtype if dtype is None else dtype
        tr = lambda a: jnp.asarray(np.swapaxes(a, 0, 1), dt_)  # noqa: E731
        return Inputs(gyr=tr(self.gyr), acc=tr(self.acc), mag=tr(self.mag), temp=tr(self.temp), dt=tr(self.dt),
                      valid=jnp.asarray(np.swapaxes(self.valid, 0, 1)))

    def reference(self, dtype=None, missing: str = "nan") -> Reference:
        """Reference batch-major ``(R, T, 4)`` / ``(R, T)`` as JAX arrays; ``missing``: what
        stands where there is no reference (``"nan"``, or ``"identity"`` for losses whose
        gradient must stay finite)."""
        import jax.numpy as jnp

        dt_ = self.dtype if dtype is None else dtype
        q = np.full((self.T, self.R, 4), np.nan, self.dtype) if self.quat_ref is None else self.quat_ref
        if missing == "identity":
            q = np.where(self.mask[..., None], q, np.asarray([1.0, 0.0, 0.0, 0.0], self.dtype))
        elif missing != "nan":
            raise ValueError(f"missing must be 'nan' or 'identity', got {missing!r}")
        return Reference(quat=jnp.asarray(np.swapaxes(q, 0, 1), dt_), mask=jnp.asarray(np.swapaxes(self.mask, 0, 1)))

    def resolve(self, config):
        """``config`` with ``correct_every`` fixed for this batch's sample rate
        (:meth:`FilterConfig.for_dt`; a no-op when it is given). One batch runs one schedule:
        recordings whose rates give different ``correct_every`` are an error (one batch per rate)."""
        if config.resolved:
            return config
        per = {config.for_dt(self.dt[: max(int(n), 1), j]).correct_every for j, n in enumerate(self.lengths) if n > 0}
        if len(per) > 1:
            raise ValueError(f"correction_hz = {config.correction_hz:g}: the recordings' sample rates give different "
                             f"correct_every ({', '.join(map(str, sorted(per)))}); one batch runs one schedule: "
                             "batch the recordings by rate, or set correct_every")
        return config.replace(correct_every=per.pop()) if per else config.for_dt(self.dt.reshape(-1))

    # ---------------------------------------------------------------- sub-batches
    def select(self, idx) -> "Batch":
        """A batch of some of the recordings (``idx``: indices along R, repeats allowed)."""
        idx = np.asarray(idx, dtype=np.int64)
        q = None if self.quat_ref is None else self.quat_ref[:, idx]
        return Batch(self.gyr[:, idx], self.acc[:, idx], self.mag[:, idx], self.temp[:, idx], self.dt[:, idx],
                     self.valid[:, idx], q, self.mask[:, idx], self.lengths[idx], tuple(self.names[i] for i in idx),
                     self.has_mag[idx], self.has_ref[idx])

    def pad_recordings(self, R: int) -> "Batch":
        """The batch grown to ``R`` recordings (a fixed batch size: one compile): the added
        lanes copy the last recording's shape but are all padding (``valid`` and ``mask``
        False, length 0), so they change no result."""
        extra = R - self.R
        if extra < 0:
            raise ValueError(f"pad_recordings: batch already has {self.R} > {R} recordings")
        if extra == 0:
            return self
        b = self.select(list(range(self.R)) + [self.R - 1] * extra)
        valid, mask, lengths = b.valid.copy(), b.mask.copy(), b.lengths.copy()
        valid[:, self.R:] = False
        mask[:, self.R:] = False
        lengths[self.R:] = 0
        return Batch(b.gyr, b.acc, b.mag, b.temp, b.dt, valid, b.quat_ref, mask, lengths,
                     b.names[:self.R] + ("",) * extra, b.has_mag, b.has_ref)


def make_batch(recs: Sequence[Recording], length: int | None = None, *, multiple: int = 1,
               dtype=np.float32) -> Batch:
    """Pad and stack recordings time-major into a :class:`Batch`.

    ``length``: the padded length (default the longest recording); rounded up to a multiple
    of ``multiple`` (e.g. the tuner's chunk). A recording longer than ``length`` is an error.
    """
    if not recs:
        raise RecordingError("batch: no recordings given")
    T = max(r.n for r in recs) if length is None else int(length)
    T = int(-(-T // multiple) * multiple) if multiple > 1 else T
    R = len(recs)
    gyr = np.zeros((T, R, 3), dtype)
    acc = np.zeros((T, R, 3), dtype)
    mag = np.zeros((T, R, 3), dtype)
    temp = np.full((T, R), 25.0, dtype)
    dt = np.zeros((T, R), dtype)
    valid = np.zeros((T, R), bool)
    mask = np.zeros((T, R), bool)
    have_ref = any(r.quat_ref is not None for r in recs)
    quat = np.full((T, R, 4), np.nan, dtype) if have_ref else None
    for j, r in enumerate(recs):
        n = r.n
        if n > T:
            raise RecordingError(f"{r.source or r.name}: {n} samples do not fit a batch of length {T}")
        gyr[:n, j] = r.gyr
        acc[:n, j] = r.acc
        if r.mag is not None:
            mag[:n, j] = r.mag
        if r.temp is not None:
            temp[:n, j] = r.temp
        d = np.asarray(r.dt, np.float64)
        dt[:n, j] = d
        dt[n:, j] = d[-1] if n else 0.0
        valid[:n, j] = True
        if r.quat_ref is not None:
            quat[:n, j] = r.quat_ref
            mask[:n, j] = r.mask() & np.all(np.isfinite(r.quat_ref), axis=-1)
    lengths = np.asarray([r.n for r in recs], np.int64)
    return Batch(gyr, acc, mag, temp, dt, valid, quat, mask, lengths, tuple(r.name for r in recs),
                 np.asarray([r.mag is not None for r in recs]), np.asarray([r.quat_ref is not None for r in recs]))


def buckets(recs_or_lengths, compile_cost: int = COMPILE_COST_SAMPLES, multiple: int = 1) -> list[tuple[int, list[int]]]:
    """Length buckets: ``[(padded length, [recording indices]), ...]`` (shortest first).

    Contiguous groups of the sorted lengths, each padded to its longest (rounded up to a
    multiple of ``multiple``), minimising ``groups · compile_cost + Σ padded samples``
    (dynamic programming; one compile per group). Takes recordings or their lengths.
    """
    lengths = [r.n if isinstance(r, Recording) else int(r) for r in recs_or_lengths]
    if not lengths:
        return []
    order = np.argsort(lengths, kind="stable")
    ls = np.asarray(lengths, np.int64)[order]
    ls = -(-ls // multiple) * multiple if multiple > 1 else ls
    n = len(ls)
    best = [0.0] + [np.inf] * n  # best[j]: cost of the first j sorted recordings
    cut = [0] * (n + 1)
    for j in range(1, n + 1):
        for i in range(j):
            c = best[i] + compile_cost + (j - i) * int(ls[j - 1])
            if c < best[j]:
                best[j], cut[j] = c, i
    out = []
    j = n
    while j > 0:
        i = cut[j]
        out.append((int(ls[j - 1]), sorted(int(k) for k in order[i:j])))
        j = i
    return out[::-1]
