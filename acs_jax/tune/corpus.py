"""The tuning corpus of issue 15: groups of recordings (dataset × rate) for leave-one-group-out.

A **group** is what leave-one-group-out (LOGO) holds out as a whole: ``"BROAD"``,
``"Rasteiro"``, ``"sim"``. A group has one or more **parts**, one per sample rate
(:class:`CorpusPart`): the filter's correction schedule is set in Hz
(``FilterConfig.correction_hz``) and resolved per rate into samples per correction, and all
lanes of one batch share that schedule, so recordings of different rates go into different
parts (one :class:`~acs_jax.tune.objective.TuneData` and one resolved config each).

Sources (the same trials as ``benchmarks/generalisation.py``, which evaluates every filter on them):

* **BROAD** (21 trials, 286 Hz; :func:`broad_part`), and BROAD decimated by ``k``
  (:func:`acs_jax.sim.decimate.decimate`: block means, reference at the block centre).
  The decimated copies are the *same trials*: a trial is in the training or in the
  validation subset at every rate (:func:`split_sources`).
* **Rasteiro** (ABB robot, :func:`rasteiro_part`): each file resampled onto a uniform 100 Hz
  grid (PC receive times are bursty), reference lag estimated and the magnetometer
  sphere-fitted per file by :func:`acs_jax.io.rasteiro.load_rasteiro`. Its reference is the
  robot tool in the robot base frame, neither the IMU frame nor magnetic ENU. A loss on it
  needs the reference in the filter's frames, so it is **pre-aligned once per trial**
  (:func:`align_reference`): with a reference filter's output ``q̂`` (VQF offline in
  ``benchmarks/corpus_tuning.py``; the shipped defaults if none is given),
  :func:`acs_jax.metrics_align.fit_alignment` fits the constant earth heading offset ``E``
  and body misalignment ``S`` of ``q_ref ≈ E ⊗ q̂ ⊗ S⁻¹``, and the reference becomes
  ``q_ref' = E⁻¹ ⊗ q_ref ⊗ S`` (body = IMU, earth = the reference filter's magnetic ENU).

  What that costs: the benchmark's score fits ``E`` and ``S`` on *each filter's own* output,
  so a constant heading or mounting offset is forgiven there; the tuning loss instead
  charges the tuned filter for every constant offset it has *relative to the reference
  filter* (its magnetic north, a few tenths of a degree of mounting). The tuner is thus
  pulled, a little, towards the reference filter's mean frame, and a Rasteiro training
  figure (loss on ``q_ref'``) is not the benchmark's aligned figure (it is ≥ it, up to the
  fit's own error). The fit is made once, with the reference filter, not re-fitted as θ
  moves (that would make the loss non-differentiable in the fit).
* **Simulated** (:func:`sim_part`, :mod:`acs_jax.sim.disturbances`): the four magnetic
  disturbance scenarios with randomly drawn BMI088 + BMM150 units (noise, bias, scale,
  misalignment), at 50, 100 and 300 Hz. The training seeds (:data:`TRAIN_SEEDS`) are
  disjoint from the benchmark's (0, 1, 2), so the benchmark's sim trials are never trained on.
* **Hand-moved** (:func:`hand_part`, :mod:`acs_jax.sim.hand_motion`, since session 15): the fast
  hand-moved sensor in a clean and a ferrous field, at the rates of the issue's unseen
  recordings (``benchmarks/corpus_tuning.py`` trains at 40 and 107 Hz), the same training seeds.

Lengths are cut to a multiple of each part's window length ``seg_len`` only by padding
(invalid samples); ``max_seconds`` truncates recordings to bound the cost of a step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from acs_jax.recording import Recording

__all__ = ["CorpusPart", "TRAIN_SEEDS", "BROAD_TYPES", "broad_type", "broad_by_type", "broad_part", "broad_recordings", "rasteiro_recordings", "rasteiro_part",
           "sim_part", "hand_part", "training_parts", "align_reference", "split_sources", "source_of", "seg_len_for", "defaults_reference"]

TRAIN_SEEDS = (100, 101)  # simulated training seeds; benchmarks/generalisation.py evaluates on 0, 1, 2
WINDOW_S = 7.0  # s, target length of a tuning window (truncated back-propagation horizon) at every rate


@dataclass
class CorpusPart:
    """Recordings of one group at one sample rate.

    ``train`` and ``val`` are disjoint by source (:func:`split_sources`); ``seg_len`` is the
    tuning window in samples (a multiple of the scan chunk), ``weight`` the part's share of
    its group's weight in the corpus loss."""

    group: str
    rate_hz: float
    train: list[Recording]
    val: list[Recording] = field(default_factory=list)
    seg_len: int = 2048
    weight: float = 1.0

    @property
    def name(self) -> str:
        return f"{self.group}@{self.rate_hz:.0f}Hz"


def training_parts(groups: dict[str, Sequence[CorpusPart]], held: str | None) -> list[CorpusPart]:
    """The parts a leave-one-group-out fold trains on: every group's parts but ``held``'s
    (``None``: all groups). The held-out group enters neither training nor the inner validation."""
    if held is not None and held not in groups:
        raise KeyError(f"no group {held!r}; groups: {', '.join(groups)}")
    return [p for g, ps in groups.items() if g != held for p in ps]


def seg_len_for(rate_hz: float, chunk: int = 64, seconds: float = WINDOW_S) -> int:
    """Window length in samples ≈ ``seconds · rate``, rounded to a multiple of ``chunk`` (≥ 4 chunks)."""
    return int(max(4, round(seconds * rate_hz / chunk)) * chunk)


def source_of(name: str) -> str:
    """The trial a recording comes from: its name without a rate suffix (``…@95Hz``)."""
    return name.split("@")[0]


def split_sources(recs: Sequence[Recording], every: int = 4, offset: int = 0):
    """``(train, val)``: every ``every``-th source trial (sorted by name, from ``offset``) is
    validation; the split is by source, so decimated copies of a trial fall on the same side."""
    srcs = sorted({source_of(r.name) for r in recs})
    val_src = {s for i, s in enumerate(srcs) if every > 0 and i % every == (offset % every if every else 0)}
    return [r for r in recs if source_of(r.name) not in val_src], [r for r in recs if source_of(r.name) in val_src]


def _truncate(recs, max_seconds):
    if not max_seconds:
        return list(recs)
    return [r.slice(0, int(round(max_seconds * r.sample_rate))) if r.n > max_seconds * r.sample_rate else r
            for r in recs]


# ---------------------------------------------------------------------------- BROAD
def broad_recordings(root: str | Path, names: Sequence[str] | None = None) -> list[Recording]:
    """The BROAD trials under ``root/broad`` (sorted; only ``names`` (stems) when given)."""
    from acs_jax.io.broad import load_broad

    d = Path(root) / "broad"
    files = sorted(p for p in d.iterdir() if p.suffix in (".hdf5", ".mat"))
    if names is not None:
        files = [p for p in files if p.stem in set(names)]
    return [load_broad(p) for p in files]


BROAD_TYPES = ("rotation", "translation", "disturbed")


def broad_type(name: str) -> str:
    """The BROAD group type of a trial, from its name (``01_undisturbed_slow_rotation_A``):
    ``rotation`` or ``translation`` for the undisturbed trials, ``disturbed`` for the tapping,
    vibration and magnet trials (too few of each kind to be a group of their own)."""
    if "_undisturbed_" not in name:
        return "disturbed"
    return "rotation" if "rotation" in name else "translation"


def broad_by_type(recs: Sequence[Recording]) -> dict[str, list[Recording]]:
    """``{type: trials}`` in :data:`BROAD_TYPES` order (:func:`broad_type`), types without a trial left out."""
    out = {t: [r for r in recs if broad_type(r.name) == t] for t in BROAD_TYPES}
    return {t: v for t, v in out.items() if v}


def broad_part(recs: Sequence[Recording], k: int = 1, max_seconds: float | None = None, chunk: int = 64,
               every: int = 4, group: str = "BROAD") -> CorpusPart:
    """BROAD trials decimated by ``k`` (1: as recorded), split by source, truncated to ``max_seconds``."""
    from acs_jax.sim.decimate import decimate

    d = [decimate(r, k) for r in recs]
    rate = float(np.median([r.sample_rate for r in d]))
    tr, va = split_sources(d, every)
    return CorpusPart(group, rate, _truncate(tr, max_seconds), _truncate(va, max_seconds), seg_len_for(rate, chunk))


# ---------------------------------------------------------------------------- Rasteiro
def defaults_reference(rec: Recording) -> np.ndarray:
    """The shipped defaults' 9D output on ``rec`` (body→ENU quaternions, (N, 4)): the
    reference filter of :func:`align_reference` when none is given."""
    from acs_jax.filter import Quaternions, run
    from acs_jax.filter.config import FilterConfig
    from acs_jax.filter.inputs import to_inputs
    from acs_jax.filter.params import FilterParams

    cfg = FilterConfig.shipped().for_rate(rec.sample_rate)
    q = run(FilterParams.default(), cfg, to_inputs(rec), reducer=Quaternions())
    return np.asarray(q, np.float64)[: rec.n]


def align_reference(rec: Recording, q_est: np.ndarray) -> Recording:
    """``rec`` with its reference rotated into the frames of ``q_est`` (see the module docstring):
    ``q_ref' = E⁻¹ ⊗ q_ref ⊗ S`` with ``(E, S)`` of :func:`acs_jax.metrics_align.fit_alignment`
    (earth offset about the vertical). ``extras`` gain ``align_E``, ``align_S``."""
    from acs_jax.metrics_align import fit_alignment

    q_ref = np.asarray(rec.quat_ref, np.float64)
    E, S = fit_alignment(np.asarray(q_est, np.float64), q_ref, rec.eval_mask)
    Ei = E * np.array([1.0, -1.0, -1.0, -1.0])
    q = _qmul(_qmul(np.broadcast_to(Ei, q_ref.shape), q_ref), np.broadcast_to(S, q_ref.shape))
    extras = dict(rec.extras or {}, align_E=E, align_S=S)
    return rec.replace(quat_ref=q, extras=extras)


def _qmul(p, q):
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def rasteiro_recordings(root: str | Path, speeds: Sequence[str] | None = None, rate_hz: float = 100.0):
    """``[(Recording, label)]``: the raw 9-axis Rasteiro files under ``root/rasteiro`` (only
    the speed folders ``speeds`` when given), resampled to ``rate_hz``; label ``<stem>/slow|fast``
    as the benchmark's groups. The reference is the robot's (not aligned)."""
    from acs_jax.io.rasteiro import load_rasteiro, rasteiro_files
    from acs_jax.sim.decimate import resample

    out = []
    for f in rasteiro_files(Path(root) / "rasteiro"):
        speed = f.parent.parent.name
        if speeds is not None and speed not in speeds:
            continue
        out.append((resample(load_rasteiro(f), rate_hz), f"{f.stem}/{'slow' if speed == 'eV50p' else 'fast'}"))
    return out


def rasteiro_part(recs: Sequence[Recording], reference: Callable[[Recording], np.ndarray] | None = None,
                  max_seconds: float | None = None, chunk: int = 64, every: int = 4) -> CorpusPart:
    """Rasteiro recordings (one rate) with their references pre-aligned by ``reference``'s
    output (:func:`align_reference`; default :func:`defaults_reference`), split by source."""
    ref = defaults_reference if reference is None else reference
    al = [align_reference(r, ref(r)) for r in recs]
    rate = float(np.median([r.sample_rate for r in al]))
    tr, va = split_sources(al, every)
    return CorpusPart("Rasteiro", rate, _truncate(tr, max_seconds), _truncate(va, max_seconds),
                      seg_len_for(rate, chunk))


# ---------------------------------------------------------------------------- simulated
def sim_part(rate_hz: float, seeds: Sequence[int] = TRAIN_SEEDS, val_seeds: Sequence[int] = (), seconds: float = 60.0,
             chunk: int = 64, kinds=None) -> CorpusPart:
    """Simulated disturbance recordings at ``rate_hz``: training ``seeds``, validation ``val_seeds``."""
    from acs_jax.sim.disturbances import SCENARIOS, disturbance_recordings

    return _simulated_part("sim", disturbance_recordings, SCENARIOS if kinds is None else kinds, rate_hz, seeds,
                           val_seeds, seconds, chunk)


def hand_part(rate_hz: float, seeds: Sequence[int] = TRAIN_SEEDS, val_seeds: Sequence[int] = (), seconds: float = 60.0,
              chunk: int = 64, kinds=None) -> CorpusPart:
    """Simulated fast hand-moved recordings (:func:`acs_jax.sim.hand_motion.hand_recordings`) at
    ``rate_hz``: training ``seeds``, validation ``val_seeds``; group ``"hand"``."""
    from acs_jax.sim.hand_motion import HAND_SCENARIOS, hand_recordings

    return _simulated_part("hand", hand_recordings, HAND_SCENARIOS if kinds is None else kinds, rate_hz, seeds,
                           val_seeds, seconds, chunk)


def _simulated_part(group, recordings, kinds, rate_hz, seeds, val_seeds, seconds, chunk) -> CorpusPart:
    """A part of ``recordings(seeds, rates, seconds, kinds)`` at one rate (training and validation seeds)."""
    tr = [r for r, _ in recordings(seeds, (rate_hz,), seconds, kinds)]
    va = [r for r, _ in recordings(val_seeds, (rate_hz,), seconds, kinds)] if val_seeds else []
    return CorpusPart(group, float(rate_hz), tr, va, seg_len_for(rate_hz, chunk))
