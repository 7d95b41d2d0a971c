"""Export the frozen filter as C99 firmware: ``acs_params.h`` + the hand-written sources.

``export_firmware(params, out_dir, calib=...)`` writes into ``out_dir``:

* ``acs_params.h`` — generated (:mod:`acs_jax.export.header`), every constant an exact
  float32 hex literal computed by JAX (:mod:`acs_jax.export.constants`);
* the hand-written C (:data:`C_SOURCES`: ``acs_filter``, ``acs_inputs``, ``acs_propagate``,
  ``acs_correct``, ``acs_align``, ``acs_math`` .h/.c, ``acs_state.h``, ``acs_settings.h``) —
  copied from ``firmware_export/`` unchanged.

The structural settings (:class:`acs_jax.filter.config.FilterConfig`: ``correct_every``,
``use_mag``) are run-time settings of the C (``acs_settings`` at ``acs_init``); the header
carries the exported config as their defaults (``ACS_DEFAULT_CORRECT_EVERY``,
``ACS_DEFAULT_USE_MAG``). See :func:`resolve_config` for where ``correct_every`` comes from.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from acs_jax.calibration.model import Calibration, Correction
from acs_jax.config import REPO_ROOT
from acs_jax.export.constants import calibration_constants, filter_constants
from acs_jax.export.header import header_from_constants
from acs_jax.export.sources import C_SOURCES, C_UNITS, FIRMWARE_SRC, write_firmware_dir
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.params import FilterParams

__all__ = ["FIRMWARE_SRC", "C_SOURCES", "C_UNITS", "export_firmware", "sha256_file", "render_params_header",
           "resolve_config"]


def resolve_config(params, config: FilterConfig | None = None) -> FilterConfig:
    """The structural settings to export: ``config`` if given; else a ``correct_every``
    still held by ``params`` (older parameter sets), rounded as the JAX step rounded it
    (``max(round(N), 1)``, half to even); else :class:`FilterConfig`'s defaults."""
    if config is not None:
        return config
    try:
        ce = getattr(params, "correct_every", None)
    except (AttributeError, KeyError):
        ce = None
    if ce is None:
        return FilterConfig()
    ce = getattr(ce, "value", ce)  # a stored Param
    n = int(max(np.round(np.float32(np.asarray(ce, np.float32))), 1.0))
    return FilterConfig(correct_every=n)


def sha256_file(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def render_params_header(params: FilterParams, calib: Calibration | Correction | None = None,
                         source: str = "(defaults)", sha256: str = "-", notes: list[str] | None = None,
                         rate_hz: float = 100.0, config: FilterConfig | None = None) -> str:
    """Text of ``acs_params.h`` for these parameters (and calibration, None = identity);
    ``config``: the settings' defaults (None: :func:`resolve_config`)."""
    cfg = resolve_config(params, config)
    return header_from_constants(filter_constants(params), calibration_constants(calib), source, sha256, notes,
                                 rate_hz, cfg)


def export_firmware(params: FilterParams, out_dir: str | Path, calib: Calibration | Correction | None = None,
                    source: str | Path | None = None, notes: list[str] | None = None,
                    rate_hz: float = 100.0, extra_sources: list[str | Path] = (),
                    config: FilterConfig | None = None) -> list[Path]:
    """Write the header and copy the C sources into ``out_dir``; returns the written paths.

    ``source`` is the parameter file (its SHA-256 goes into the header); ``extra_sources``
    (e.g. a separate calibration file) are hashed along with it; ``config`` gives the
    defaults of the C's settings (None: :func:`resolve_config`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if source is not None:
        files = [Path(source), *map(Path, extra_sources)]
        sha = hashlib.sha256(b"".join(Path(f).read_bytes() for f in files)).hexdigest()
        src = ", ".join(str(f) for f in files)
    else:
        sha, src = "-", "(in-memory parameters)"
    return write_firmware_dir(out, render_params_header(params, calib, src, sha, notes, rate_hz, config))
