"""Packaging hook (the rest of the metadata is in pyproject.toml).

``configs/`` and ``firmware_export/`` stay at the top level of the repository, but the
code reads them at run time (TOML presets; the C sources that ``export-firmware`` copies
and the host build compiles), so a wheel carries them as data-only packages:
``configs/`` -> ``acs_jax/_configs/``, ``firmware_export/`` -> ``acs_jax/_firmware/``, one
package per folder. Which files go in is ``[tool.setuptools.package-data]`` in
pyproject.toml. ``acs_jax.config.CONFIG_DIR`` and ``acs_jax.export.firmware.FIRMWARE_SRC``
use the installed copy where it exists and the checkout's folder otherwise (a checkout,
``pip install -e .``). pyproject.toml alone cannot map packages onto folders outside
``acs_jax/`` while it still finds the code's packages by itself.
"""

from pathlib import Path

from setuptools import find_packages, setup

DATA_DIRS = {"configs": "acs_jax._configs", "firmware_export": "acs_jax._firmware"}
SKIP = {"build", "__pycache__"}  # local build outputs (firmware_export/build/ is git-ignored)


def data_packages() -> dict[str, str]:
    """``{package: folder}`` for each data folder and each of its subfolders."""
    out = {}
    for top, pkg in DATA_DIRS.items():
        out[pkg] = top
        for d in sorted(p for p in Path(top).rglob("*") if p.is_dir() and not SKIP & set(p.parts)):
            out[".".join((pkg, *d.relative_to(top).parts))] = d.as_posix()
    return out


DATA = data_packages()
setup(packages=find_packages(include=["acs_jax", "acs_jax.*"]) + list(DATA), package_dir=DATA)
