"""Loader for BROAD trials (Laidig et al. 2021), ``.hdf5`` and ``.mat`` (identical content).

Fields: ``imu_gyr`` rad/s, ``imu_acc`` m/s², ``imu_mag`` µT, ``opt_quat`` (w,x,y,z,
IMU→ENU), ``movement`` (evaluation mask), ``sampling_rate`` Hz, ``opt_pos`` m (kept in
``extras``). Licence of the data: CC BY 4.0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acs_jax.recording import Recording, RecordingError

__all__ = ["load_broad"]

_FIELDS = ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement", "sampling_rate")


def _read_hdf5(path: Path) -> dict:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            missing = [k for k in _FIELDS if k not in f and k not in f.attrs]
            if missing:
                raise RecordingError(f"{path}: not a BROAD trial (missing {', '.join(missing)})")
            d = {k: np.asarray(f[k]) for k in f.keys()}
            d["sampling_rate"] = float(np.asarray(f.attrs["sampling_rate"] if "sampling_rate" in f.attrs else f["sampling_rate"]).reshape(-1)[0])
    except OSError as e:
        raise RecordingError(f"{path}: cannot read HDF5 file ({e.args[0] if e.args else e}); truncated or corrupt?") from None
    return d


def _read_mat(path: Path) -> dict:
    import scipy.io

    try:
        m = scipy.io.loadmat(path)
    except Exception as e:  # scipy raises several types on corrupt files
        raise RecordingError(f"{path}: cannot read MAT file ({e}); truncated or corrupt?") from None
    missing = [k for k in _FIELDS if k not in m]
    if missing:
        raise RecordingError(f"{path}: not a BROAD trial (missing {', '.join(missing)})")
    d = {k: np.asarray(v) for k, v in m.items() if not k.startswith("__")}
    d["sampling_rate"] = float(np.asarray(m["sampling_rate"]).reshape(-1)[0])
    d["movement"] = np.asarray(m["movement"]).reshape(-1)
    return d


def load_broad(path: str | Path, validate: bool = True) -> Recording:
    """Read one BROAD trial; time starts at 0 and steps by ``1 / sampling_rate``.

    With ``validate`` the result has passed :func:`acs_jax.io.validate.validate` (NaN rows
    of the optical reference are allowed)."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.suffix.lower() in (".hdf5", ".h5"):
        d = _read_hdf5(path)
    elif path.suffix.lower() == ".mat":
        d = _read_mat(path)
    else:
        raise RecordingError(f"{path}: BROAD trials are .hdf5 or .mat files")
    fs = d["sampling_rate"]
    if not np.isfinite(fs) or fs <= 0:
        raise RecordingError(f"{path}: sampling_rate = {fs:g}: must be a positive number of Hz")
    notes = []
    for key, width in (("imu_gyr", 3), ("imu_acc", 3), ("imu_mag", 3), ("opt_quat", 4)):
        a = np.asarray(d[key])
        if a.ndim != 2 or width not in a.shape:
            raise RecordingError(f"{path}: {key} has shape {a.shape}; expected (N, {width})")
        if a.shape[1] != width and a.shape[0] == width:  # stored as (3, N): MATLAB / column-major writers
            d[key] = a.T
            notes.append(f"{key} {a.shape}")
    if notes:
        notes = [f"{path}: transposed {', '.join(notes)} to (N, 3)/(N, 4) (stored as rows of samples' axes)"]
    n = d["imu_gyr"].shape[0]
    if n == 0:
        raise RecordingError(f"{path}: empty trial")
    t = np.arange(n, dtype=np.float64) / fs
    q = np.asarray(d["opt_quat"], dtype=np.float64)
    extras = {"sampling_rate": fs}
    if "opt_pos" in d:
        extras["opt_pos"] = np.asarray(d["opt_pos"], dtype=np.float64)
    rec = Recording(
        t=t,
        gyr=np.asarray(d["imu_gyr"], dtype=np.float64),
        acc=np.asarray(d["imu_acc"], dtype=np.float64),
        mag=np.asarray(d["imu_mag"], dtype=np.float64),
        quat_ref=q,
        eval_mask=np.asarray(d["movement"]).reshape(-1).astype(bool),
        name=path.stem,
        frame="enu",
        source=str(path),
        extras={**extras, **({"warnings": notes} if notes else {})},
    )
    if validate:
        from acs_jax.io.validate import validate as _validate

        _validate(rec)
    return rec
