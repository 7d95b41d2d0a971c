"""CSV recordings: the default layout, and any other layout through a small TOML mapping.

Default layout
==============
A header line naming the columns (any order, extra columns ignored)::

    t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z[,mag_x,mag_y,mag_z][,temp][,qw,qx,qy,qz][,eval_mask][,seq]

in s, rad/s, m/s², µT, °C; ``qw..qz`` a reference orientation body→ENU; ``eval_mask``
(or ``mask``) 1/0 or true/false; ``seq`` (or ``counter``) the sensor's own sample counter
(integers, wrapping at the least power of 2 or 10 above the largest, or at
``format.seq_modulus``): where the stamps are receive times that arrive in bursts, the
re-timing takes the sample clock from it (:func:`acs_jax.io.retime.counter_clock`: exact, lost
samples included). A ``seq`` column of the default layout that is no counter (a count that
repeats or goes back) is left out with a warning naming the line; one a mapping declares is a
file error. Optional groups must be complete (all three ``mag_*``,
all four ``q*``). Lines starting with ``#`` and blank lines are skipped. An empty
reference cell (or ``nan``) is a missing reference sample; empty sensor cells are errors.

Mapping file (TOML)
===================
Other layouts and units are described by a mapping; presets live in
``configs/formats/`` (``fusion_xio.toml``: x-io Fusion's ``sensor_data.csv``;
``imucal_ferraris.toml``: imucal's Ferraris session)::

    [format]
    name = "my logger"       # shown in messages
    delimiter = ","          # one character; "\\t" for tabs, " " for whitespace-separated
    decimal = "."            # "," for decimal commas (1,5); the delimiter must then be another
    skip_rows = 0            # lines (≥ 0) to skip before the header (or the data, without header)
    header = true            # false: columns below are 0-based indices (≥ 0) instead of names
    sample_rate = 102.4      # Hz (> 0; alias rate_hz); needed when units.time = "samples" or there is no t column
    frame = "enu"            # earth frame of the reference quaternion (enu | ned)
    seq_modulus = 256        # optional: where the sample counter (columns.seq) wraps

    [columns]                # a name (header = true) or an index (header = false) per field
    t = "Time (s)"           # optional if sample_rate is given
    gyr = ["Gx", "Gy", "Gz"] # required
    acc = ["Ax", "Ay", "Az"] # required
    mag = ["Mx", "My", "Mz"] # optional, as are temp = "T", quat = [w, x, y, z], eval_mask = "m", seq = "Count"

    [units]
    time = "s"               # s | ms | us | ns | samples (a sample index; uses sample_rate)
    gyr = "deg/s"            # rad/s | deg/s
    acc = "g"                # m/s2 | g   (1 g = 9.80665 m/s²)
    mag = "uT"               # uT | gauss | nT | mT | T | au (alias direction: arbitrary units, direction only)
    temp = "C"               # C | K

Unknown tables and keys are errors naming them. ``au`` magnetometer data are scaled to a
median norm of 50 µT (:func:`acs_jax.io.validate.mag_to_ut`). When the default layout's
columns are missing, the error carries (``RecordingError.hint``, printed by the command
line) a mapping for the file's own columns, guessed from their names
(:func:`suggest_mapping`), ready to save and pass as ``--format``.

Every column a mapping names must be present. The loader converts to SI and runs
:func:`acs_jax.io.validate.validate` with the declared units, so a mapping that says deg/s
for a gyro in rad/s is caught (see that module for the heuristics). Messages name file
line numbers (1-based, as an editor shows them).
"""

from __future__ import annotations

import csv as _csv
import dataclasses
import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from acs_jax.atomic import atomic_write
from acs_jax.recording import Recording, RecordingError

__all__ = ["CsvFormat", "load_csv", "save_csv", "read_mapping", "DEFAULT_FORMAT", "header_matches", "STANDARD_GRAVITY",
           "suggest_mapping"]

STANDARD_GRAVITY = 9.80665
_GYR = {"rad/s": 1.0, "deg/s": math.pi / 180.0}
_ACC = {"m/s2": 1.0, "m/s^2": 1.0, "m/s²": 1.0, "g": STANDARD_GRAVITY}
_MAG = {"ut": 1.0, "µt": 1.0, "gauss": 100.0, "g": 100.0, "nt": 1e-3, "mt": 1e3, "t": 1e6,
        "au": None, "direction": None}  # None: arbitrary units (direction only), scaled to a nominal norm
_TIME = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9}
_FORMAT_KEYS = ("name", "delimiter", "decimal", "skip_rows", "header", "sample_rate", "rate_hz", "frame", "seq_modulus")
_UNIT_KEYS = ("time", "gyr", "acc", "mag", "temp")
_FIELDS = {"t": 1, "gyr": 3, "acc": 3, "mag": 3, "temp": 1, "quat": 4, "eval_mask": 1, "seq": 1}


@dataclass(frozen=True)
class CsvFormat:
    """A parsed mapping: which column holds which field, in which unit."""

    name: str = "default CSV layout"
    delimiter: str = ","
    skip_rows: int = 0
    header: bool = True
    sample_rate: float | None = None
    frame: str = "enu"
    decimal: str = "."  # "," for decimal commas (1,5); then the delimiter is not ","
    seq_modulus: int | None = None  # where the sample counter wraps (None: inferred)
    columns: dict[str, list[Any]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    optional: frozenset[str] = frozenset()  # fields used only if all their columns are present
    alternatives: dict[str, list[list[Any]]] = field(default_factory=dict)  # other names per field

    def required_names(self) -> list:
        return [c for f, cols in self.columns.items() if f not in self.optional for c in cols]


DEFAULT_FORMAT = CsvFormat(
    columns={
        "t": ["t"],
        "gyr": ["gyr_x", "gyr_y", "gyr_z"],
        "acc": ["acc_x", "acc_y", "acc_z"],
        "mag": ["mag_x", "mag_y", "mag_z"],
        "temp": ["temp"],
        "quat": ["qw", "qx", "qy", "qz"],
        "eval_mask": ["eval_mask"],
        "seq": ["seq"],
    },
    units={"time": "s", "gyr": "rad/s", "acc": "m/s2", "mag": "uT", "temp": "C"},
    optional=frozenset({"mag", "temp", "quat", "eval_mask", "seq"}),
    alternatives={"eval_mask": [["mask"]], "seq": [["counter"]]},
)


def read_mapping(path: str | Path) -> CsvFormat:
    """Parse a mapping TOML file (format in the module docstring)."""
    from acs_jax.config import read_toml

    path = Path(path)
    try:
        d = read_toml(path)
    except ValueError as e:
        raise RecordingError(str(e)) from None
    return mapping_from_dict(d, source=str(path))


def mapping_from_dict(d: Mapping[str, Any], source: str = "mapping") -> CsvFormat:
    """:class:`CsvFormat` from the parsed TOML tables ``format``, ``columns``, ``units``."""
    unknown = set(d) - {"format", "columns", "units"}
    if unknown:
        raise RecordingError(f"{source}: unknown table(s) {', '.join(sorted(unknown))} (expected format, columns, units)")
    fmt = dict(d.get("format", {}))
    for table, known in (("format", _FORMAT_KEYS), ("units", _UNIT_KEYS)):
        extra = set(dict(d.get(table, {}))) - set(known)
        if extra:
            raise RecordingError(f"{source}: unknown key(s) {', '.join(f'{table}.{k}' for k in sorted(extra))} "
                                 f"(known: {', '.join(known)})")
    cols_in = dict(d.get("columns", {}))
    units = {k: str(v) for k, v in dict(d.get("units", {})).items()}
    cols: dict[str, list] = {}
    for k, v in cols_in.items():
        if k not in _FIELDS:
            raise RecordingError(f"{source}: unknown column field {k!r} (known: {', '.join(_FIELDS)})")
        v = list(v) if isinstance(v, (list, tuple)) else [v]
        if len(v) != _FIELDS[k]:
            raise RecordingError(f"{source}: columns.{k} needs {_FIELDS[k]} column(s), got {len(v)}")
        cols[k] = v
    for req in ("gyr", "acc"):
        if req not in cols:
            raise RecordingError(f"{source}: columns.{req} is required")
    header = bool(fmt.get("header", True))
    for k, v in cols.items():
        for c in v:
            if header and not isinstance(c, str):
                raise RecordingError(f"{source}: columns.{k} must be column names when header = true")
            if not header and (not isinstance(c, int) or isinstance(c, bool)):
                raise RecordingError(f"{source}: columns.{k} must be 0-based column indices when header = false")
            if not header and c < 0:
                raise RecordingError(f"{source}: columns.{k} = {v}: column index {c} is negative "
                                     "(indices are 0-based from the first column; negative ones are not allowed)")
    delim = str(fmt.get("delimiter", ","))
    delim = "\t" if delim in ("\\t", "tab") else delim
    if len(delim) != 1:
        raise RecordingError(f"{source}: format.delimiter must be one character, got {delim!r}")
    sr = fmt.get("sample_rate", fmt.get("rate_hz"))
    if sr is not None:
        if isinstance(sr, bool) or not isinstance(sr, (int, float)) or not math.isfinite(sr) or sr <= 0:
            raise RecordingError(f"{source}: format.sample_rate = {sr!r}: must be a positive number of Hz")
    skip = fmt.get("skip_rows", 0)
    if isinstance(skip, bool) or not isinstance(skip, int) or skip < 0:
        raise RecordingError(f"{source}: format.skip_rows = {skip!r}: must be a whole number ≥ 0 (lines to skip)")
    decimal = str(fmt.get("decimal", "."))
    if decimal not in (".", ","):
        raise RecordingError(f"{source}: format.decimal = {decimal!r}: must be \".\" or \",\"")
    if decimal == "," and delim == ",":
        raise RecordingError(f"{source}: format.decimal = \",\" needs another delimiter (e.g. delimiter = \";\")")
    mod = fmt.get("seq_modulus")
    if mod is not None and (isinstance(mod, bool) or not isinstance(mod, int) or mod < 2):
        raise RecordingError(f"{source}: format.seq_modulus = {mod!r}: must be a whole number >= 2 (where the "
                             "sample counter wraps, e.g. 256 for an 8-bit counter)")
    if mod is not None and "seq" not in cols:
        raise RecordingError(f"{source}: format.seq_modulus is given but columns.seq (the sample counter) is not")
    if ("t" not in cols or units.get("time") == "samples") and sr is None:
        raise RecordingError(f"{source}: without a time column in seconds, format.sample_rate (Hz) is needed")
    for key, table in (("gyr", _GYR), ("acc", _ACC), ("time", {**_TIME, "samples": 1.0})):
        if key in units and units[key] not in table:
            raise RecordingError(f"{source}: units.{key} = {units[key]!r} is not one of {', '.join(table)}")
    if "mag" in units and units["mag"].lower() not in _MAG:
        raise RecordingError(f"{source}: units.mag = {units['mag']!r} is not one of uT, gauss, nT, mT, T, "
                             "au (direction only; alias direction)")
    if "temp" in units and units["temp"] not in ("C", "K"):
        raise RecordingError(f"{source}: units.temp = {units['temp']!r} is not one of C, K")
    return CsvFormat(
        name=str(fmt.get("name", Path(source).stem)),
        delimiter=delim,
        skip_rows=int(skip),
        decimal=decimal,
        header=header,
        sample_rate=None if sr is None else float(sr),
        frame=str(fmt.get("frame", "enu")),
        seq_modulus=None if mod is None else int(mod),
        columns=cols,
        units={"time": "s", "gyr": "rad/s", "acc": "m/s2", "mag": "uT", "temp": "C", **units},
    )


# ----------------------------------------------------------------------------- reading
def _read_text(path: Path) -> str:
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    raw = path.read_bytes()
    if not raw.strip():
        raise RecordingError(f"{path}: empty file")
    if b"\x00" in raw[:4096]:
        raise RecordingError(f"{path}: binary data, not a CSV text file")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _split(line: str, delim: str) -> list[str]:
    if delim == " ":
        return line.split()
    return [f.strip() for f in next(_csv.reader([line], delimiter=delim))]


def read_header(path: str | Path, fmt: CsvFormat) -> list[str]:
    """The column names in ``path``'s header line under ``fmt`` (``[]`` if unreadable)."""
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as f:
            lines = []
            for line in f:
                if line.strip() and not line.lstrip().startswith("#"):
                    lines.append(line.rstrip("\r\n"))
                if len(lines) > fmt.skip_rows:
                    break
        return _split(lines[fmt.skip_rows], fmt.delimiter) if len(lines) > fmt.skip_rows else []
    except (OSError, _csv.Error, IndexError):
        return []


def header_matches(path: str | Path, fmt: CsvFormat) -> bool:
    """Whether ``path``'s header has every column ``fmt`` requires (for auto-detection)."""
    if not fmt.header:
        return False
    names = set(read_header(path, fmt))
    return bool(names) and set(fmt.required_names()) <= names


def _resolve(fmt: CsvFormat, header: list[str] | None, ncols: int, path: Path) -> dict[str, list[int]]:
    """Field → column indices; raises naming every missing column."""
    out: dict[str, list[int]] = {}
    missing: list[str] = []
    for fld, cols in fmt.columns.items():
        cands = [cols] + fmt.alternatives.get(fld, [])
        if header is None:
            bad = [c for c in cols if c >= ncols]
            if bad:
                missing += [f"#{c}" for c in bad]
            else:
                out[fld] = list(cols)
            continue
        found = None
        for cand in cands:
            if all(c in header for c in cand):
                found = [header.index(c) for c in cand]
                break
        if found is not None:
            out[fld] = found
            continue
        present = [c for c in cols if c in header]
        if fld in fmt.optional and not present:
            continue
        if fld in fmt.optional:
            raise RecordingError(f"{path}: incomplete column group {fld}: has {', '.join(present)} "
                                 f"but not {', '.join(c for c in cols if c not in header)}")
        missing += [str(c) for c in cols if c not in header]
    if missing:
        found = ", ".join(header) if header is not None else f"{ncols} columns"
        msg = f"{path}: missing column(s) {', '.join(missing)} for {fmt.name} (found: {found})"
        raise RecordingError(msg, hint=suggest_mapping(header, fmt.delimiter, path) if header is not None else None)
    if "t" not in out and fmt.sample_rate is None:
        raise RecordingError(f"{path}: missing column t and no sample rate given")
    return out


_AXIS_RE = None


def _axis_of(name: str) -> str | None:
    """The axis letter (x, y, z) a column name carries as its own token: ``Gyroscope X (deg/s)``,
    ``gyr_x``, ``AccY``, ``gz``; None if there is none or several."""
    import re

    global _AXIS_RE
    if _AXIS_RE is None:
        _AXIS_RE = re.compile(r"(?:^|[^a-z])([xyz])(?:$|[^a-z])|(?<=[a-z])([XYZ])(?:$|[^A-Za-z])|^[a-z]([xyz])$")
    m = _AXIS_RE.search(name.lower()) or _AXIS_RE.search(name)
    if m is None:
        return None
    return next(g for g in m.groups() if g).lower()


_SENSOR_WORDS = {
    "gyr": ("gyr", "gyro", "angular", "omega", "rot_rate", "rotation", "ang_vel", "angvel"),
    "acc": ("acc", "accel", "linear"),
    "mag": ("mag", "compass", "field"),
}
_SHORT = {"gyr": "g", "acc": "a", "mag": "m"}


def _guess_columns(header: list[str]) -> dict[str, list[str]]:
    """Field → the header's column names that look like it (by name), for :func:`suggest_mapping`."""
    low = [h.lower() for h in header]
    out: dict[str, list[str]] = {}
    used: set[int] = set()
    for fld, words in _SENSOR_WORDS.items():
        cand = [i for i, h in enumerate(low) if any(w in h for w in words) and i not in used]
        if len(cand) < 3:  # gx, gy, gz / ax … / mx …
            cand = [i for i, h in enumerate(low) if h in tuple(_SHORT[fld] + a for a in "xyz") and i not in used]
        by_axis = {}
        for i in cand:
            a = _axis_of(header[i])
            if a is not None and a not in by_axis:
                by_axis[a] = i
        if len(by_axis) == 3:
            out[fld] = [header[by_axis[a]] for a in "xyz"]
            used.update(by_axis.values())
    for i, h in enumerate(low):
        if i not in used and (h in ("t", "time", "timestamp", "stamp", "sec", "seconds")
                              or any(w in h for w in ("time", "stamp"))):
            out["t"] = [header[i]]
            break
    return out


def _guess_unit(names: list[str], fld: str) -> str | None:
    text = " ".join(names).lower()
    if fld == "gyr":
        return "deg/s" if ("deg" in text or "dps" in text or "°" in text) else ("rad/s" if "rad" in text else None)
    if fld == "acc":
        if "m/s" in text or "ms2" in text or "ms^2" in text:
            return "m/s2"
        return "g" if ("(g)" in text or "_g" in text or "[g]" in text) else None
    if fld == "mag":
        for key, unit in (("gauss", "gauss"), ("(g)", "gauss"), ("nt", "nT"), ("ut", "uT"), ("µt", "uT"), ("mt", "mT")):
            if key in text:
                return unit
        return None
    if fld == "time":
        for key, unit in (("(ms)", "ms"), ("_ms", "ms"), ("[ms]", "ms"), ("(us)", "us"), ("_us", "us"), ("(ns)", "ns"),
                          ("_ns", "ns")):
            if key in text:
                return unit
        return "s"
    return None


def suggest_mapping(header: list[str], delimiter: str = ",", path: str | Path = "data.csv") -> str:
    """A ready-to-edit ``--format`` mapping TOML for a file with columns ``header``: fields
    guessed by name (gyro, accelerometer, magnetometer, time), units from the names where
    they say; with hints for the delimiter, decimal commas and files without a time column."""
    other = next((d for d in (";", "\t", "|", " ") if len(header) == 1 and d in header[0]), None)
    if other is not None:  # one column: the file is likely split by another delimiter
        header = header[0].split() if other == " " else [c.strip() for c in header[0].split(other)]
    guess = _guess_columns(header)
    lines = [f"# To read {Path(path).name}, save these lines as a mapping file (e.g. mapping.toml; the columns and "
             "units are guessed from the names: check them) and pass --format mapping.toml:"]
    fmt_lines = ["[format]"]
    if other is not None:
        label = "\\t" if other == "\t" else other
        fmt_lines.append(f'delimiter = "{label}"   # the header is one column when split at "{delimiter}"')
    else:
        fmt_lines.append(f'delimiter = "{delimiter}"   # one character; "\\t" for tabs, " " for spaces')
    fmt_lines.append('# decimal = ","        # for decimal commas (1,5); then the delimiter must be another, e.g. ";"')
    if "t" not in guess:
        fmt_lines.append("sample_rate = 100.0     # Hz: no time column found, so time = sample index / rate")
    else:
        fmt_lines.append("# sample_rate = 100.0   # Hz: for a file without a time column (then leave out t below)")
    lines += fmt_lines
    q = lambda v: '"' + v.replace('"', '\\"') + '"'  # noqa: E731
    lines.append("[columns]")
    for fld in ("t", "gyr", "acc", "mag"):
        if fld in guess:
            v = guess[fld]
            lines.append(f"{fld} = {q(v[0]) if fld == 't' else '[' + ', '.join(q(c) for c in v) + ']'}")
        elif fld in ("gyr", "acc"):
            lines.append(f'{fld} = ["?", "?", "?"]   # not recognised by name: name the x, y, z columns')
        elif fld == "mag":
            lines.append('# mag = ["?", "?", "?"]   # optional')
    lines.append("[units]")
    if "t" in guess:
        lines.append(f'time = "{_guess_unit(guess["t"], "time")}"   # s | ms | us | ns | samples')
    for fld, choices in (("gyr", "rad/s | deg/s"), ("acc", "m/s2 | g"), ("mag", "uT | gauss | nT | mT | T | au")):
        if fld == "mag" and "mag" not in guess:
            continue
        u = _guess_unit(guess.get(fld, []), fld)
        lines.append(f'{fld} = "{u or choices.split(" | ")[0]}"   # {choices}' + ("" if u else " (not in the names: check)"))
    return "\n".join(lines)


def _to_float(cells: np.ndarray, lines: np.ndarray, names: list[str], path: Path, bool_ok: bool = False,
              empty_ok: bool = True, decimal: str = ".") -> np.ndarray:
    c = np.char.strip(cells.astype(str))
    if decimal == ",":
        c = np.char.replace(c, ",", ".")
    empty = c == ""
    if not empty_ok and empty.any():
        i, j = (int(v[0]) for v in np.nonzero(empty))
        more = int(empty.sum()) - 1
        raise RecordingError(f"{path}: empty cell at row {i + 1} column {names[j]} (line {lines[i]})"
                             + (f", and {more} more empty cell(s)" if more else ""))
    c = np.where(empty, "nan", c)
    if bool_ok:
        low = np.char.lower(c)
        c = np.where(low == "true", "1", np.where(low == "false", "0", c))
    try:
        return c.astype(np.float64)
    except ValueError:
        for i in range(c.shape[0]):
            for j in range(c.shape[1]):
                try:
                    float(c[i, j])
                except ValueError:
                    raise RecordingError(f"{path}: line {lines[i]}, column {names[j]}: {str(c[i, j])!r} is not a number") from None
        raise


def load_csv(path: str | Path, mapping: str | Path | CsvFormat | Mapping | None = None, *, validate: bool = True,
             mag_units: str | None = None, repair_timestamps: bool = False) -> Recording:
    """Read a CSV recording in the default layout, or the layout of ``mapping``.

    ``mapping``: None (default layout), a path to a mapping TOML file, a
    :class:`CsvFormat`, or the parsed TOML as a dict. Returns a :class:`Recording` in SI
    units (``extras["format"]`` names the layout); with ``validate`` the result has passed
    :func:`acs_jax.io.validate.validate`.
    """
    from acs_jax.io.validate import validate as _validate

    path = Path(path)
    if mapping is None:
        fmt = DEFAULT_FORMAT
    elif isinstance(mapping, CsvFormat):
        fmt = mapping
    elif isinstance(mapping, Mapping):
        fmt = mapping_from_dict(mapping)
    else:
        fmt = read_mapping(mapping)
    if mag_units is not None:  # the caller's word on the magnetometer's unit beats the layout's
        if mag_units.lower() not in _MAG:
            raise RecordingError(f"--mag-units {mag_units!r}: not one of uT, gauss, nT, mT, T, au (alias direction)")
        fmt = dataclasses.replace(fmt, units={**fmt.units, "mag": mag_units})

    text = _read_text(path)
    lines: list[tuple[int, str]] = []
    for i, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if s and not s.startswith("#"):
            lines.append((i, line))
    lines = lines[fmt.skip_rows:]
    if not lines:
        raise RecordingError(f"{path}: empty file (no header or data)")
    header = None
    if fmt.header:
        header = _split(lines[0][1], fmt.delimiter)
        lines = lines[1:]
    if not lines:
        raise RecordingError(f"{path}: no data rows after the header")
    try:
        if fmt.delimiter == " ":
            rows = [ln.split() for _, ln in lines]
        else:
            rows = list(_csv.reader((ln for _, ln in lines), delimiter=fmt.delimiter))
    except _csv.Error as e:
        raise RecordingError(f"{path}: malformed CSV ({e})") from None
    line_no = np.array([i for i, _ in lines])
    ncols = len(header) if header is not None else len(rows[0])
    counts = np.fromiter((len(r) for r in rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(counts != ncols)
    if bad.size:
        k = int(bad[0])
        if k == len(rows) - 1 and counts[k] < ncols:
            raise RecordingError(f"{path}: truncated file? last line {line_no[k]} has {counts[k]} of {ncols} fields")
        raise RecordingError(f"{path}: line {line_no[k]} has {counts[k]} fields, expected {ncols}")
    idx = _resolve(fmt, header, ncols, path)
    table = np.array(rows, dtype=str)
    names_of = {f: [header[i] if header is not None else f"#{i}" for i in ix] for f, ix in idx.items()}
    vals = {f: _to_float(table[:, ix], line_no, names_of[f], path, bool_ok=(f == "eval_mask"),
                         empty_ok=f in ("quat", "eval_mask"), decimal=fmt.decimal) for f, ix in idx.items()}

    u = fmt.units
    n = table.shape[0]
    if "t" in vals and u.get("time", "s") != "samples":
        t = vals["t"][:, 0] * _TIME[u.get("time", "s")]
    elif "t" in vals:
        t = vals["t"][:, 0] / fmt.sample_rate
    else:
        t = np.arange(n, dtype=np.float64) / fmt.sample_rate
    gyr = vals["gyr"] * _GYR[u["gyr"]]
    acc = vals["acc"] * _ACC[u["acc"]]
    mag = None
    if "mag" in vals:
        from acs_jax.io.validate import mag_to_ut

        mag = mag_to_ut(vals["mag"], u["mag"])
    temp = None
    if "temp" in vals:
        temp = vals["temp"][:, 0] - (273.15 if u.get("temp") == "K" else 0.0)
    quat = vals.get("quat")
    mask = None
    if "eval_mask" in vals:
        m = vals["eval_mask"][:, 0]
        if not np.all(np.isfinite(m)):
            k = int(np.flatnonzero(~np.isfinite(m))[0])
            raise RecordingError(f"{path}: line {line_no[k]}: empty or NaN value in column {names_of['eval_mask'][0]}")
        mask = m != 0
    extras = {"format": fmt.name}
    if "seq" in vals:  # the sensor's sample counter: the clock of acs_jax.io.retime.counter_clock
        from acs_jax.io.retime import CounterError, unwrap_counter

        seq = vals["seq"][:, 0]
        try:
            unwrap_counter(seq, fmt.seq_modulus)
        except CounterError as e:
            where = "" if e.row is None else f"line {line_no[e.row]}: "
            msg = f"{path}: {where}column {names_of['seq'][0]} (the sample counter): {e.reason}"
            if "seq" in fmt.optional:  # the default layout: a column that happens to be called seq
                extras["warnings"] = [f"{msg}; not a sample counter, ignored"]
                seq = None
            else:  # a mapping declared it a counter: a file error
                raise RecordingError(msg) from None
        if seq is not None:
            extras["seq"] = seq
            if fmt.seq_modulus is not None:
                extras["seq_modulus"] = fmt.seq_modulus
    rec = Recording(t=t, gyr=gyr, acc=acc, mag=mag, temp=temp, quat_ref=quat, eval_mask=mask, name=path.stem,
                    frame=fmt.frame, source=str(path), extras=extras)
    if validate:
        cols = {"t": names_of.get("t", ["t"]), **{f: names_of[f] for f in ("gyr", "acc", "mag", "temp") if f in names_of}}
        declared = {"gyr": u["gyr"], "acc": u["acc"], "mag": u["mag"]}
        rec = _validate(rec, declared, columns=cols, rows=line_no, row_label="line",
                        repair_timestamps=repair_timestamps)
    return rec


# ----------------------------------------------------------------------------- writing
def save_csv(rec: Recording, path: str | Path) -> None:
    """Write ``rec`` in the default layout, atomically, every value at full float64 precision
    (``%.17g`` round-trips exactly). The reference is written in ``rec.frame`` as stored."""
    cols = ["t", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z"]
    parts = [rec.t[:, None], rec.gyr, rec.acc]
    if rec.mag is not None:
        cols += ["mag_x", "mag_y", "mag_z"]
        parts.append(rec.mag)
    if rec.temp is not None:
        cols += ["temp"]
        parts.append(rec.temp[:, None])
    if rec.quat_ref is not None:
        cols += ["qw", "qx", "qy", "qz"]
        parts.append(rec.quat_ref)
    data = np.concatenate([np.asarray(p, dtype=np.float64) for p in parts], axis=1)
    fmt = ["%.17g"] * data.shape[1]
    seq = rec.extras.get("seq")
    if seq is not None and len(seq) == rec.n:  # the sensor's sample counter, as read
        cols += ["seq"]
        data = np.concatenate([data, np.asarray(seq, np.float64)[:, None]], axis=1)
        fmt.append("%d")
    if rec.eval_mask is not None:
        cols += ["eval_mask"]
        data = np.concatenate([data, rec.eval_mask[:, None].astype(np.float64)], axis=1)
        fmt.append("%d")
    buf = io.StringIO()
    np.savetxt(buf, data, fmt=fmt, delimiter=",", header=",".join(cols), comments="")
    with atomic_write(path) as f:
        f.write(buf.getvalue())
