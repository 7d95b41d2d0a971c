"""Options and helpers shared by the ``estimate`` and ``evaluate`` subcommands."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Iterable

from acs_jax.cli.main import CLIError

FORMAT_HELP = ("input format: broad (.hdf5/.mat), csv (default layout t,gyr_x..,acc_x..[,mag_x..][,temp][,qw..qz]), "
               "fusion (x-io Fusion sensor_data.csv), npz, mcap, a preset name from configs/formats/, or a mapping "
               "FILE.toml (see acs_jax/io/csv.py); default: by suffix, CSV layouts recognised by their header")


def add_input_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", metavar="FMT", default=None, help=FORMAT_HELP)
    p.add_argument("--params", metavar="FILE", default=None,
                   help="filter parameters: a TOML file with a [filter] table (default: configs/default.toml; a 6-axis "
                        "run, --no-mag or a recording without magnetometer, takes configs/default_6d.toml)")
    p.add_argument("--calib", metavar="FILE", default=None,
                   help="sensor calibration: a TOML file with a [calibration] table, applied before the filter")
    p.add_argument("--force-calib", action="store_true",
                   help="use a --calib whose matrices look wrong (mirrored, det < 0, or condition number above 10); "
                        "an exactly singular one is refused anyway")
    p.add_argument("--no-mag", action="store_true",
                   help="ignore the magnetometer (6-axis mode: roll and pitch absolute, yaw from the gyro only)")
    p.add_argument("--imu-topic", metavar="T", default=None, help="MCAP only: topic of the IMU messages (default: auto)")
    p.add_argument("--mag-topic", metavar="T", default=None, help="MCAP only: topic of the magnetometer messages (default: auto)")
    add_data_options(p)


MAG_UNITS = ("uT", "gauss", "nT", "mT", "T", "au", "direction")


def add_data_options(p: argparse.ArgumentParser) -> None:
    """Options about the input data itself: magnetometer unit, time-stamp repair and time base, gap limit."""
    p.add_argument("--mag-units", metavar="U", default=None, choices=MAG_UNITS,
                   help="unit of the magnetometer numbers, overriding the layout's: uT, gauss, nT, mT, T, or au "
                        "(alias direction) for direction-only / normalised data in arbitrary units")
    p.add_argument("--repair-timestamps", action="store_true",
                   help="drop samples whose time stamp repeats the previous one (e.g. millisecond rounding), with a "
                        "warning and a count, instead of refusing the file")
    add_time_base_option(p)
    p.add_argument("--max-gap", metavar="SECONDS", type=float, default=None,
                   help="longest accepted step between time stamps (default: max(1 s, 50 x the median step)); "
                        "longer gaps are refused (see --on-gap)")


def add_time_base_option(p: argparse.ArgumentParser, also: str = "") -> None:
    """``--time-base auto|stamps|steady`` (:mod:`acs_jax.io.retime`); ``also`` ends the help."""
    from acs_jax.io.retime import TIME_BASES

    p.add_argument("--time-base", choices=TIME_BASES, default="auto",
                   help="time stamps that arrive in bursts (receive times of a buffered serial or radio link: many "
                        "steps far shorter than the sample period, then a stall) under-count the turns inside a "
                        "burst. auto (default): re-time such stamps on a steady sample clock (acs_jax.io.retime; from the "
                        "sensor's sample counter where the file has one, a CSV seq column), with a note; steady: "
                        f"always; stamps: use the stamps as they are{also}")


def add_gap_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--on-gap", choices=("error", "split"), default="error",
                   help="a time-stamp gap longer than --max-gap: error (default), or split the run there and let "
                        "the filter start again (re-align) after the gap; output rows stay one per input sample")


def load_input(path, args, *, validate: bool = True):
    """Load one recording with the options of :func:`add_input_options`; notes any warnings the
    loader left (``extras["warnings"]``: repaired time stamps, a transposed dataset …)."""
    from acs_jax.io import load_recording

    kw = {}
    if getattr(args, "mag_units", None) is not None:
        kw["mag_units"] = args.mag_units
    if getattr(args, "repair_timestamps", False):
        kw["repair_timestamps"] = True
    kw["time_base"] = getattr(args, "time_base", "auto") or "auto"
    rec = load_recording(path, getattr(args, "format", None), imu_topic=getattr(args, "imu_topic", None),
                         mag_topic=getattr(args, "mag_topic", None), validate=validate, **kw)
    for w in rec.extras.get("warnings", ()):
        note(f"warning: {w}")
    return rec


def check_max_gap(args) -> float | None:
    v = getattr(args, "max_gap", None)
    if v is not None and not (v > 0 and v < float("inf")):
        raise CLIError(f"--max-gap {v}: must be a positive number of seconds")
    return v


def gap_segments(rec, args) -> list:
    """The recording as one piece, or cut at its time-stamp gaps (``--on-gap split``); with
    ``--on-gap error`` (the default) a gap is a :class:`CLIError` naming the rows."""
    from acs_jax.recording import default_max_gap, find_gaps, split_at_gaps

    lim = check_max_gap(args)
    lim = default_max_gap(rec.t) if lim is None else lim
    gaps = find_gaps(rec.t, lim)
    if gaps.size == 0:
        return [rec]
    where = rec.source or rec.name
    shown = ", ".join(f"{rec.t[k] - rec.t[k - 1]:.3g} s before row {k + 1} (t = {rec.t[k]:.6g} s)" for k in gaps[:5])
    more = f" and {gaps.size - 5} more" if gaps.size > 5 else ""
    if getattr(args, "on_gap", "error") != "split":
        hint = "--on-gap split to restart the filter after each gap" if hasattr(args, "on_gap") else \
            "split the file, or run `acs-jax estimate --on-gap split`"
        raise CLIError(f"{where}: {gaps.size} time-stamp gap(s) longer than --max-gap {lim:g} s: {shown}{more} "
                       f"(rows count data samples from 1; {hint}, or raise --max-gap)")
    note(f"warning: {where}: {gaps.size} time-stamp gap(s) longer than {lim:g} s ({shown}{more}); "
         f"the filter restarts after each ({gaps.size + 1} pieces)")
    return split_at_gaps(rec, lim)


def load_params(path):
    from acs_jax.filter.files import load_filter_params
    try:
        return load_filter_params(path)
    except (ValueError, KeyError, TypeError) as e:
        raise CLIError(f"--params {path}: {e.args[0] if e.args else e}") from None


def load_calib(path, force: bool = False):
    """The ``[calibration]`` of a TOML file, or None without ``--calib``; its matrices are checked
    (:func:`acs_jax.calibration.io.check_matrices`; ``force``: ``--force-calib``)."""
    if path is None:
        return None
    try:
        from acs_jax.calibration.io import read_calibration
    except ModuleNotFoundError as e:
        if e.name == "acs_jax.calibration.io":
            raise CLIError(f"--calib {path}: calibration files are not supported in this build "
                           "(acs_jax.calibration.io is missing)") from None
        raise
    try:
        calib, check = read_calibration(path, force=force)
    except (ValueError, KeyError, TypeError) as e:
        raise CLIError(f"--calib {path}: {e.args[0] if e.args else e}") from None
    for n in check["notes"]:
        note(f"note: --calib {path}: {n}")
    return calib


def note(msg: str) -> None:
    print(msg, file=sys.stderr)


# ----------------------------------------------------------------------------- outputs (D1)
def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` are one file: the same resolved path, or (both existing)
    the same ``st_dev``/``st_ino`` (a hard link, a bind mount, a symlink)."""
    pa, pb = Path(a), Path(b)
    try:
        if pa.resolve() == pb.resolve():
            return True
    except (OSError, RuntimeError):
        pass
    try:
        sa, sb = os.stat(pa), os.stat(pb)
    except (OSError, ValueError):
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def input_files(args) -> list[tuple[str, str]]:
    """``(label, path)`` of every file a command reads, from the usual argument names:
    ``input``/``inputs`` (directories expanded to their files), ``--params``, ``--calib``,
    ``--format`` (when it is a mapping file), ``--config`` (tune), ``--base`` (calibrate),
    ``dir`` (firmware-run's exported C)."""
    out: list[tuple[str, str]] = []
    items = []
    if getattr(args, "input", None) is not None:
        items.append(args.input)
    items += list(getattr(args, "inputs", None) or [])
    for it in items:
        p = Path(it)
        if p.is_dir():
            out += [("INPUT", str(f)) for f in sorted(p.iterdir()) if f.is_file()]
        out.append(("INPUT", str(p)))
    for opt in ("params", "calib", "format", "config", "base"):
        v = getattr(args, opt, None)
        if v is not None and (opt != "format" or Path(str(v)).is_file()):
            out.append((f"--{opt}", str(v)))
    d = getattr(args, "dir", None)
    if d is not None and Path(d).is_dir():
        out += [("DIR", str(f)) for f in sorted(Path(d).iterdir()) if f.is_file()]
    return out


def refuse_output_over_input(out, inputs: Iterable[tuple[str, str]], option: str = "--out") -> None:
    """Raise :class:`CLIError` if the output ``out`` is (or is a hard link of) one of ``inputs``
    (``(label, path)`` pairs, see :func:`input_files`): writing it would destroy the input."""
    if out is None:
        return
    for label, p in inputs:
        if same_file(out, p):
            what = "the input" if label == "INPUT" else f"the {label} file"
            link = "" if Path(out).resolve() == Path(p).resolve() else " (the same file through a hard link)"
            raise CLIError(f"{option} {out}: is {what} {p}{link}; refusing to overwrite an input, choose another output")
