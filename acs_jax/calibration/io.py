"""Calibration files (TOML): the ``[calibration]`` table, an optional ``[calibration_report]``.

Matrices are nested lists (row-major), vectors lists, in the units of the recording the fit
used (m/s², rad/s, µT, °C). Loading reads ``[calibration]`` only and ignores any other table
(a file may also hold ``[filter]``); saving keeps the other tables of an existing file.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.errors import CalibrationError
from acs_jax.calibration.model import Calibration
from acs_jax.config import read_toml, write_toml

__all__ = ["save_calibration", "load_calibration", "read_calibration", "check_matrices", "FIELDS", "COND_LIMIT"]

FIELDS = ("acc_M", "acc_b", "gyr_M", "gyr_b", "mag_M", "mag_b", "temp_ref", "acc_temp_bias", "acc_temp_scale",
          "gyr_temp_bias", "gyr_temp_scale")
_UNITS = {"acc_M": "reading per m/s^2 (eq. 1)", "acc_b": "m/s^2 (reading units)", "gyr_M": "reading per rad/s (eq. 2)",
          "gyr_b": "rad/s (reading units)", "mag_M": "soft iron", "mag_b": "hard iron, reading units", "temp_ref": "degC",
          "acc_temp_bias": "per axis, coefficients of dT^1..dT^K", "acc_temp_scale": "relative, dT^1..dT^K",
          "gyr_temp_bias": "per axis, dT^1..dT^K", "gyr_temp_scale": "relative, dT^1..dT^K"}


def save_calibration(path: str | Path, calib: Calibration, report=None, keep_other_tables: bool = True) -> None:
    """Write ``calib`` (and ``report``: a FitResult, a list of them, or a dict) atomically."""
    path = Path(path)
    tables = {}
    if keep_other_tables and path.exists():
        try:
            tables = {k: v for k, v in read_toml(path).items() if k not in ("calibration", "calibration_report")}
        except ValueError:
            tables = {}
    tables["calibration"] = {f: np.asarray(getattr(calib, f), np.float64) for f in FIELDS}
    tables["calibration"]["temp_ref"] = float(calib.temp_ref)
    if report is not None:
        reps = report if isinstance(report, (list, tuple)) else [report]
        rt = {}
        for r in reps:
            if isinstance(r, dict):
                rt.update(r)
                continue
            d = r.summary()
            d["std"] = {f: np.asarray(getattr(r.std, f), np.float64) for f in FIELDS if np.any(np.asarray(getattr(r.std, f)))}
            rt[r.kind] = d
        tables["calibration_report"] = rt
    write_toml(path, tables, {"calibration": _UNITS}, header="acs_jax calibration (acs_jax.calibration.io)")


COND_LIMIT = 10.0       # refuse matrices whose condition number is above this (see check_matrices)
IDENTITY_NOTE = 0.5     # note matrices with an entry further than this from the identity's
MATRICES = ("acc_M", "gyr_M", "mag_M")


def check_matrices(calib, source: str = "calibration", force: bool = False) -> dict:
    """Check the three matrices before they are inverted: ``{name: {det, cond, identity_deviation}, "notes": [...]}``.

    A real sensor's matrix is close to a scaled rotation: gains within a few tens of per cent
    and axes a few degrees from orthogonal, so its 2-norm condition number is near 1 (a
    two-axis compass or a strong soft-iron fit: 2-3). Refused, with a one-line
    :class:`CalibrationError` naming ``source`` and the matrix:

    * a **mirrored** matrix (``det < 0``: one axis flipped, e.g. a sign error; the filter
      would see a left-handed sensor);
    * a **near-singular** one, condition number above ``COND_LIMIT`` = 10 (a 10x gain
      difference between two directions, or two axes within ~11 deg of each other: no real
      IMU looks like that, and the inverse amplifies noise by the same factor);
    * with ``force=True`` both are accepted (a note says so), except an **exactly singular**
      or non-finite matrix, which cannot be inverted at all.

    ``identity_deviation`` is ``max |M − I|``; above ``IDENTITY_NOTE`` a note says the matrix
    is far from the identity (fine for readings in other units, suspicious otherwise).
    """
    rep = {"notes": []}
    problems = []
    for name in MATRICES:
        M = np.asarray(getattr(calib, name), np.float64)
        if not np.all(np.isfinite(M)):
            raise CalibrationError(f"{source}: [calibration] {name} has NaN/inf entries: it cannot be used")
        sv = np.linalg.svd(M, compute_uv=False)
        det = float(np.linalg.det(M))
        cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")
        dev = float(np.abs(M - np.eye(3)).max())
        rep[name] = {"det": det, "cond": cond, "identity_deviation": dev}
        if sv[-1] <= sv[0] * 1e3 * np.finfo(np.float64).eps:
            raise CalibrationError(f"{source}: [calibration] {name} is singular (det {det:.3g}, condition number "
                                   f"{cond:.3g}): it cannot be inverted, even when forced; re-fit or fix the file")
        if det < 0:
            problems.append(f"{name} is mirrored (det {det:.4g} < 0: one axis is flipped; check the signs)")
        elif cond > COND_LIMIT:
            problems.append(f"{name} is near-singular (condition number {cond:.3g} > {COND_LIMIT:g}: no real sensor "
                            "is this distorted)")
        if dev > IDENTITY_NOTE:
            rep["notes"].append(f"{name} is far from the identity (max |M - I| = {dev:.3g})")
    if problems and not force:
        raise CalibrationError(f"{source}: [calibration] {problems[0]}; pass --force-calib (force=True) to use it anyway")
    rep["notes"] = [f"forced: {p}" for p in problems] + rep["notes"]
    return rep


def read_calibration(path: str | Path, dtype=jnp.float32, force: bool = False) -> tuple[Calibration, dict]:
    """``(calibration, check)``: :func:`load_calibration` plus the :func:`check_matrices` report."""
    d = read_toml(path)
    if "calibration" not in d:
        raise ValueError(f"{path}: no [calibration] table")
    t = d["calibration"]
    unknown = [k for k in t if k not in FIELDS and not isinstance(t[k], dict)]
    if unknown:
        raise ValueError(f"{path}: unknown [calibration] field(s) {', '.join(unknown)}")
    K = np.asarray(t.get("acc_temp_bias", np.zeros((3, 2)))).reshape(3, -1).shape[1]
    # built in NumPy float64 and cast once, to the precision JAX has enabled (no float64 warnings without x64)
    eye, z3, zk = np.eye(3), np.zeros(3), np.zeros((3, K))
    vals = {"acc_M": eye, "acc_b": z3, "gyr_M": eye, "gyr_b": z3, "mag_M": eye, "mag_b": z3, "temp_ref": np.float64(25.0),
            "acc_temp_bias": zk, "acc_temp_scale": zk, "gyr_temp_bias": zk, "gyr_temp_scale": zk}
    for f in FIELDS:
        if f in t:
            try:
                v = np.asarray(t[f], np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"{path}: [calibration] {f} is not a number array") from None
            ref = vals[f]
            if v.size != ref.size:
                raise ValueError(f"{path}: [calibration] {f} has {v.size} values, expected {ref.size}")
            vals[f] = v.reshape(ref.shape)
    raw = Calibration(**vals)
    check = check_matrices(raw, str(path), force)
    dt = jax.dtypes.canonicalize_dtype(dtype)
    return Calibration(**{f: jnp.asarray(v, dt) for f, v in vals.items()}), check


def load_calibration(path: str | Path, dtype=jnp.float32, force: bool = False) -> Calibration:
    """:class:`Calibration` from the ``[calibration]`` table; missing fields keep the identity.

    The matrices are checked first (:func:`check_matrices`): mirrored or near-singular ones are
    refused unless ``force``; an exactly singular one always. ``dtype`` float64 gives float32
    when JAX's x64 mode is off (silently: that is JAX's precision, not an error in the file).
    """
    return read_calibration(path, dtype, force)[0]
