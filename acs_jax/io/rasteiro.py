"""Loader for the Rasteiro et al. (2015) ABB-robot IMU dataset (MATLAB ``.mat``), raw 9-axis units only.

Data: ``../shared/data/rasteiro/`` (README.md there; MIT licence, © 2015 Miguel Rasteiro).
Units read here: ``LSM9DS0``, ``MPU6050RM3100``, ``MPU6500RM3100`` (the DMP, SENTRAL and
XSENS files carry on-board orientation, not raw data, and are refused). The unit is told by
the file stem, or by ``unit=``.

What :func:`load_rasteiro` does, in order:

1. **Rows.** Channels are stored in rows (3×N); transposed to (N, 3). The first sample is
   all zeros in nearly every file: dropped when it is. Glitch rows (``MATLABtime`` reset
   to 0 mid-recording, NaN sensor values) are dropped. Time starts at 0 after that.
   Time stamps are the PC's receive times, delivered in bursts (dt 2.4 ms … 0.29 s, stalls
   up to 0.8 s): with ``time_base="steady"`` (default) the samples are re-timed on a steady
   sample clock (:func:`acs_jax.io.retime.steady_clock`, ``extras["time_base"]``) before the
   lag is estimated and the reference is taken at the sample times; ``"stamps"`` keeps
   the receive times (``extras["t_stamps"]`` keeps them). On the steady clock the gyro
   matches the robot better (the lag fit's rate-norm correlation: higher on 16 files, equal
   within 0.005 on 41, lower on V_500 S3 LSM9DS0, 0.872 → 0.854; see :mod:`acs_jax.io.retime`).
   The clock's period counts the lost samples (up to 7–8 % on three LSM9DS0 files): it comes
   out 10.00–10.07 ms for every LSM9DS0 file, 11.50–11.59 ms for the RM3100 units.
   Rows sampled before the reference starts (the start-up backlog, up to 3.8 s of samples
   the link delivers first) have no reference and are masked.
2. **Units.** Gyro: deg/s for the RM3100 units; the LSM9DS0's numbers match the robot at
   :data:`LSM9DS0_GYRO_SCALE` rad/s per unit (README, and re-measured by the regression of
   the lag-corrected reference rate on the gyro, ``extras["gyro_scale_fit"]``).
   Accelerometer: g → m/s² (× 9.80665). Magnetometer: µT.
3. **Axes.** The authors' remap into the ABB tool frame: MPU*/RM3100 ``mag (−y, −x, −z)``;
   LSM9DS0 ``gyro, acc (−y, x, z)``, ``mag (−y, x, −z)``. The IMU frame is still a few
   degrees off the tool frame (use :mod:`acs_jax.metrics_align` for scoring).
4. **Reference.** ``ABBquaternion`` (w,x,y,z) is earth→tool, so ``quat_ref`` is its
   conjugate (tool→earth, i.e. body→earth), normalised, sign-continuous. The earth frame
   is the robot base (z up: the accelerometer reads +g on the tool z axis at the start),
   *not* aligned with magnetic north: ``frame = "enu"`` only in the sense of z up, and
   ``extras["heading_arbitrary"] = True``. All-zero reference columns are NaN and masked.
   The top-level ``eV50p/MPU6050RM3100.mat`` stores the reference on ``ABBtime`` (not
   interpolated): it is interpolated here (nlerp) onto the sample times.
5. **Lag.** The reference is ≈ 100 ms out of step with the sensor stream (wireless link vs.
   robot controller). Per file, the lag ``L`` maximising the correlation of the gyro-rate
   norm ``‖ω(t)‖`` with the reference's rate norm ``‖ω_ref(t + L)‖`` (both on a uniform
   200 Hz grid, smoothed over 0.1 s; ``L`` searched over ±0.5 s in 5 ms steps, then refined
   by a parabola) is estimated, and the reference is re-sampled at ``t + L``
   (``extras["ref_lag_s"]``; README: gyro(t) matches ref(t − 0.1 s), i.e. ``L ≈ −0.1``).
   Samples whose shifted time falls outside the reference are NaN / masked out.
6. **Hard iron.** The RM3100 units carry ≈ 90–98 µT of hard iron, the LSM9DS0 32–37 µT,
   far above the ≈ 30–56 µT field. With ``mag_calibration="self"`` (default) the
   magnetometer is calibrated **on the recording itself**, as a user calibrating on site
   would: a sphere fit (:func:`fit_mag_sphere`: hard-iron offset and radius, linear least
   squares) or, with ``mag_model="ellipsoid"``, the constrained ellipsoid fit of
   :func:`acs_jax.calibration.magnetometer.ellipsoid_fit` (soft iron too), and the
   corrected field is stored (``extras["mag_hard_iron_uT"]``, ``extras["mag_raw"]``).
   The sphere is the default: on the eV50p files the ellipsoid leaves a smaller norm residual
   (0.3 against 3.2 µT) but absorbs the robot's position-dependent distortion into the soft
   iron and turns the heading worse (VQF online 9D heading 9.0° mean against 4.1°, up to 35°
   on Sequencia3).
   A file whose readings cover too few directions or that turns through less than one
   full turn in all (the linear moves of ``Sequencia2``: one 90° turn there and back)
   is calibrated on the same unit's ``Sequencia1`` file of the same speed folder, when it
   exists (``extras["mag_calibration"]`` says which). ``mag_calibration="none"`` keeps
   the raw field.

The result is a validated :class:`acs_jax.recording.Recording` (rad/s, m/s², µT).
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from acs_jax.recording import Recording, RecordingError

__all__ = ["load_rasteiro", "is_rasteiro", "fit_mag_sphere", "estimate_ref_lag", "ref_body_rate", "UNITS",
           "LSM9DS0_GYRO_SCALE", "rasteiro_files"]

UNITS = ("LSM9DS0", "MPU6050RM3100", "MPU6500RM3100")
_ORIENTATION_UNITS = ("MPU6050DMP", "MPU6500DMP", "SENTRAL", "SENTRAL2nd", "XSENS")
_VARS = ("MATLABtime", "SENSgyro", "SENSacc", "SENSmag", "ABBquaternion")
G0 = 9.80665
DEG = np.pi / 180.0
LSM9DS0_GYRO_SCALE = 1.12  # rad/s per stored unit (README: "matches the robot at ≈ 1.12 rad/s per unit")

# axis remaps into the ABB tool frame: new[:, i] = sign[i] * old[:, idx[i]]
_REMAP = {
    "LSM9DS0": {"gyr": ((1, 0, 2), (-1, 1, 1)), "acc": ((1, 0, 2), (-1, 1, 1)), "mag": ((1, 0, 2), (-1, 1, -1))},
    "MPU6050RM3100": {"gyr": ((0, 1, 2), (1, 1, 1)), "acc": ((0, 1, 2), (1, 1, 1)), "mag": ((1, 0, 2), (-1, -1, -1))},
}
_REMAP["MPU6500RM3100"] = _REMAP["MPU6050RM3100"]


def _remap(a: np.ndarray, unit: str, key: str) -> np.ndarray:
    idx, sign = _REMAP[unit][key]
    return a[:, list(idx)] * np.asarray(sign, np.float64)


# ----------------------------------------------------------------------------- quaternion helpers (float64)
def _qmul(p, q):
    from acs_jax.io.quat_np import qmul

    return qmul(p, q)


def _qconj(q):
    return np.asarray(q, np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def _sign_continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs so consecutive finite quaternions have a non-negative dot product."""
    q = q.copy()
    ok = np.flatnonzero(np.all(np.isfinite(q), axis=1))
    prev = None
    for k in ok:
        if prev is not None and np.dot(q[prev], q[k]) < 0:
            q[k] = -q[k]
        prev = k
    return q


def _interp_quat(t_src: np.ndarray, q_src: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """nlerp of sign-continuous ``q_src`` (finite rows only) at ``t_new``; NaN outside."""
    ok = np.all(np.isfinite(q_src), axis=1)
    ts, qs = t_src[ok], q_src[ok]
    out = np.full((len(t_new), 4), np.nan)
    if len(ts) < 2:
        return out
    k = np.searchsorted(ts, t_new, side="right") - 1
    inside = (k >= 0) & (k < len(ts) - 1) | (t_new == ts[-1])
    k = np.clip(k, 0, len(ts) - 2)
    span = ts[k + 1] - ts[k]
    w = np.clip((t_new - ts[k]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    a, b = qs[k], qs[k + 1]
    # a gap in the reference (masked columns) longer than 0.5 s is not bridged
    inside &= span <= 0.5
    m = a + w[:, None] * (b - a)
    m /= np.linalg.norm(m, axis=1, keepdims=True)
    out[inside] = m[inside]
    return out


def ref_body_rate(t: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Body-frame angular rate (rad/s, (N, 3)) of body→earth quaternions ``q`` at times ``t``
    by central differences: ``ω ≈ 2·vec(q_{k−1}* ⊗ q_{k+1}) / (t_{k+1} − t_{k−1})``; NaN
    where a neighbour is missing."""
    n = len(t)
    w = np.full((n, 3), np.nan)
    if n < 3:
        return w
    d = _qmul(_qconj(q[:-2]), q[2:])
    d = d * np.where(d[:, :1] < 0, -1.0, 1.0)
    w[1:-1] = 2.0 * d[:, 1:] / (t[2:] - t[:-2])[:, None]
    return w


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1:
        return x
    k = np.ones(n) / n
    return np.convolve(x, k, mode="same")


def estimate_ref_lag(t: np.ndarray, gyr: np.ndarray, t_ref: np.ndarray, q_ref: np.ndarray,
                     max_lag_s: float = 0.4, step_s: float = 0.005, grid_hz: float = 200.0,
                     span_s: float = 0.05, smooth_s: float = 0.1) -> tuple[float, float]:
    """``(L, r)``: the time offset (s) that best aligns the reference with the gyro, and the
    correlation there. ``gyr(t)`` matches the reference at ``t + L``.

    On a uniform ``grid_hz`` grid the reference's body rate is taken by central differences
    over ``± span_s`` (the reference is a 15 Hz signal interpolated onto bursty receive times:
    differences over adjacent samples are spikes), both rates are smoothed over ``smooth_s``,
    and ``r(L) = Σ ω·ω_ref(·+L) / √(Σ‖ω‖² Σ‖ω_ref‖²)`` (vectors: the IMU frame is within a few
    degrees of the tool frame) is maximised over ``|L| ≤ max_lag_s`` in ``step_s`` steps,
    refined by a parabola through the best three."""
    tr = np.arange(t_ref[0], t_ref[-1], 1.0 / grid_hz)
    tg = np.arange(max(t[0], t_ref[0]) + max_lag_s, min(t[-1], t_ref[-1]) - max_lag_s, 1.0 / grid_hz)
    if len(tg) < 2 * grid_hz or len(tr) < 2 * grid_hz:
        return 0.0, float("nan")
    sm = max(int(round(smooth_s * grid_hz)), 1)
    g = np.column_stack([_smooth(np.interp(tg, t, gyr[:, k]), sm) for k in range(3)])
    qa = _interp_quat(t_ref, q_ref, tr - span_s)
    qb = _interp_quat(t_ref, q_ref, tr + span_s)
    d = _qmul(_qconj(qa), qb)
    d = d * np.where(d[:, :1] < 0, -1.0, 1.0)
    w = 2.0 * d[:, 1:] / (2.0 * span_s)
    ok = np.all(np.isfinite(w), axis=1)
    if ok.sum() < grid_hz:
        return 0.0, float("nan")
    w = np.column_stack([_smooth(np.interp(tr, tr[ok], w[ok, k]), sm) for k in range(3)])
    lags = np.arange(-max_lag_s, max_lag_s + 0.5 * step_s, step_s)
    gg = np.sum(g * g)
    cc = np.empty(len(lags))
    for i, L in enumerate(lags):
        r = np.column_stack([np.interp(tg + L, tr, w[:, k]) for k in range(3)])
        den = np.sqrt(gg * np.sum(r * r))
        cc[i] = np.sum(g * r) / den if den > 0 else -np.inf
    i = int(np.argmax(cc))
    L = float(lags[i])
    if 0 < i < len(lags) - 1 and np.all(np.isfinite(cc[i - 1:i + 2])):
        a, b, c = cc[i - 1], cc[i], cc[i + 1]
        den = a - 2 * b + c
        if den < 0:
            L += float(0.5 * (a - c) / den * step_s)
    return L, float(cc[i])


def fit_mag_sphere(mag: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Hard-iron sphere fit: ``(b, r, rms)`` with ``‖m_i − b‖ ≈ r``, from the linear least
    squares ``‖m‖² = 2 m·b + (r² − ‖b‖²)``; ``rms`` is the RMS of ``‖m_i − b‖ − r`` (µT).
    Non-finite rows are skipped."""
    m = np.asarray(mag, np.float64)
    m = m[np.all(np.isfinite(m), axis=1)]
    if len(m) < 10:
        raise ValueError(f"{len(m)} valid magnetometer samples: too few for a sphere fit")
    A = np.column_stack([2.0 * m, np.ones(len(m))])
    y = np.sum(m * m, axis=1)
    sol, *_ = np.linalg.lstsq(A, y, rcond=None)
    b = sol[:3]
    r = float(np.sqrt(max(sol[3] + b @ b, 0.0)))
    rms = float(np.sqrt(np.mean((np.linalg.norm(m - b, axis=1) - r) ** 2)))
    return b, r, rms


def _mag_coverage(m: np.ndarray) -> float:
    """Smallest eigenvalue of the scatter of the (centred) readings' directions."""
    d = m - np.median(m, axis=0)
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return float(np.linalg.eigvalsh(d.T @ d / len(d))[0])


MIN_COVERAGE = 0.02  # as acs_jax.calibration.magnetometer.ellipsoid_fit
MIN_ROTATION_RAD = 2 * np.pi  # a file turned through less than one full turn in all (Sequencia2: one 90° turn
#                               there and back) cannot pin down a sphere: its fit is taken from Sequencia1


def _rotation_path(t: np.ndarray, gyr: np.ndarray) -> float:
    """Total angle turned (rad): ``Σ ‖ω‖ dt``."""
    return float(np.sum(np.linalg.norm(gyr[1:], axis=1) * np.diff(t)))


def _read_mat(path: Path) -> dict:
    import scipy.io

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "Duplicate variable name None" (opaque MATLAB objects)
            m = scipy.io.loadmat(path)
    except Exception as e:
        raise RecordingError(f"{path}: cannot read MAT file ({e}); truncated or corrupt?") from None
    return m


def is_rasteiro(path: str | Path) -> bool:
    """Whether a ``.mat`` file is a Rasteiro recording (it holds the dataset's variables)."""
    try:
        import scipy.io

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            names = set(scipy.io.loadmat(str(path), variable_names=list(_VARS)))  # whosmat fails on the opaque objects
    except Exception:
        return False
    return all(v in names for v in _VARS)


def _unit_of(path: Path, unit: str | None) -> str:
    if unit is not None:
        if unit not in UNITS:
            raise RecordingError(f"{path}: unit {unit!r} is not one of the raw 9-axis units ({', '.join(UNITS)})")
        return unit
    stem = path.stem
    if stem in UNITS:
        return stem
    if stem in _ORIENTATION_UNITS:
        raise RecordingError(f"{path}: {stem} files hold on-board orientation, not raw 9-axis data; "
                             f"only {', '.join(UNITS)} are loaded")
    raise RecordingError(f"{path}: cannot tell the unit from the file name; pass unit= ({', '.join(UNITS)})")


def _raw(path: Path, unit: str) -> dict:
    """Rows cleaned, SI units, axes remapped; the reference as read (earth→tool), not shifted."""
    m = _read_mat(path)
    missing = [v for v in _VARS if v not in m]
    if missing:
        raise RecordingError(f"{path}: not a Rasteiro recording (missing {', '.join(missing)})")
    t = np.asarray(m["MATLABtime"], np.float64).reshape(-1)
    n = len(t)

    def rows(key, width):
        a = np.asarray(m[key], np.float64)
        if a.shape == (width, n):
            return a.T
        if a.shape == (n, width):
            return a
        raise RecordingError(f"{path}: {key} has shape {a.shape}; expected ({width}, {n})")

    gyr, acc, mag = rows("SENSgyro", 3), rows("SENSacc", 3), rows("SENSmag", 3)
    qa = np.asarray(m["ABBquaternion"], np.float64)
    t_ref = None
    if qa.shape == (4, n):
        qa = qa.T
    elif qa.ndim == 2 and qa.shape[0] == 4 and "ABBtime" in m and np.asarray(m["ABBtime"]).size == qa.shape[1]:
        t_ref = np.asarray(m["ABBtime"], np.float64).reshape(-1)  # reference not interpolated onto MATLABtime
        qa = qa.T
    else:
        raise RecordingError(f"{path}: ABBquaternion has shape {qa.shape}; expected (4, {n})")
    keep = np.all(np.isfinite(np.hstack([gyr, acc, mag])), axis=1) & np.isfinite(t)
    zero = np.all(gyr == 0, axis=1) & np.all(acc == 0, axis=1)
    keep &= ~zero                                     # the all-zero first sample (and any other)
    # glitch rows: MATLABtime reset to 0 after the start
    keep[1:] &= t[1:] > 0
    idx = np.flatnonzero(keep)
    # anything still not strictly increasing: keep the running maximum only
    if len(idx) > 1:
        ok = np.concatenate([[True], np.diff(t[idx]) > 0])
        while not ok.all():
            idx = idx[ok]
            ok = np.concatenate([[True], np.diff(t[idx]) > 0])
    if len(idx) < 10:
        raise RecordingError(f"{path}: fewer than 10 usable samples")
    dropped = n - len(idx)
    t0 = t[idx[0]]
    if unit == "LSM9DS0":
        gscale = LSM9DS0_GYRO_SCALE
    else:
        gscale = DEG
    g = _remap(gyr[idx] * gscale, unit, "gyr")
    a = _remap(acc[idx] * G0, unit, "acc")
    h = _remap(mag[idx], unit, "mag")
    if t_ref is None:
        q = qa[idx]
        tq = t[idx]
    else:
        q = qa
        tq = t_ref
    q = q.copy()
    bad = np.all(q == 0, axis=1) | ~np.all(np.isfinite(q), axis=1)
    q[bad] = np.nan
    with np.errstate(invalid="ignore"):
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
    q_be = _sign_continuous(_qconj(q))              # earth→tool conjugated: tool (body) → earth
    okq = np.all(np.isfinite(q_be), axis=1)
    return {"t": t[idx] - t0, "gyr": g, "acc": a, "mag": h, "t_ref": tq[okq] - t0, "q_ref": q_be[okq],
            "dropped": dropped, "ref_missing": int(np.sum(bad)), "ref_interpolated_here": t_ref is not None}


def _fit_mag(h: np.ndarray, model: str, source: str):
    """``(correct, info)``: a function mapping raw readings to calibrated ones, and the fit."""
    if model == "sphere":
        b, r, rms = fit_mag_sphere(h)
        return (lambda x: x - b), {"mag_hard_iron_uT": b.tolist(), "mag_radius_uT": r, "mag_fit_rms_uT": rms,
                                   "mag_model": "sphere"}
    if model == "ellipsoid":
        from acs_jax.calibration.magnetometer import ellipsoid_fit

        fit = ellipsoid_fit(h, source=source)
        M = np.asarray(fit.calibration.mag_M, np.float64)
        b = np.asarray(fit.calibration.mag_b, np.float64)
        return (lambda x: np.linalg.solve(M, (x - b).T).T), {
            "mag_hard_iron_uT": b.tolist(), "mag_soft_iron": M.tolist(), "mag_fit_rms_uT": float(fit.rms),
            "mag_model": "ellipsoid"}
    raise ValueError(f"mag_model must be 'sphere' or 'ellipsoid', got {model!r}")


def load_rasteiro(path: str | Path, unit: str | None = None, *, lag: float | str = "estimate",
                  mag_calibration: str = "self", mag_model: str = "sphere", validate: bool = True,
                  time_base: str = "steady") -> Recording:
    """One Rasteiro recording of a raw 9-axis unit as a :class:`Recording` (see the module docstring).

    ``lag``: ``"estimate"`` (per file, default), a number of seconds (reference taken at
    ``t + lag``) or 0 for none. ``mag_calibration``: ``"self"`` (fit on this file, falling back
    to the unit's ``Sequencia1`` file of the same speed folder when this one covers too few
    directions) or ``"none"``. ``mag_model``: ``"sphere"`` or ``"ellipsoid"``. ``time_base``:
    ``"steady"`` (default: re-timed on a steady sample clock) or ``"stamps"`` (receive times).
    """
    if time_base not in ("steady", "stamps"):
        raise ValueError(f"time_base must be 'steady' or 'stamps', got {time_base!r}")
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    unit = _unit_of(path, unit)
    d = _raw(path, unit)
    t, g = d["t"], d["gyr"]
    clock = None
    if time_base == "steady":
        from acs_jax.io.retime import steady_clock

        clock = steady_clock(t)
        t = clock.t  # sample times on the PC clock (the reference's): τ ≤ t
    if lag == "estimate":
        L, corr = estimate_ref_lag(t, g, d["t_ref"], d["q_ref"])
    else:
        L, corr = float(lag), float("nan")
    q_ref = _interp_quat(d["t_ref"], d["q_ref"], t + L)
    mask = np.all(np.isfinite(q_ref), axis=1)
    extras = {"unit": unit, "ref_lag_s": L, "ref_lag_corr": corr, "rows_dropped": d["dropped"],
              "ref_missing_columns": d["ref_missing"], "heading_arbitrary": True,
              "earth_frame": "ABB robot base (z up; x not magnetic north)",
              "speed": path.parent.parent.name if path.parent.name.startswith("Sequencia") else path.parent.name,
              "path_id": path.parent.name if path.parent.name.startswith("Sequencia") else "top-level"}
    if clock is not None:
        from acs_jax.io.retime import clock_extras, retime_note

        extras.update(clock_extras(clock, d["t"]))  # t_stamps: the receive times, as read
        extras["warnings"] = [retime_note(str(path), extras["time_base"])]
    # gyro scale check: regress the reference rate on the gyro (lag-corrected)
    wr = ref_body_rate(t, q_ref)
    ok = np.all(np.isfinite(wr), axis=1) & (np.linalg.norm(g, axis=1) > 0.1)
    if ok.sum() > 50:
        gs, ws = g[ok], wr[ok]
        extras["gyro_scale_fit"] = float(np.sum(gs * ws) / np.sum(gs * gs))
    h = d["mag"]
    if mag_calibration == "self":
        src, hfit = "self", h
        weak = _mag_coverage(h) < MIN_COVERAGE or _rotation_path(t, g) < MIN_ROTATION_RAD
        if weak:
            alt = path.parent.parent / "Sequencia1" / path.name
            if alt.exists() and alt.resolve() != path.resolve():
                hfit = _raw(alt, unit)["mag"]
                src = f"{alt.parent.parent.name}/Sequencia1/{alt.name}"
            else:
                src = "self (little rotation: weak fit)"
        correct, info = _fit_mag(hfit, mag_model, str(path))
        hc = correct(h)
        extras.update(info)
        extras["mag_calibration"] = src
        extras["mag_raw"] = h
        h = hc
    elif mag_calibration != "none":
        raise ValueError(f"mag_calibration must be 'self' or 'none', got {mag_calibration!r}")
    rec = Recording(t=t - t[0], gyr=g, acc=d["acc"], mag=h, quat_ref=q_ref, eval_mask=mask, name=_name(path),
                    frame="enu", source=str(path), extras=extras)
    if validate:
        from acs_jax.io.validate import validate as _validate

        rec = _validate(rec)
    return rec


def _name(path: Path) -> str:
    parts = [p for p in (path.parent.parent.name, path.parent.name) if p]
    if path.parent.name.startswith("Sequencia"):
        return f"{path.parent.parent.name}_{path.parent.name.replace('Sequencia', 'S')}_{path.stem}"
    return f"{path.parent.name}_{path.stem}" if parts else path.stem


def rasteiro_files(root: str | Path, include_duplicates: bool = False) -> list[Path]:
    """The raw 9-axis unit files under ``root`` (``…/rasteiro`` or its ``DataSets``), sorted.
    Without ``include_duplicates`` the top-level ``eV50p/MPU6050RM3100.mat`` (a longer copy of
    ``eV50p/Sequencia1``) and ``V_500/Sequencia2/LSM9DS0.mat`` (byte-identical to eV50p's) are
    left out."""
    root = Path(root)
    if (root / "DataSets").is_dir():
        root = root / "DataSets"
    out = sorted(p for u in UNITS for p in root.glob(f"*/Sequencia*/{u}.mat"))
    if include_duplicates:
        out += sorted(p for u in UNITS for p in root.glob(f"*/{u}.mat"))
    else:
        out = [p for p in out if not (p.parent.parent.name == "V_500" and p.parent.name == "Sequencia2"
                                      and p.stem == "LSM9DS0")]
    return out
