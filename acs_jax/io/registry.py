"""One entry point for every recording format: :func:`load_recording`, :func:`save_recording`.

Formats (``format=`` / ``--format``):

========== ================================================================================
broad      BROAD trial, ``.hdf5``/``.h5`` or ``.mat`` (:func:`acs_jax.io.broad.load_broad`)
rasteiro   Rasteiro ABB-robot ``.mat`` of a raw 9-axis unit (:func:`acs_jax.io.rasteiro.load_rasteiro`);
           a ``.mat`` holding that dataset's variables is read as one without ``format``
csv        the default CSV layout (:mod:`acs_jax.io.csv`)
fusion     x-io Fusion ``sensor_data.csv`` (preset ``configs/formats/fusion_xio.toml``)
<preset>   any other file stem in ``configs/formats/`` (e.g. ``imucal_ferraris``)
npz        acs_jax's lossless ``.npz`` (or a plain array archive, :mod:`acs_jax.io.npz`)
mcap       MCAP log with IMU (and magnetometer) messages (:mod:`acs_jax.io.mcap_io`)
FILE.toml  a CSV mapping file (format in :mod:`acs_jax.io.csv`)
========== ================================================================================

Without ``format`` the suffix decides: ``.hdf5 .h5 .mat`` → broad, ``.npz`` → npz,
``.mcap`` → mcap, ``.csv``/``.txt`` → the default layout if its header has the default
columns, else the first preset whose columns are all in the header (Fusion's header is
recognised this way), else an error naming the missing columns.
Every loaded recording has passed :func:`acs_jax.io.validate.validate`.
"""

from __future__ import annotations

from pathlib import Path

from acs_jax.recording import Recording, RecordingError

__all__ = ["load_recording", "save_recording", "FORMATS", "preset_paths", "resolve_format"]

FORMATS = ("broad", "csv", "fusion", "npz", "mcap", "rasteiro")
_ALIASES = {"fusion": "fusion_xio", "imucal": "imucal_ferraris"}
_SUFFIX = {".hdf5": "broad", ".h5": "broad", ".mat": "broad", ".npz": "npz", ".mcap": "mcap", ".csv": "csv-auto",
           ".txt": "csv-auto"}
_NO_MCAP = "MCAP support is not installed in this build"


def preset_paths() -> dict[str, Path]:
    """Built-in CSV mapping presets: ``{stem: path}`` from ``configs/formats/`` of the
    checkout, or ``acs_jax/configs/formats/`` where an installed package carries them."""
    from acs_jax.config import CONFIG_DIR

    out: dict[str, Path] = {}
    for d in (Path(__file__).resolve().parent.parent / "configs" / "formats", CONFIG_DIR / "formats"):
        if d.is_dir():
            out.update({p.stem: p for p in sorted(d.glob("*.toml"))})
    return out


def mcap_module(path):
    """The MCAP module, or a one-line :class:`RecordingError` naming ``path`` if this build lacks it."""
    try:
        import importlib

        mcap_io = importlib.import_module("acs_jax.io.mcap_io")
    except ModuleNotFoundError as e:
        if e.name in ("acs_jax.io.mcap_io", "mcap"):
            raise RecordingError(f"{path}: {_NO_MCAP}") from None
        raise
    return mcap_io


def _auto_csv(path: Path):
    """The mapping for a ``.csv`` from its header: None (default layout) or a CsvFormat."""
    from acs_jax.io.csv import DEFAULT_FORMAT, header_matches, read_mapping

    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if header_matches(path, DEFAULT_FORMAT):
        return None
    for p in preset_paths().values():
        fmt = read_mapping(p)
        if header_matches(path, fmt):
            return fmt
    return None  # the default loader then names the missing columns


def resolve_format(path: str | Path, format: str | None = None) -> str:
    """The loader that :func:`load_recording` will use: a name of :data:`FORMATS`,
    ``csv-auto``, ``preset:<stem>`` or ``mapping:<path>``."""
    path = Path(path)
    if format is None:
        fmt = _SUFFIX.get(path.suffix.lower())
        if fmt is None:
            raise RecordingError(f"{path}: unknown file type {path.suffix or '(no suffix)'!r}; "
                                 f"pass --format ({', '.join(FORMATS)} or a mapping .toml)")
        return fmt
    if format in FORMATS and format != "fusion":
        return format
    presets = preset_paths()
    stem = _ALIASES.get(format, format)
    if stem in presets:
        return f"preset:{stem}"
    if format.endswith(".toml") or Path(format).exists():
        if not Path(format).exists():
            raise RecordingError(f"{format}: no such mapping file")
        return f"mapping:{format}"
    raise RecordingError(f"{path}: unknown format {format!r} (known: {', '.join(FORMATS + tuple(p for p in presets if p not in _ALIASES.values()))}, "
                         "or a mapping .toml)")


def load_recording(path: str | Path, format: str | None = None, *, imu_topic: str | None = None,
                   mag_topic: str | None = None, validate: bool = True, mag_units: str | None = None,
                   repair_timestamps: bool = False, time_base: str = "auto") -> Recording:
    """Load any supported recording as a :class:`Recording` (SI units), validated.

    ``format``: see the module docstring (None: by suffix / CSV header). ``imu_topic``,
    ``mag_topic``: MCAP topics (None: the loader picks the only/first suitable one).
    ``mag_units``: the magnetometer's unit in the file, overriding the layout's (CSV); for
    other formats (stored in µT by definition) only ``au``/``direction`` (direction-only
    data, rescaled to a nominal norm, :func:`acs_jax.io.validate.mag_to_ut`) or ``uT``.
    ``repair_timestamps``: drop samples whose time stamp repeats the previous one (a note
    goes to ``extras["warnings"]``) instead of refusing the file.
    ``time_base``: ``"auto"`` (default) re-times stamps that arrive in bursts (receive times
    of a buffered link) on a steady sample clock, ``"steady"`` always, ``"stamps"`` never
    (:mod:`acs_jax.io.retime`; a note goes to ``extras["warnings"]``).
    """
    from acs_jax.io.retime import apply_time_base, check_time_base

    check_time_base(time_base)  # before the loading
    rec = _load_recording(path, format, imu_topic, mag_topic, validate, mag_units, repair_timestamps, time_base)
    return apply_time_base(rec, time_base) if validate else rec


def _load_recording(path, format, imu_topic, mag_topic, validate, mag_units, repair_timestamps, time_base):
    from acs_jax.io.csv import load_csv
    from acs_jax.io.validate import mag_to_ut, mag_unit
    from acs_jax.io.validate import validate as _validate

    path = Path(path)
    if path.is_dir() and format is None and (path / "metadata.yaml").exists():
        format = "mcap"  # a ROS 2 bag directory
    if path.is_dir() and format != "mcap":
        raise RecordingError(f"{path}: is a directory, expected a recording file")
    kind = resolve_format(path, format)
    if path.exists() and path.is_file() and path.stat().st_size == 0:
        raise RecordingError(f"{path}: empty file")
    if path.is_file():  # unreadable (EACCES …): the OS error itself, not "truncated or corrupt?" from a reader
        with open(path, "rb"):
            pass
    csv_kw = {"validate": validate, "mag_units": mag_units, "repair_timestamps": repair_timestamps}
    if kind == "csv":
        return load_csv(path, None, **csv_kw)
    elif kind == "csv-auto":
        return load_csv(path, _auto_csv(path), **csv_kw)
    elif kind.startswith("preset:"):
        return load_csv(path, preset_paths()[kind[7:]], **csv_kw)
    elif kind.startswith("mapping:"):
        return load_csv(path, kind[8:], **csv_kw)
    mu = None if mag_units is None else mag_unit(mag_units)
    if mu not in (None, "uT", "au"):
        raise RecordingError(f"{path}: --mag-units {mag_units} applies to CSV input only; {kind} stores µT "
                             "(au/direction for direction-only data is accepted)")
    if kind == "broad" and path.suffix.lower() == ".mat" and format is None:
        from acs_jax.io.rasteiro import is_rasteiro

        if is_rasteiro(path):
            kind = "rasteiro"
    if kind == "rasteiro":
        from acs_jax.io.rasteiro import load_rasteiro

        rec = load_rasteiro(path, validate=False, time_base="stamps" if time_base == "stamps" else "steady")
    elif kind == "broad":
        from acs_jax.io.broad import load_broad

        rec = load_broad(path, validate=False)
    elif kind == "npz":
        from acs_jax.io.npz import load_npz

        rec = load_npz(path, validate=False)
    elif kind == "mcap":
        if not path.exists():
            raise RecordingError(f"{path}: no such file")
        rec = mcap_module(path).load_mcap(path, imu_topic=imu_topic, mag_topic=mag_topic)
    else:  # pragma: no cover - resolve_format returns only the kinds above
        raise RecordingError(f"{path}: unsupported format {kind}")
    if mu == "au" and rec.mag is not None:
        rec = rec.replace(mag=mag_to_ut(rec.mag, "au"))
    if not validate:
        return rec
    return _validate(rec, {"mag": mu} if mu else None, repair_timestamps=repair_timestamps)


def save_recording(rec: Recording, path: str | Path) -> None:
    """Write ``rec`` atomically; the suffix decides: ``.csv`` (default layout), ``.npz``
    (lossless), ``.mcap``."""
    path = Path(path)
    suf = path.suffix.lower()
    if suf == ".csv":
        from acs_jax.io.csv import save_csv

        save_csv(rec, path)
    elif suf == ".npz":
        from acs_jax.io.npz import save_npz

        save_npz(rec, path)
    elif suf == ".mcap":
        mcap_module(path).save_recording_mcap(rec, path)
    else:
        raise RecordingError(f"{path}: cannot write {suf or 'files without a suffix'!r}; use .csv, .npz or .mcap")
