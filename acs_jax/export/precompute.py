"""Write the precomputed constants table of the shipped parameter files (imports JAX).

``python -m acs_jax.export.precompute`` computes :func:`acs_jax.export.constants.filter_constants`
for :meth:`FilterParams.default` and for every parameter file in ``configs/`` (a file
:func:`acs_jax.filter.files.load_filter` reads; tuning and simulation presets are skipped),
and writes them with the running code's fingerprint to
:data:`acs_jax.export.frozen.PRECOMPUTED`. Run it after changing any of
:data:`acs_jax.export.frozen.CODE_FILES` or a shipped parameter file;
``tests/test_precomputed.py`` fails until then. (Without it nothing is wrong, only slower:
the first C run of a new machine imports JAX to compute the constants.)
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from acs_jax.atomic import atomic_write
from acs_jax.config import CONFIG_DIR
from acs_jax.export.frozen import DEFAULTS_KEY, PRECOMPUTED, code_fingerprint, constants_to_json, file_sha256

__all__ = ["shipped_parameter_files", "build_table", "main"]


def shipped_parameter_files(config_dir: Path = CONFIG_DIR) -> list[Path]:
    """The parameter files among ``config_dir/*.toml`` (those :func:`load_filter` reads)."""
    from acs_jax.filter.files import load_filter

    out = []
    for f in sorted(Path(config_dir).glob("*.toml")):
        try:
            load_filter(f)
        except (ValueError, KeyError, TypeError, OSError):
            continue
        out.append(f)
    return out


def build_table(config_dir: Path = CONFIG_DIR) -> dict:
    """The table :mod:`acs_jax.export.frozen` reads: ``{code_fingerprint, files: {key: entry}}``."""
    from acs_jax.export.constants import filter_constants
    from acs_jax.filter.files import load_filter

    files = {DEFAULTS_KEY: {"file": "(FilterParams.default())", "constants": constants_to_json(
        filter_constants(load_filter(None)[0]))}}
    for f in shipped_parameter_files(config_dir):
        files[file_sha256(f)] = {"file": f.name, "constants": constants_to_json(filter_constants(load_filter(f)[0]))}
    return {"code_fingerprint": code_fingerprint(), "files": files}


def main(argv=None) -> int:
    table = build_table()
    with atomic_write(PRECOMPUTED) as fh:
        json.dump(table, fh, indent=1, sort_keys=True)
        fh.write("\n")
    names = ", ".join(e["file"] for e in table["files"].values())
    print(f"wrote {PRECOMPUTED} ({len(table['files'])} parameter sets: {names})", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
