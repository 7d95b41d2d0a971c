"""Shared test helpers: where the real recordings live, and skipping when they don't."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# The tests never share the user's cache folder (C libraries, JAX's persistent compilation
# cache): every test session gets its own, so two runs at once (or stale entries of older
# code) cannot meet in it. A test that needs another folder sets ACS_JAX_CACHE itself.
if "ACS_JAX_TEST_KEEP_CACHE" not in os.environ:
    import tempfile

    os.environ["ACS_JAX_CACHE"] = tempfile.mkdtemp(prefix="acs_jax_test_cache_")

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


@pytest.fixture(autouse=True)
def _no_persistent_jax_cache_across_tests():
    """A command run in-process on the jax backend turns JAX's persistent compilation cache on
    for the whole process (``acs_jax.api.enable_jax_cache``: every later compile is written to
    disk). Each test ends with it off again, so what later tests compile does not depend on
    which command ran before them. (The full-suite crashes once blamed on this cache were
    XLA faults in a large process: :func:`free_compiled_code`.)"""
    yield
    import jax
    from jax._src import compilation_cache

    import acs_jax.api as api

    if getattr(api, "_jax_cache_on", False) or jax.config.jax_compilation_cache_dir is not None:
        jax.config.update("jax_compilation_cache_dir", None)
        compilation_cache.reset_cache()
        api._jax_cache_on = False


def _rss_bytes() -> int:
    """This process's resident set size (Linux ``/proc``; 0 where unknown)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


RSS_CLEAR_BYTES = 2.5e9


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_code_when_large():
    """A test module ends by dropping JAX's compiled executables and traces
    (``jax.clear_caches``) once the process holds more than 2.5 GB. A full-suite run
    otherwise keeps every executable of the ~550 tests in one process (7 GB resident by the
    last modules), and it died reproducibly, locally and in CI, always in the same test:
    a segmentation fault or abort inside XLA's CPU compile (``backend_compile_and_load``)
    when ``tests/test_tune_grad.py`` compiled its float64 gradient late in the run. The
    same tests pass in a shorter process. The threshold keeps most modules' compiled
    filters for the next module (clearing after every module recompiles them each time;
    how much slower that is was not measured)."""
    yield
    if _rss_bytes() > RSS_CLEAR_BYTES:
        free_compiled_code()


def free_compiled_code() -> None:
    """Drop JAX's compiled executables and traces (``jax.clear_caches``) and collect them."""
    import gc

    import jax

    jax.clear_caches()
    gc.collect()
