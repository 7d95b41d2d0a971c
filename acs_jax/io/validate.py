"""Checks that a :class:`Recording` is usable, with one-line errors naming the file and the problem.

Every loader calls :func:`validate` on what it read; simulators and other sources can call
it on any recording (``validate(rec, declared_units={"gyr": "deg/s"})``). It raises
:class:`acs_jax.recording.RecordingError` for:

* **no samples** (or only one: a recording needs a time step);
* **NaN/Inf** in ``t``, ``gyr``, ``acc``, ``mag`` or ``temp`` (first few rows and the column).
  NaN in ``quat_ref`` is allowed: optical references lose markers, and the metric skips
  non-finite reference samples;
* **timestamps** that repeat or go backwards (the rows);
* **units** that contradict what the source declared, by the heuristics below.

It *warns* (``extras["warnings"]``, which the command line prints) when the time stamps arrive in
**bursts** (:func:`time_base_bursts`): a sensor sampling at a steady rate has time steps near
its sample period ``T`` (here the median, over blocks of 32 steps, of the block's mean step:
bursts and stalls average out inside a block, a rare long gap does not move the median), so
when at least 5 % of the steps are shorter than 0.3 T and the longest is over 3 T, the stamps
are the times the samples were *received* (a PC or radio link that buffers them), not the
times they were taken. The filter integrates the gyro over each step, so a turn inside a
burst is under-counted: measured on the Rasteiro fast runs (``benchmarks/RESULTS.md``,
Generalisation, session 12), the gyro integrates 42–63° of a turn of at least 142° that
arrives in one burst. :func:`validate` changes nothing; the warning names the fractions.
:func:`acs_jax.io.load_recording` (``time_base="auto"``, the command line's ``--time-base``)
then re-times such stamps on a steady sample clock (:mod:`acs_jax.io.retime`).

Unit heuristics (all on the data already converted to SI by the loader):

*Accelerometer.* At rest and on average over any recording of a walking, driving or
hand-held sensor the specific-force norm is ``g``; its **median** ``‖f‖`` is therefore
≈ 9.8 m/s² whatever the motion. ≈ 1 (0.5–2) means the numbers were in g although m/s² was
declared; ≈ 96 (40–250) means m/s² although g was declared; anything else outside
4–25 m/s² is reported as "not near g" (raw counts, wrong scale).

*Gyro.* A still recording's gyro noise says nothing about its unit, and slow motion in
deg/s can have small numbers, so magnitude alone cannot decide. Two tests:

1. *Range*: the 99th percentile of ``‖ω‖`` above 40 rad/s (2300 °/s, beyond the full scale
   of common MEMS gyros) cannot be rad/s: the numbers are deg/s.
2. *Consistency with the accelerometer*: the body-frame gravity direction ``u = f/‖f‖``
   turns against the body rotation, ``u̇ = −ω × u``. Over short windows (≈ 0.1 s) the
   measured change ``Δu = u(t+T) − u(t)`` is regressed on the gyro prediction
   ``p = −(∫ω dt) × u(t)``: ``s = Σ Δu·p / Σ p·p``. With consistent units ``s ≈ 1``; deg/s
   data read as rad/s gives ``s ≈ 1/57.3``, rad/s read as deg/s ``s ≈ 57.3``. The test only
   decides when the fit explains the data (R² ≥ 0.3 and enough rotation, i.e. a
   recording with motion); the boundary is the geometric midpoint √57.3 ≈ 7.6. A weaker fit
   (0.1 ≤ R² < 0.3: translation or vibration trials) decides only beyond 20 (or below 1/20):
   consistent units give 0.7–1.3 on BROAD, −2 at worst on its fast-translation trials.
   External acceleration and noise only add scatter to ``Δu``, not bias.

*Magnetometer* (gross factors only, since hard-iron offsets and nearby magnets are common):
a median ``‖m‖`` outside 5–2000 µT is an error naming the unit that would put the file's own
numbers at 15–150 µT (tesla, mT, gauss, µT or nT); numbers of norm ≈ 1 are also suggested
to be direction-only data (``--mag-units au``); a magnetometer reading zero in every sample
suggests ``--no-mag``. Declared ``au`` (direction only) skips the range test.

**Repairs** (on request): ``repair_timestamps=True`` drops the samples whose time stamp
repeats the previous one (:func:`drop_duplicate_timestamps`) instead of refusing them, with
a note in ``extras["warnings"]``. Reference rows that are not unit quaternions are found by
:func:`clean_reference` (``acs-jax evaluate`` masks them out).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from acs_jax.recording import Recording, RecordingError

__all__ = ["validate", "time_base_bursts", "gyro_scale_fit", "DEG_PER_RAD", "SI_UNITS", "drop_duplicate_timestamps", "mag_to_ut",
           "mag_unit", "add_warning", "clean_reference", "MAG_NOMINAL_UT"]

DEG_PER_RAD = 57.29577951308232
SI_UNITS = {"gyr": "rad/s", "acc": "m/s2", "mag": "uT", "time": "s"}
_AXES = ("x", "y", "z")
_MAX_ROWS = 5  # rows named in a message


def _rows_text(idx: np.ndarray, rows: np.ndarray | None, label: str) -> str:
    shown = idx[:_MAX_ROWS]
    names = [str(int(rows[i])) if rows is not None else str(int(i)) for i in shown]
    more = f" and {len(idx) - len(shown)} more" if len(idx) > len(shown) else ""
    word = label + ("s" if len(idx) > 1 else "")
    return f"{word} {', '.join(names)}{more}"


def _col_name(field: str, k: int, columns: Mapping[str, Sequence[str]] | None) -> str:
    if columns and field in columns and k < len(columns[field]):
        return str(columns[field][k])
    if field in ("t", "temp"):
        return field
    return f"{field}_{_AXES[k]}"


def _check_finite(rec, where, columns, rows, label):
    for field in ("t", "gyr", "acc", "mag", "temp"):
        a = getattr(rec, field)
        if a is None:
            continue
        a2 = np.asarray(a, dtype=np.float64).reshape(rec.n, -1)
        bad = ~np.isfinite(a2)
        if bad.any():
            k = int(np.argmax(bad.any(axis=0)))  # first bad column
            idx = np.flatnonzero(bad[:, k])
            kind = "NaN" if np.isnan(a2[idx[0], k]) else "Inf"
            raise RecordingError(f"{where}: {kind} in column {_col_name(field, k, columns)} at {_rows_text(idx, rows, label)}")


def drop_duplicate_timestamps(rec: Recording) -> tuple[Recording, int]:
    """``rec`` without the samples whose time stamp equals the previous one (the first of each
    run of equal stamps is kept), and how many were dropped. Stamps that go backwards are left
    for :func:`validate` to report."""
    t = np.asarray(rec.t, dtype=np.float64)
    dup = np.concatenate([[False], np.diff(t) == 0])
    k = int(dup.sum())
    if not k:
        return rec, 0
    keep = np.flatnonzero(~dup)
    def cut(a):
        return None if a is None else np.asarray(a)[keep]
    out = rec.replace(t=t[keep], gyr=rec.gyr[keep], acc=rec.acc[keep], mag=cut(rec.mag), temp=cut(rec.temp),
                      quat_ref=cut(rec.quat_ref), eval_mask=cut(rec.eval_mask), extras=dict(rec.extras))
    for key in ("rows", "seq"):  # per-sample extras: the file's row numbers, the sample counter
        if key in rec.extras:
            out.extras[key] = np.asarray(rec.extras[key])[keep]
    return out, k


QUAT_NORM_TOL = 0.1  # |‖q‖ − 1| above this: not a reference orientation (zeros, garbage, a scaled vector)


def clean_reference(rec: Recording, tol: float = QUAT_NORM_TOL) -> tuple[Recording, int]:
    """``rec`` with reference rows that are not unit quaternions (``|‖q‖ − 1| > tol``: all-zero
    rows, placeholders) set to NaN, i.e. missing, as the metric treats them; and how many there
    were. Non-finite rows are already missing and are not counted."""
    if rec.quat_ref is None:
        return rec, 0
    q = np.asarray(rec.quat_ref, np.float64)
    fin = np.all(np.isfinite(q), axis=1)
    nrm = np.linalg.norm(np.where(fin[:, None], q, 0.0), axis=1)
    bad = fin & (np.abs(nrm - 1.0) > tol)
    k = int(bad.sum())
    partial = ~fin & ~np.all(np.isnan(q), axis=1)  # Inf or partly NaN rows: all NaN (no Inf arithmetic later)
    if not k and not partial.any():
        return rec, 0
    q = q.copy()
    q[bad | partial] = np.nan
    return rec.replace(quat_ref=q), k


def add_warning(rec: Recording, msg: str) -> None:
    """Append ``msg`` to ``rec.extras["warnings"]`` (the command line prints these)."""
    rec.extras.setdefault("warnings", []).append(msg)


def _check_time(rec, where, columns, rows, label):
    d = np.diff(np.asarray(rec.t, dtype=np.float64))
    dup = np.flatnonzero(d == 0) + 1
    back = np.flatnonzero(d < 0) + 1
    tname = _col_name("t", 0, columns)
    if back.size:
        raise RecordingError(f"{where}: timestamps ({tname}) go backwards at {_rows_text(back, rows, label)}")
    if dup.size:
        raise RecordingError(f"{where}: duplicate timestamps ({tname}) at {_rows_text(dup, rows, label)} "
                             "(--repair-timestamps drops the repeated samples)")


BURST_SHORT = 0.3  # a step under this fraction of the sample period is "bunched"
BURST_FRACTION = 0.05  # … in at least this fraction of the steps
BURST_GAP = 3.0  # … and a longest step over this many sample periods
BURST_BLOCK = 32  # steps per block of the period estimate
BURST_WARNING = "time stamps arrive in bursts"  # the warning's words (acs_jax.io.retime drops it once it re-times)


def time_base_bursts(t) -> dict | None:
    """``{"short_fraction", "period_s", "max_s"}`` when the time stamps ``t`` (s) arrive in
    bursts (module docstring), else None. Only positive steps count (repeats and reversals
    are :func:`validate`'s errors)."""
    d = np.diff(np.asarray(t, np.float64))
    d = d[np.isfinite(d) & (d > 0)]
    nb = d.size // BURST_BLOCK
    if nb < 3:
        return None
    period = float(np.median(d[: nb * BURST_BLOCK].reshape(nb, BURST_BLOCK).mean(axis=1)))
    short = float(np.mean(d < BURST_SHORT * period))
    longest = float(d.max())
    if short >= BURST_FRACTION and longest > BURST_GAP * period:
        return {"short_fraction": short, "period_s": period, "max_s": longest}
    return None


def _check_time_base(rec, where):
    if "time_base" in rec.extras:  # already re-timed on a steady clock (acs_jax.io.retime)
        return
    b = time_base_bursts(rec.t)
    if b is not None:
        add_warning(rec, f"{where}: {BURST_WARNING} ({100 * b['short_fraction']:.0f} % of the steps are under "
                         f"{BURST_SHORT:g} x the mean sample period of {1e3 * b['period_s']:.1f} ms, the longest is "
                         f"{1e3 * b['max_s']:.0f} ms): they look like receive times, not sample times; the gyro is "
                         "integrated over each step, so a turn inside a burst is under-counted. Use the sensor's own "
                         "time stamps or sample counter (a CSV seq column) if the log has them, or --time-base steady (the default 'auto' re-times such "
                         "stamps on a steady sample clock: acs_jax.io.retime)")


def _check_acc(rec, where, declared):
    med = float(np.median(np.linalg.norm(rec.acc, axis=1)))
    if 4.0 <= med <= 25.0:
        return
    if 0.5 <= med <= 2.0 and declared != "g":
        raise RecordingError(f"{where}: accelerometer looks like g although {declared} was declared "
                             f"(median norm {med:.3g} m/s², expected ≈ 9.8)")
    if 40.0 <= med <= 250.0 and declared == "g":
        raise RecordingError(f"{where}: accelerometer looks like m/s2 although g was declared "
                             f"(median norm {med:.3g} m/s² after conversion, expected ≈ 9.8)")
    raise RecordingError(f"{where}: accelerometer median norm {med:.3g} m/s² is not near g (declared unit {declared}; "
                         f"wrong unit or raw counts?)")


def gyro_scale_fit(t, gyr, acc, window_s: float = 0.1) -> tuple[float, float, float]:
    """Fit ``Δu ≈ s · (−θ × u)`` over windows; returns ``(s, r2, turn_rms)``.

    ``u`` is the accelerometer direction, ``θ = Σ ω dt`` the gyro rotation over the window
    (see the module docstring). ``turn_rms`` is the RMS of the measured direction change
    ``‖Δu‖`` per window (rad, independent of the gyro's unit): how much motion the fit saw.
    """
    t = np.asarray(t, np.float64)
    n = t.shape[0]
    dt_med = float(np.median(np.diff(t))) if n > 1 else 0.0
    if not dt_med > 0 or n < 8:
        return float("nan"), 0.0, 0.0
    w = int(max(1, round(window_s / dt_med)))
    if n < 2 * w + 2:
        return float("nan"), 0.0, 0.0
    # θ over [k, k+w): cumulative sum of ω(i) dt(i+1) (rectangle rule on the interval to the next sample)
    inc = gyr[:-1] * np.diff(t)[:, None]
    c = np.concatenate([np.zeros((1, 3)), np.cumsum(inc, axis=0)])
    starts = np.arange(0, n - w, w)
    theta = c[starts + w] - c[starts]
    an = np.linalg.norm(acc, axis=1, keepdims=True)
    u = acc / np.where(an > 0, an, 1.0)
    u0, u1 = u[starts], u[starts + w]
    du = u1 - u0
    p = -np.cross(theta, u0)
    # keep windows where the accelerometer is roughly gravity only (limits scatter)
    g = np.median(an)
    ok = (np.abs(an[starts, 0] - g) < 0.25 * g) & (np.abs(an[starts + w, 0] - g) < 0.25 * g)
    if ok.sum() < 10:
        return float("nan"), 0.0, 0.0
    du, p = du[ok], p[ok]
    pp = float(np.sum(p * p))
    if pp <= 0:
        return float("nan"), 0.0, 0.0
    s = float(np.sum(du * p) / pp)
    res = du - s * p
    tot = float(np.sum(du * du))
    r2 = 1.0 - float(np.sum(res * res)) / tot if tot > 0 else 0.0
    return s, r2, float(np.sqrt(tot / du.shape[0]))


def _check_gyr(rec, where, declared):
    nrm = np.linalg.norm(rec.gyr, axis=1)
    p99 = float(np.percentile(nrm, 99))
    if p99 > 40.0 and declared != "deg/s":
        raise RecordingError(f"{where}: gyro looks like deg/s although {declared} was declared "
                             f"(99th percentile of |gyr| is {p99:.3g} rad/s, beyond any MEMS gyro's range)")
    s, r2, motion = gyro_scale_fit(rec.t, rec.gyr, rec.acc)
    if not np.isfinite(s) or r2 < 0.1 or motion < 2e-3:
        return  # not enough rotation to tell (e.g. a still recording)
    # a good fit decides at the geometric midpoint; a weak one (0.1 ≤ R² < 0.3: translation,
    # vibration) only when the scale is far from 1 (consistent units give 0.7-1.3 on BROAD, and
    # −2 at worst on its fast-translation trials)
    boundary = np.sqrt(DEG_PER_RAD) if r2 >= 0.3 else 20.0
    if abs(s) < 1.0 / boundary and declared != "deg/s":
        raise RecordingError(f"{where}: gyro looks like deg/s although {declared} was declared "
                             f"(the accelerometer turns {1 / abs(s):.3g}× slower than the gyro says; 57.3 = deg/s)")
    if abs(s) > boundary and declared == "deg/s":
        raise RecordingError(f"{where}: gyro looks like rad/s although deg/s was declared "
                             f"(the accelerometer turns {abs(s):.3g}× faster than the gyro says; 57.3 = rad/s)")


MAG_NOMINAL_UT = 50.0  # norm given to direction-only (arbitrary-unit) magnetometer data
_MAG_FACTOR = {"uT": 1.0, "gauss": 100.0, "mT": 1e3, "T": 1e6, "nT": 1e-3}  # to µT
_MAG_ALIAS = {"ut": "uT", "µt": "uT", "gauss": "gauss", "g": "gauss", "nt": "nT", "mt": "mT", "t": "T",
              "au": "au", "direction": "au"}


def mag_unit(name: str) -> str:
    """Canonical magnetometer unit: uT, gauss, nT, mT, T or au (``direction`` is au)."""
    u = _MAG_ALIAS.get(str(name).lower()) if str(name) not in ("T", "mT") else str(name)
    if u is None:
        raise RecordingError(f"magnetometer unit {name!r} is not one of uT, gauss, nT, mT, T, au (alias direction)")
    return u


def mag_to_ut(mag, unit: str) -> np.ndarray:
    """Magnetometer numbers in ``unit`` → µT. ``au`` (direction only, arbitrary units): scaled
    so that the median norm is :data:`MAG_NOMINAL_UT` (the filter uses the field's direction and
    its norm relative to a reference learnt from the data, so only the scale's constancy matters)."""
    mag = np.asarray(mag, np.float64)
    u = mag_unit(unit)
    if u != "au":
        return mag * _MAG_FACTOR[u]
    nrm = np.linalg.norm(mag, axis=1)
    nrm = nrm[np.isfinite(nrm)]
    med = float(np.median(nrm)) if nrm.size else 0.0
    return mag * (MAG_NOMINAL_UT / med) if med > 0 else mag


def _check_mag(rec, where, declared):
    nrm = np.linalg.norm(rec.mag, axis=1)
    med = float(np.median(nrm))
    if not np.any(nrm > 0):
        raise RecordingError(f"{where}: the magnetometer reads zero in every sample (no magnetometer fitted?); "
                             "pass --no-mag to run 6-axis")
    u = mag_unit(declared)
    if u == "au" or 5.0 <= med <= 2000.0:
        return
    raw = med / _MAG_FACTOR[u]  # the file's own numbers
    hints = []
    for cand in ("T", "mT", "gauss", "uT", "nT"):
        if cand != u and 15.0 <= raw * _MAG_FACTOR[cand] <= 150.0:
            hints.append(f"looks like {'tesla' if cand == 'T' else cand} although {declared} was declared")
            break
    if 0.7 <= raw <= 1.4:
        hints.append("or normalised (direction-only) data: --mag-units au")
    what = " ".join(hints) if hints else f"is far from the Earth's field although {declared} was declared"
    raise RecordingError(f"{where}: magnetometer {what} (median norm {med:.3g} µT after conversion; the Earth's field is "
                         "25-65 µT; set the unit with --mag-units or units.mag, au for direction-only data, "
                         "or --no-mag to ignore it)")


def validate(
    rec: Recording,
    declared_units: Mapping[str, str] | None = None,
    *,
    source: str | None = None,
    columns: Mapping[str, Sequence[str]] | None = None,
    rows: np.ndarray | None = None,
    row_label: str = "sample",
    check_units: bool = True,
    repair_timestamps: bool = False,
) -> Recording:
    """Raise :class:`RecordingError` if ``rec`` is unusable; return it (unchanged, unless
    ``repair_timestamps`` dropped samples with a repeated time stamp: then the repaired copy,
    with a note in ``extras["warnings"]``).

    ``declared_units``: the units the source claimed before conversion to SI, keys ``gyr``
    (``rad/s``/``deg/s``), ``acc`` (``m/s2``/``g``), ``mag`` (``uT``/``gauss``/``nT``/``T``);
    missing keys mean SI. Used to phrase the unit messages. ``source``: the file named in
    messages (default ``rec.source`` or ``rec.name``). ``columns``: the file's column names
    per field (``{"gyr": ["Gyroscope X (deg/s)", …]}``) for messages; ``rows`` maps sample
    index → row/line number in the file, called ``row_label`` in messages.
    """
    where = source or rec.source or rec.name
    units = dict(SI_UNITS)
    units.update(declared_units or {})
    if rec.n == 0:
        raise RecordingError(f"{where}: no samples (empty recording)")
    if rec.n < 2:
        raise RecordingError(f"{where}: only one sample; a recording needs at least two")
    _check_finite(rec, where, columns, rows, row_label)
    if repair_timestamps:
        rec2, k = drop_duplicate_timestamps(rec)
        if k:
            if rows is not None:
                rows = np.asarray(rows)[np.concatenate([[True], np.diff(np.asarray(rec.t, np.float64)) != 0])]
            rec = rec2
            add_warning(rec, f"{where}: dropped {k} sample(s) with a duplicate time stamp (--repair-timestamps)")
    _check_time(rec, where, columns, rows, row_label)
    _check_time_base(rec, where)
    if check_units:
        _check_acc(rec, where, units["acc"])
        _check_gyr(rec, where, units["gyr"])
        if rec.mag is not None:
            _check_mag(rec, where, units["mag"])
    return rec
