"""Shared test helpers: where the real recordings live, and skipping when they don't."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FIXTURES = Path(__file__).resolve().parent / "fixtures"


def data_root() -> Path:
    """``$ACS_JAX_DATA`` or ``../shared/data`` relative to the repository root."""
    env = os.environ.get("ACS_JAX_DATA")
    return Path(env) if env else (REPO / ".." / "shared" / "data").resolve()


def needs_data(*rel: str):
    """Skip the test (with a reason) unless every ``rel`` path exists under the data root."""
    root = data_root()
    missing = [r for r in rel if not (root / r).exists()]
    return pytest.mark.skipif(bool(missing), reason=f"real data not found: {', '.join(str(root / m) for m in missing)} (set ACS_JAX_DATA)")


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return data_root()


@pytest.fixture(autouse=True)
def _restore_jax_x64():
    """Every test starts and ends with the process's float64 setting as it found it: a
    command run in-process (``calibrate --dtype float64``) turns x64 on globally, which would
    otherwise leak into later tests (MJX then mixes float64 and float32)."""
    import jax

    before = bool(jax.config.jax_enable_x64)
    yield
    if bool(jax.config.jax_enable_x64) != before:
        jax.config.update("jax_enable_x64", before)
