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

:func:`load_filter` / :func:`save_filter_params` handle the ``[filter]`` and ``[config]`` tables;
other modules add their own tables through :func:`dump_toml`.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from acs_jax.atomic import atomic_write

__all__ = ["read_toml", "dump_toml", "write_toml", "load_filter", "load_filter_params", "load_filter_config",
           "save_filter_params", "REPO_ROOT", "CONFIG_DIR", "PARAM_FILE_TABLES"]

REPO_ROOT = Path(__file__).resolve().parent.parent
CONFIG_DIR = Path(__file__).resolve().parent / "_configs" if (Path(__file__).resolve().parent / "_configs").is_dir() else REPO_ROOT / "configs"  # a wheel's copy (setup.py), else the checkout's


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


# tables a parameter file may hold beside [filter] and [config] (read by other modules)
PARAM_FILE_TABLES = ("meta", "filter", "config", "calibration", "tuning")


def _param_tables(path) -> dict:
    """The tables of a parameter file, checked: a ``[filter]`` table must be there, and no
    unknown table or top-level key (a misspelt table would otherwise be silently ignored)."""
    d = read_toml(path)
    loose = [k for k, v in d.items() if not isinstance(v, dict)]
    if loose:
        raise ValueError(f"{path}: key(s) {', '.join(loose)} outside any table; put them under [filter]")
    unknown = [k for k in d if k not in PARAM_FILE_TABLES]
    if unknown:
        raise ValueError(f"{path}: unknown table(s) [{'], ['.join(unknown)}]; a parameter file has "
                         f"{', '.join('[' + t + ']' for t in PARAM_FILE_TABLES)}")
    if "filter" not in d:
        raise ValueError(f"{path}: no [filter] table (the filter parameters go under [filter])")
    f = d["filter"]
    if "correct_every" in f:
        raise ValueError(f"{path}: [filter] correct_every is a structural setting now: move it to the [config] table")
    return d


def load_filter(path: str | Path | None = None, dtype=None):
    """``(FilterParams, FilterConfig)`` from a parameter file's ``[filter]`` and ``[config]``
    tables (defaults if ``path`` is None; a missing ``[config]`` gives the default config).
    Fields missing from ``[filter]`` take their defaults; unknown tables and keys are errors."""
    import jax.numpy as jnp

    from acs_jax.filter.config import FilterConfig
    from acs_jax.filter.params import FilterParams

    if path is None:
        cfg = FilterConfig()
        return FilterParams.default(jnp.float32 if dtype is None else dtype), cfg
    d = _param_tables(path)
    cfg = FilterConfig.from_toml_table(d.get("config", {}), source=str(path))
    dtype = cfg.jnp_dtype if dtype is None else dtype
    return FilterParams.from_toml_table(d["filter"], dtype=dtype, source=str(path)), cfg


def load_filter_params(path: str | Path | None = None, dtype=None):
    """:class:`FilterParams` of :func:`load_filter`."""
    return load_filter(path, dtype)[0]


def load_filter_config(path: str | Path | None = None):
    """:class:`FilterConfig` of :func:`load_filter`."""
    from acs_jax.filter.config import FilterConfig

    if path is None:
        return FilterConfig()
    return FilterConfig.from_toml_table(_param_tables(path).get("config", {}), source=str(path))


def save_filter_params(path: str | Path, params, extra_tables: dict | None = None, header: str = "",
                       config=None) -> None:
    """Write ``params`` (``[filter]``), ``config`` (``[config]``, default if None) and optional
    further tables as TOML with unit/doc comments."""
    from acs_jax.filter.config import CONFIG_DOCS, FilterConfig
    from acs_jax.filter.params import FilterParams

    config = FilterConfig() if config is None else config
    tables = {"filter": params.values(), "config": config.to_toml_table()}
    comments = {"filter": {s.name: f"[{s.unit}] {s.doc}" for s in FilterParams.SPECS},
                "config": {k: f"[{u}] {d}" for k, (u, d) in CONFIG_DOCS.items()}}
    if extra_tables:
        tables.update(extra_tables)
    write_toml(path, tables, comments, header)
