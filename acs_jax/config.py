"""TOML configuration files: read with the standard library, written by a small writer.

A parameter file has one table per parameter set, e.g.::

    [meta]
    description = "..."
    [filter]
    acc_noise = 0.05      # rad*sqrt(s) — accelerometer tilt measurement noise density ...
    [config]              # structural settings (acs_jax.filter.config.FilterConfig)
    correct_every = 12
    [calibration]         # optional; see acs_jax.calibration.io
    ...

The filter's tables (``[filter]``, ``[config]``) are read and written by
:mod:`acs_jax.filter.files`; other modules add their own tables through :func:`dump_toml`.
This module imports nothing of acs_jax but :mod:`acs_jax.atomic` (it sits at the bottom).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from acs_jax.atomic import atomic_write

__all__ = ["read_toml", "dump_toml", "write_toml", "REPO_ROOT", "CONFIG_DIR", "DEFAULT_FILES", "default_params_file"]

REPO_ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = Path(__file__).resolve().parent / "_configs" if (Path(__file__).resolve().parent / "_configs").is_dir() else REPO_ROOT / "configs"  # a wheel's copy (setup.py), else the checkout's

# the shipped default parameter files, by mode (use_mag): what a run without --params uses
DEFAULT_FILES = {True: "default.toml", False: "default_6d.toml"}


def default_params_file(use_mag: bool = True) -> Path:
    """The shipped default parameter file of a mode: ``configs/default.toml`` (9-axis, the
    values of ``FilterParams.default()``) or ``configs/default_6d.toml`` (6-axis: the same
    values with the Butterworth damping of the earth-frame low-pass, a wider start-up bias
    prior and ``use_mag = false``; its header says why)."""
    return CONFIG_DIR / DEFAULT_FILES[bool(use_mag)]


def read_toml(path: str | Path) -> dict:
    """Parse a TOML file; errors name the file and the problem in one line."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: invalid TOML ({e})") from None


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, np.ndarray):
        return _fmt(v.tolist())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dump_toml(tables: dict[str, dict], comments: dict[str, dict[str, str]] | None = None, header: str = "") -> str:
    """TOML text of ``{table: {key: value}}`` (values: numbers, strings, bools, nested lists).

    ``comments[table][key]`` is written after the value; ``header`` as leading comment lines.
    A nested dict value becomes a sub-table ``[table.key]``.
    """
    comments = comments or {}
    out = [f"# {line}" if line else "#" for line in header.splitlines()]
    if out:
        out.append("")

    def emit(name: str, table: dict):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in table.items() if isinstance(v, dict)}
        out.append(f"[{name}]")
        for k, v in scalars.items():
            c = comments.get(name, {}).get(k)
            line = f"{k} = {_fmt(v)}"
            out.append(f"{line:40s} # {c}" if c else line)
        out.append("")
        for k, v in subs.items():
            emit(f"{name}.{k}", v)

    for name, table in tables.items():
        emit(name, table)
    return "\n".join(out)


def write_toml(path: str | Path, tables: dict[str, dict], comments=None, header: str = "") -> None:
    """Write TOML atomically (no partial file on error)."""
    text = dump_toml(tables, comments, header)
    tomllib.loads(text)  # never write what we cannot read back
    with atomic_write(path) as f:
        f.write(text)
