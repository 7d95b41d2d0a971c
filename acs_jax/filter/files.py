"""Parameter files: the filter's ``[filter]`` (:class:`FilterParams`) and ``[config]``
(:class:`FilterConfig`) tables of a TOML file, read and written with :mod:`acs_jax.config`.

A parameter file may also hold ``[meta]``, ``[calibration]`` (:mod:`acs_jax.calibration.io`)
and ``[tuning]`` (what made it); any other table, or a key outside a table, is an error
naming the file (a misspelt ``[fliter]`` would otherwise be ignored in silence).
"""

from __future__ import annotations

from pathlib import Path

from acs_jax.config import DEFAULT_FILES, default_params_file, read_toml, write_toml

__all__ = ["load_filter", "load_filter_params", "load_filter_config", "save_filter_params", "PARAM_FILE_TABLES",
           "DEFAULT_FILES", "default_params_file"]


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


def _mode_default(path, use_mag: bool):
    """``path``, or without one the 6-axis defaults' file when ``use_mag`` is False (None stays
    None for 9 axes: :meth:`FilterParams.default`, which ``configs/default.toml`` equals)."""
    return default_params_file(False) if path is None and not use_mag else path


def load_filter(path: str | Path | None = None, dtype=None, *, use_mag: bool = True):
    """``(FilterParams, FilterConfig)`` from a parameter file's ``[filter]`` and ``[config]``
    tables (a missing ``[config]`` gives the default config). Fields missing from ``[filter]``
    take their defaults; unknown tables and keys are errors.

    ``path`` None: the shipped defaults of the mode (:func:`default_params_file`): 9-axis
    :meth:`FilterParams.default` with the schedule set in Hz, or with ``use_mag=False`` the
    6-axis set of ``configs/default_6d.toml``. ``use_mag`` has no effect on a given file."""
    import jax.numpy as jnp

    from acs_jax.filter.config import FilterConfig
    from acs_jax.filter.params import FilterParams

    path = _mode_default(path, use_mag)
    if path is None:  # the shipped defaults (configs/default.toml): the schedule set in Hz
        return FilterParams.default(jnp.float32 if dtype is None else dtype), FilterConfig.shipped()
    d = _param_tables(path)
    # a file without [config] runs the shipped structure (the schedule set in Hz)
    cfg = FilterConfig.from_toml_table(d["config"], source=str(path)) if "config" in d else FilterConfig.shipped()
    dtype = cfg.jnp_dtype if dtype is None else dtype
    return FilterParams.from_toml_table(d["filter"], dtype=dtype, source=str(path)), cfg


def load_filter_params(path: str | Path | None = None, dtype=None, *, use_mag: bool = True):
    """:class:`FilterParams` of :func:`load_filter`."""
    return load_filter(path, dtype, use_mag=use_mag)[0]


def load_filter_config(path: str | Path | None = None, *, use_mag: bool = True):
    """:class:`FilterConfig` of :func:`load_filter`."""
    from acs_jax.filter.config import FilterConfig

    path = _mode_default(path, use_mag)
    if path is None:
        return FilterConfig.shipped()
    d = _param_tables(path)
    return FilterConfig.from_toml_table(d["config"], source=str(path)) if "config" in d else FilterConfig.shipped()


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
