"""Lossless ``.npz`` storage of a :class:`Recording` (all fields, SI units, float64)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from acs_jax.atomic import atomic_path
from acs_jax.recording import Recording, RecordingError

__all__ = ["save_npz", "load_npz"]

_ARRAYS = ("t", "gyr", "acc", "mag", "temp", "quat_ref", "eval_mask")


def save_npz(rec: Recording, path: str | Path) -> None:
    """Write every field; ``extras`` entries that are arrays are kept as ``extra_<name>``."""
    arrays = {k: getattr(rec, k) for k in _ARRAYS if getattr(rec, k) is not None}
    meta = {"name": rec.name, "frame": rec.frame, "source": rec.source, "extras": {}}
    for k, v in rec.extras.items():
        if isinstance(v, np.ndarray):
            arrays[f"extra_{k}"] = v
        else:
            try:
                json.dumps(v)
                meta["extras"][k] = v
            except TypeError:
                pass
    arrays["meta_json"] = np.asarray(json.dumps(meta))
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)


def _plain_npz(d: dict, path: Path) -> Recording:
    """A plain array archive: ``gyr`` rad/s, ``acc`` m/s², optional ``mag`` µT, ``temp`` °C,
    ``quat_ref``, ``eval_mask``, and ``t`` s or a scalar ``sampling_rate`` Hz (the layout of
    VQF's test data)."""
    missing = [k for k in ("gyr", "acc") if k not in d]
    if "t" not in d and "sampling_rate" not in d:
        missing.append("t or sampling_rate")
    if missing:
        raise RecordingError(f"{path}: not a recording .npz (missing {', '.join(missing)}; found {', '.join(sorted(d))})")
    gyr = np.asarray(d["gyr"], dtype=np.float64)
    if "t" in d:
        t = np.asarray(d["t"], dtype=np.float64).reshape(-1)
    else:
        fs = float(np.asarray(d["sampling_rate"]).reshape(-1)[0])
        if not np.isfinite(fs) or fs <= 0:
            raise RecordingError(f"{path}: sampling_rate = {fs:g}: must be a positive number of Hz")
        t = np.arange(gyr.shape[0], dtype=np.float64) / fs

    def opt(k, dtype=np.float64):
        return None if k not in d else np.asarray(d[k], dtype=dtype)

    return Recording(t=t, gyr=gyr, acc=np.asarray(d["acc"], dtype=np.float64), mag=opt("mag"), temp=opt("temp"),
                     quat_ref=opt("quat_ref"), eval_mask=opt("eval_mask", bool), name=path.stem, source=str(path))


def load_npz(path: str | Path, validate: bool = True) -> Recording:
    """Read a recording written by :func:`save_npz`, or a plain array archive (see
    :func:`_plain_npz`); with ``validate`` it has passed :func:`acs_jax.io.validate.validate`."""
    from acs_jax.io.validate import validate as _validate

    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception as e:
        raise RecordingError(f"{path}: cannot read .npz ({e}); truncated or corrupt?") from None
    if "meta_json" not in d:
        rec = _plain_npz(d, path)
        return _validate(rec) if validate else rec
    if "t" not in d:
        raise RecordingError(f"{path}: not an acs_jax recording (.npz without t)")
    meta = json.loads(str(d.pop("meta_json")))
    extras = dict(meta.get("extras", {}))
    for k in list(d):
        if k.startswith("extra_"):
            extras[k[6:]] = d.pop(k)
    kw = {k: d.get(k) for k in _ARRAYS}
    if kw["eval_mask"] is not None:
        kw["eval_mask"] = kw["eval_mask"].astype(bool)
    rec = Recording(**kw, name=meta.get("name", path.stem), frame=meta.get("frame", "enu"),
                    source=str(path), extras=extras)
    return _validate(rec) if validate else rec
