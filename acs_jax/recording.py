"""The one recording type every loader produces and every consumer reads.

A :class:`Recording` is plain NumPy data in SI units (see ``docs/CONVENTIONS.md``):

========== ========= ======= =====================================================
field      shape     unit    meaning
========== ========= ======= =====================================================
t          (N,)      s       sample times, strictly increasing
gyr        (N, 3)    rad/s   angular rate, body frame
acc        (N, 3)    m/s²    specific force, body frame (reads +g *up* at rest)
mag        (N, 3)    µT      magnetic field, body frame (optional)
temp       (N,)      °C      sensor temperature (optional)
quat_ref   (N, 4)    –       reference orientation body→earth, (w,x,y,z) (optional)
eval_mask  (N,)      bool    samples the error metric is computed over (optional)
========== ========= ======= =====================================================

``frame`` names the earth frame of ``quat_ref`` (``"enu"`` or ``"ned"``). ``extras`` holds
anything else a source provides (ground-truth position, simulator states, raw counts …).

For the JAX side, :func:`to_inputs` turns a recording into the filter's
:class:`acs_jax.filter.Inputs` PyTree, and :func:`stack_inputs` pads several recordings
of unequal length into one batch with a validity mask.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any



class _LazyNumpy:
    """``numpy``, imported on first use: ``acs-jax`` imports this module before it installs its
    Ctrl-C handler, and NumPy's import is most of that time (a Ctrl-C in it was a traceback)."""

    def __getattr__(self, name):
        import numpy

        globals()["np"] = numpy
        return getattr(numpy, name)


np = _LazyNumpy()

__all__ = ["Recording", "RecordingError", "default_max_gap", "find_gaps", "split_at_gaps"]


class RecordingError(ValueError):
    """Bad input data: the message names the file (if any) and the problem in one line.

    ``hint``: optional further lines (a ready-to-use ``--format`` mapping, say) that the
    command line prints below the error line."""

    def __init__(self, *args, hint: str | None = None):
        super().__init__(*args)
        self.hint = hint


@dataclass(frozen=True)
class Recording:
    """An IMU recording in SI units; see the module docstring for fields and units."""

    t: np.ndarray
    gyr: np.ndarray
    acc: np.ndarray
    mag: np.ndarray | None = None
    temp: np.ndarray | None = None
    quat_ref: np.ndarray | None = None
    eval_mask: np.ndarray | None = None
    name: str = "recording"
    frame: str = "enu"
    source: str | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ derived
    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.shape[0])

    @property
    def dt(self) -> np.ndarray:
        """Per-sample time step (s), shape (N,); ``dt[0]`` repeats ``dt[1]``."""
        if self.n < 2:
            return np.full(self.n, 0.0)
        d = np.diff(self.t)
        return np.concatenate([d[:1], d])

    @property
    def sample_rate(self) -> float:
        """Nominal sample rate (Hz): the inverse of the median time step."""
        if self.n < 2:
            return float("nan")
        return float(1.0 / np.median(np.diff(self.t)))

    @property
    def duration(self) -> float:
        """``t[-1] − t[0]`` in s."""
        return float(self.t[-1] - self.t[0]) if self.n else 0.0

    @property
    def has_mag(self) -> bool:
        return self.mag is not None

    @property
    def has_ref(self) -> bool:
        return self.quat_ref is not None

    def mask(self) -> np.ndarray:
        """Evaluation mask, all-true if the recording has none."""
        if self.eval_mask is None:
            return np.ones(self.n, dtype=bool)
        return self.eval_mask

    # ------------------------------------------------------------------ edits
    def replace(self, **changes) -> "Recording":
        """A copy with some fields replaced (dataclasses.replace)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int = 0, stop: int | None = None) -> "Recording":
        """Samples ``start:stop`` of every per-sample field."""
        s = slice(start, stop)

        def cut(a):
            return None if a is None else a[s]

        return dataclasses.replace(
            self,
            t=self.t[s],
            gyr=self.gyr[s],
            acc=self.acc[s],
            mag=cut(self.mag),
            temp=cut(self.temp),
            quat_ref=cut(self.quat_ref),
            eval_mask=cut(self.eval_mask),
        )

    def without_mag(self) -> "Recording":
        return dataclasses.replace(self, mag=None)

    def __post_init__(self):
        n = self.t.shape[0]
        for name, width in (("gyr", 3), ("acc", 3), ("mag", 3), ("quat_ref", 4)):
            a = getattr(self, name)
            if a is not None and a.shape != (n, width):
                raise RecordingError(f"{self.source or self.name}: field {name} has shape {a.shape}, expected ({n}, {width})")
        for name in ("temp", "eval_mask"):
            a = getattr(self, name)
            if a is not None and a.shape != (n,):
                raise RecordingError(f"{self.source or self.name}: field {name} has shape {a.shape}, expected ({n},)")
        if self.frame not in ("enu", "ned"):
            raise RecordingError(f"{self.source or self.name}: frame must be 'enu' or 'ned', got {self.frame!r}")


# ----------------------------------------------------------------------------- time-stamp gaps
GAP_MIN_S = 1.0  # default gap limit: max(GAP_MIN_S, GAP_FACTOR × median dt)
GAP_FACTOR = 50.0


def default_max_gap(t) -> float:
    """The default longest accepted time step (s): ``max(1 s, 50 × median dt)``."""
    t = np.asarray(t, np.float64)
    if t.shape[0] < 2:
        return GAP_MIN_S
    return float(max(GAP_MIN_S, GAP_FACTOR * float(np.median(np.diff(t)))))


def find_gaps(t, max_gap_s: float | None = None) -> np.ndarray:
    """Indices ``k`` (0-based) of the samples that follow a gap: ``t[k] − t[k−1] > max_gap_s``
    (default :func:`default_max_gap`)."""
    t = np.asarray(t, np.float64)
    lim = default_max_gap(t) if max_gap_s is None else float(max_gap_s)
    if not lim > 0:
        raise ValueError(f"max_gap_s must be positive, got {max_gap_s}")
    return np.flatnonzero(np.diff(t) > lim) + 1


def split_at_gaps(rec: Recording, max_gap_s: float | None = None) -> list[Recording]:
    """``rec`` cut into pieces at every time-stamp gap longer than ``max_gap_s`` (default
    :func:`default_max_gap`): a filter run over each piece starts afresh (re-aligns) instead
    of integrating one gyro sample over the whole gap. The pieces, concatenated, are ``rec``;
    a recording without gaps is returned as ``[rec]``. Pieces are named ``name#1``, ``name#2`` …
    and carry ``extras["segment"] = (start, stop)`` (sample indices in ``rec``)."""
    cuts = find_gaps(rec.t, max_gap_s)
    if cuts.size == 0:
        return [rec]
    bounds = [0, *cuts.tolist(), rec.n]
    out = []
    for j, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
        piece = rec.slice(a, b)
        out.append(piece.replace(name=f"{rec.name}#{j + 1}", extras={**rec.extras, "segment": (a, b)}))
    return out
