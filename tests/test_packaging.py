"""Packaging: a wheel carries everything the code reads at run time, and the installed
package finds it there (not in a checkout).

The wheel is built (``pip wheel --no-build-isolation``, no network) from a copy of the
files git tracks or would track (not ignored), so build outputs and caches cannot hide a
missing glob; the expected contents are git's own listing of ``acs_jax/``, ``configs/``
and ``firmware_export/``. The
installed layout is then imported from the unpacked wheel in a subprocess whose working
directory is not the checkout.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from conftest import REPO

# checkout folder -> where the wheel puts it (setup.py's DATA_DIRS)
DATA_DIRS = {"configs": "acs_jax/_configs", "firmware_export": "acs_jax/_firmware"}
BUILD_FILES = ("pyproject.toml", "setup.py", "README.md")


def _tracked() -> list[str]:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs a git checkout (the expected file list is git's)")
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard", "--", "acs_jax", *DATA_DIRS, *BUILD_FILES], cwd=REPO,
                         capture_output=True, check=True).stdout.decode()
    # still present (a change in the working tree may have deleted a tracked file)
    return [f for f in out.split("\0") if f and (REPO / f).is_file()]


def _wheel_name(rel: str) -> str | None:
    """Where a tracked file lands in the wheel (None: build-only files)."""
    top, _, rest = rel.partition("/")
    if top in DATA_DIRS:
        return f"{DATA_DIRS[top]}/{rest}"
    return rel if top == "acs_jax" and rel.endswith(".py") else None


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> tuple[Path, list[str]]:
    tmp = tmp_path_factory.mktemp("pkg")
    src = tmp / "src"
    files = _tracked()
    for f in files:
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / f, src / f)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation",
                        "--no-index", "-q", "-w", str(tmp / "dist")], capture_output=True, text=True, cwd=tmp)
    assert r.returncode == 0, f"pip wheel failed (the test extras provide 'wheel'):\n{r.stdout}\n{r.stderr}"
    (whl,) = (tmp / "dist").glob("acs_jax-*.whl")
    return whl, files


def test_wheel_holds_code_configs_and_c_sources(wheel):
    whl, files = wheel
    names = set(zipfile.ZipFile(whl).namelist())
    expected = {w for f in files if (w := _wheel_name(f)) is not None}
    assert any(n.startswith("acs_jax/_configs/sensors/") for n in expected)  # the listing is not empty
    assert {"acs_jax/_configs/default.toml", "acs_jax/_firmware/acs_filter.c",
            "acs_jax/_firmware/host/acs_binding.c"} <= expected
    missing = sorted(expected - names)
    assert not missing, f"tracked files missing from the wheel (add a glob to pyproject.toml package-data): {missing}"
    # nothing from a local build or cache slipped in
    assert not [n for n in names if "__pycache__" in n or "/build/" in n or n.endswith((".so", ".o", ".pyc"))]
    dist_info = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "acs-jax = acs_jax.cli.main:main" in zipfile.ZipFile(whl).read(dist_info).decode()


def test_installed_package_reads_its_own_copies(wheel, tmp_path):
    """Unpacked wheel first on sys.path, cwd outside the checkout: the config and firmware
    folders resolve inside the install, presets load, and export copies the C unchanged."""
    whl, _ = wheel
    site = tmp_path / "site"
    zipfile.ZipFile(whl).extractall(site)
    code = f"""
import json, sys
import acs_jax
from acs_jax.config import CONFIG_DIR, read_toml
from acs_jax.filter.files import load_filter_params
from acs_jax.export.firmware import C_SOURCES, FIRMWARE_SRC, export_firmware
from acs_jax.io.registry import preset_paths
from acs_jax.sim.sensor_spec import list_sensor_presets, load_sensor_preset
tables = sorted(read_toml(CONFIG_DIR / "default.toml"))
written = export_firmware(load_filter_params(), {str(tmp_path / "fw")!r})
print(json.dumps({{"pkg": acs_jax.__file__, "config": str(CONFIG_DIR), "fw": str(FIRMWARE_SRC),
                  "tables": tables, "sensors": list_sensor_presets(), "unit": load_sensor_preset("nesl_ars").name,
                  "formats": sorted(preset_paths()), "written": [p.name for p in written],
                  "sources": list(C_SOURCES)}}))
"""
    env = {**os.environ, "PYTHONPATH": str(site), "JAX_PLATFORMS": "cpu"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    inst = site / "acs_jax"
    assert Path(got["pkg"]).parent == inst  # the unpacked wheel, not the checkout
    assert Path(got["config"]) == inst / "_configs"
    assert Path(got["fw"]) == inst / "_firmware"
    assert "filter" in got["tables"]
    assert got["sensors"] == sorted(p.stem for p in (REPO / "configs" / "sensors").glob("*.toml"))
    assert got["unit"] == "nesl_ars"
    assert set(p.stem for p in (REPO / "configs" / "formats").glob("*.toml")) <= set(got["formats"])
    assert set(got["sources"]) <= set(got["written"])
    for n in got["sources"]:  # copied from the installed copy, byte for byte the checkout's
        assert (tmp_path / "fw" / n).read_bytes() == (REPO / "firmware_export" / n).read_bytes(), n


def test_checkout_uses_its_own_folders():
    """In the checkout (and ``pip install -e .``) the folders are the repository's."""
    from acs_jax.config import CONFIG_DIR
    from acs_jax.export.firmware import FIRMWARE_SRC

    assert CONFIG_DIR == REPO / "configs"
    assert FIRMWARE_SRC == REPO / "firmware_export"
