"""Where the hand-written C lives, and which files make the filter (no JAX imported).

:data:`FIRMWARE_SRC` is a wheel's copy (``acs_jax/_firmware``, see setup.py) where it
exists, else the checkout's ``firmware_export/``. :data:`C_UNITS` are the compilation
units, one concept per ``.c``/``.h`` pair (x-io Fusion's layout; ``acs_filter`` composes
them), :data:`C_SOURCES` every file an exported firmware directory holds besides the
generated ``acs_params.h``.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from acs_jax.atomic import atomic_write
from acs_jax.config import REPO_ROOT

__all__ = ["FIRMWARE_SRC", "C_UNITS", "C_SOURCES", "write_firmware_dir"]

_WHEEL = Path(__file__).resolve().parents[1] / "_firmware"
FIRMWARE_SRC = _WHEEL if _WHEEL.is_dir() else REPO_ROOT / "firmware_export"
C_UNITS = ("acs_filter.c", "acs_inputs.c", "acs_propagate.c", "acs_correct.c", "acs_align.c", "acs_math.c")
C_SOURCES = ("acs_settings.h", "acs_state.h", *(n for c in C_UNITS for n in (c[:-2] + ".h", c)))


def write_firmware_dir(out_dir, header_text: str) -> list[Path]:
    """Write ``acs_params.h`` (atomically) and copy :data:`C_SOURCES` into ``out_dir``
    (each file replaced whole); returns the written paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_write(out / "acs_params.h") as f:
        f.write(header_text)
    written = [out / "acs_params.h"]
    for name in C_SOURCES:
        shutil.copyfile(FIRMWARE_SRC / name, out / (name + ".tmp"))
        (out / (name + ".tmp")).replace(out / name)
        written.append(out / name)
    return written
