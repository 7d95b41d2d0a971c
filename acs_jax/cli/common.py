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
                   help="filter parameters: a TOML file with a [filter] table (default: configs/default.toml values)")
    p.add_argument("--calib", metavar="FILE", default=None,
                   help="sensor calibration: a TOML file with a [calibration] table, applied before the filter")
    p.add_argument("--no-mag", action="store_true",
                   help="ignore the magnetometer (6-axis mode: roll and pitch absolute, yaw from the gyro only)")
    p.add_argument("--imu-topic", metavar="T", default=None, help="MCAP only: topic of the IMU messages (default: auto)")
    p.add_argument("--mag-topic", metavar="T", default=None, help="MCAP only: topic of the magnetometer messages (default: auto)")


def load_params(path):
    from acs_jax.config import load_filter_params

    try:
        return load_filter_params(path)
    except (ValueError, KeyError, TypeError) as e:
        raise CLIError(f"--params {path}: {e.args[0] if e.args else e}") from None


def load_calib(path):
    """The ``[calibration]`` of a TOML file, or None without ``--calib``."""
    if path is None:
        return None
    try:
        from acs_jax.calibration.io import load_calibration
    except ModuleNotFoundError as e:
        if e.name == "acs_jax.calibration.io":
            raise CLIError(f"--calib {path}: calibration files are not supported in this build "
                           "(acs_jax.calibration.io is missing)") from None
        raise
    try:
        return load_calibration(path)
    except (ValueError, KeyError, TypeError) as e:
        raise CLIError(f"--calib {path}: {e.args[0] if e.args else e}") from None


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
    ``--format`` (when it is a mapping file), ``dir`` (firmware-run's exported C)."""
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
    for opt in ("params", "calib", "format"):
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
