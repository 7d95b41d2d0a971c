"""Export the frozen filter as C99 firmware: ``acs_params.h`` + the hand-written sources.

``export_firmware(params, out_dir, calib=...)`` writes into ``out_dir``:

* ``acs_params.h`` — generated (:mod:`acs_jax.export.header`), every constant an exact
  float32 hex literal computed by JAX (:mod:`acs_jax.export.constants`);
* ``acs_filter.h/.c``, ``acs_math.h/.c`` — copied from ``firmware_export/`` unchanged.
"""

from __future__ import annotations

import hashlib
import math
import shutil
from pathlib import Path

from acs_jax.atomic import atomic_write
from acs_jax.calibration.model import Calibration, Correction
from acs_jax.config import REPO_ROOT
from acs_jax.export.constants import calibration_constants, filter_constants
from acs_jax.export.header import render_header
from acs_jax.filter.params import FilterParams

__all__ = ["FIRMWARE_SRC", "C_SOURCES", "export_firmware", "sha256_file", "render_params_header"]

FIRMWARE_SRC = Path(__file__).resolve().parents[1] / "_firmware" if (Path(__file__).resolve().parents[1] / "_firmware").is_dir() else REPO_ROOT / "firmware_export"  # a wheel's copy (setup.py), else the checkout's
C_SOURCES = ("acs_filter.h", "acs_filter.c", "acs_math.h", "acs_math.c")


def sha256_file(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def render_params_header(params: FilterParams, calib: Calibration | Correction | None = None,
                         source: str = "(defaults)", sha256: str = "-", notes: list[str] | None = None,
                         rate_hz: float = 100.0) -> str:
    """Text of ``acs_params.h`` for these parameters (and calibration, None = identity)."""
    consts = filter_constants(params)
    on, k, cc = calibration_constants(calib)
    vals = {c.name: float(c.value) for c in consts}
    counts = {
        "ALIGN_SETTLE_N": int(math.ceil(vals["ALIGN_SETTLE_S"] * rate_hz - 1e-6)),
        "ALIGN_AVG_N": int(math.ceil(vals["ALIGN_AVG_S"] * rate_hz - 1e-6)),
    }
    notes = list(notes or [])
    if not on:
        notes.append("no calibration: identity (the correction stage is compiled out)")
    return render_header(consts, on, k, cc, source, sha256, notes, rate_hz, counts)


def export_firmware(params: FilterParams, out_dir: str | Path, calib: Calibration | Correction | None = None,
                    source: str | Path | None = None, notes: list[str] | None = None,
                    rate_hz: float = 100.0, extra_sources: list[str | Path] = ()) -> list[Path]:
    """Write the header and copy the C sources into ``out_dir``; returns the written paths.

    ``source`` is the parameter file (its SHA-256 goes into the header); ``extra_sources``
    (e.g. a separate calibration file) are hashed along with it.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if source is not None:
        files = [Path(source), *map(Path, extra_sources)]
        sha = hashlib.sha256(b"".join(Path(f).read_bytes() for f in files)).hexdigest()
        src = ", ".join(str(f) for f in files)
    else:
        sha, src = "-", "(in-memory parameters)"
    text = render_params_header(params, calib, src, sha, notes, rate_hz)
    written = []
    with atomic_write(out / "acs_params.h") as f:
        f.write(text)
    written.append(out / "acs_params.h")
    for name in C_SOURCES:
        shutil.copyfile(FIRMWARE_SRC / name, out / (name + ".tmp"))
        (out / (name + ".tmp")).replace(out / name)
        written.append(out / name)
    return written
