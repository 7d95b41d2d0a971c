"""The C update never yields NaN/Inf or a non-unit quaternion from finite inputs:
property tests (hypothesis, through ctypes), named corner cases, 10⁷ updates, and the
libFuzzer harness (firmware_export/fuzz/) for a bounded time."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from acs_jax.export import export_firmware
from acs_jax.export.firmware import FIRMWARE_SRC
from acs_jax.export.host import host_filter
from acs_jax.filter import FilterParams

F32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
ANY32 = st.floats(width=32)  # NaN and +-Inf included
PHYS = st.floats(-2000.0, 2000.0, width=32)
vec = st.lists(F32, min_size=3, max_size=3)
sample = st.tuples(vec, vec, vec, F32, F32)


def _ok(f) -> None:
    q = f.quat.astype(np.float64)
    assert np.all(np.isfinite(q)), q
    assert abs(np.linalg.norm(q) - 1.0) <= 1e-5, q
    assert np.all(np.isfinite(f.rpy))


@pytest.fixture(scope="module")
def filters():
    p = FilterParams.default()
    return {m: host_filter(p, use_mag=m) for m in (True, False)}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(samples=st.lists(sample, min_size=1, max_size=40), use_mag=st.booleans(), aligned=st.booleans())
def test_any_finite_inputs_keep_a_unit_quaternion(filters, samples, use_mag, aligned):
    f = filters[use_mag]
    f.reset([1.0, 0.0, 0.0, 0.0] if aligned else None)
    for g, a, m, temp, dt in samples:
        f.update(g, a, m, temp, dt)
        _ok(f)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(samples=st.lists(st.tuples(*(st.lists(ANY32, min_size=3, max_size=3),) * 3, ANY32, ANY32), min_size=1, max_size=40),
       use_mag=st.booleans(), aligned=st.booleans())
def test_any_inputs_nan_and_inf_included_keep_a_unit_quaternion(filters, samples, use_mag, aligned):
    """The NaN rule (D6): a sample with a non-finite input is held (the attitude does not
    move on it), so no input whatever gives a NaN or a non-unit output."""
    f = filters[use_mag]
    f.reset([1.0, 0.0, 0.0, 0.0] if aligned else None)
    for g, a, m, temp, dt in samples:
        before = f.quat
        f.update(g, a, m, temp, dt)
        _ok(f)
        if not np.all(np.isfinite(np.r_[g, a, m, temp, dt])):
            assert np.array_equal(f.quat.view(np.uint32), before.view(np.uint32))


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(g=st.lists(PHYS, min_size=3, max_size=3), a=st.lists(PHYS, min_size=3, max_size=3),
       m=st.lists(PHYS, min_size=3, max_size=3), dt=st.sampled_from([0.0, 1e-9, 0.0035, 0.01, 1.0, 1e6, 3e38]),
       n=st.integers(1, 300))
def test_held_inputs_at_any_dt(filters, g, a, m, dt, n):
    f = filters[True]
    f.reset()
    rep = lambda v: np.tile(np.asarray(v, np.float32), (n, 1))  # noqa: E731
    q, rpy = f.run(rep(g), rep(a), rep(m), np.full(n, 25.0, np.float32), np.full(n, dt, np.float32))
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(rpy))
    assert np.abs(np.linalg.norm(q.astype(np.float64), axis=1) - 1.0).max() <= 1e-5


@pytest.mark.parametrize("case", ["saturated", "zero_acc", "zero_mag", "dt0", "huge_dt", "float_max"])
def test_corner_cases(filters, case):
    g, a, m, dt = np.full(3, 0.1), np.array([0, 0, 9.81]), np.array([20.0, 0.0, -40.0]), 0.01
    if case == "saturated":
        g, a, m = np.array([34.9, -34.9, 34.9]), np.array([156.9, -156.9, 156.9]), np.full(3, 4912.0)
    elif case == "zero_acc":
        a = np.zeros(3)
    elif case == "zero_mag":
        m = np.zeros(3)
    elif case == "dt0":
        dt = 0.0
    elif case == "huge_dt":
        dt = 1e30
    elif case == "float_max":
        g, a, m, dt = np.full(3, 3.4e38), np.full(3, -3.4e38), np.full(3, 3.4e38), 3.4e38
    for use_mag in (True, False):
        f = filters[use_mag]
        f.reset()
        for _ in range(300):
            f.update(g, a, m, 25.0, dt)
            _ok(f)


def test_ten_million_updates(filters):
    """10⁷ updates (27.8 h at 100 Hz) of a noisy rotating sensor, every output checked in C."""
    f = filters[True]
    f.reset()
    rng = np.random.default_rng(0)
    n = 9973  # a prime period of random samples, cycled
    g = rng.normal(0, 0.3, (n, 3)) + 0.05
    a = np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.5, (n, 3))
    m = np.array([20.0, 0.0, -40.0]) + rng.normal(0, 2.0, (n, 3))
    dt = rng.uniform(0.005, 0.015, n)
    bad, lo, hi = f.long_run(10_000_000, g, a, m, dt)
    assert bad == 0, (bad, lo, hi)
    assert 1 - 1e-5 <= lo <= hi <= 1 + 1e-5


def _fuzz_link_error(tmp_path) -> str | None:
    """None when clang can link a trivial -fsanitize=fuzzer program, else why not (the
    runtime is libclang-rt-*-dev on Debian, left out by --no-install-recommends)."""
    if shutil.which("clang") is None:
        return "clang (libFuzzer) not installed (apt-get install clang libclang-rt-dev)"
    src = tmp_path / "probe.c"
    src.write_text("#include <stddef.h>\n#include <stdint.h>\n"
                   "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);\n"
                   "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { (void)d; (void)n; return 0; }\n")
    r = subprocess.run(["clang", "-fsanitize=fuzzer,address,undefined", str(src), "-o", str(tmp_path / "probe")],
                       capture_output=True, text=True)
    if r.returncode != 0:
        last = (r.stderr.strip().splitlines() or ["?"])[-1]
        return f"clang cannot link -fsanitize=fuzzer (sanitizer runtime missing: apt-get install libclang-rt-dev): {last}"
    return None


def test_libfuzzer_harness_bounded(tmp_path):
    why = _fuzz_link_error(tmp_path)
    if why:
        pytest.skip(why)
    from acs_jax.export.firmware import C_UNITS

    export_firmware(FilterParams.default(), tmp_path / "fw")
    exe = tmp_path / "fuzz_update"
    r = subprocess.run(["clang", "-std=c99", "-O1", "-g", "-fsanitize=fuzzer,address,undefined",
                        "-fno-sanitize-recover=undefined", "-ffp-contract=off", "-I", str(tmp_path / "fw"),
                        str(FIRMWARE_SRC / "fuzz" / "fuzz_update.c"), *(str(tmp_path / "fw" / c) for c in C_UNITS),
                        "-lm", "-o", str(exe)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    (tmp_path / "corpus").mkdir()
    # no RSS limit: the harness and the filter allocate nothing; libFuzzer's own bookkeeping once
    # grew past 4 GB under a loaded machine (an out-of-memory report, not a finding)
    r = subprocess.run([str(exe), "-max_total_time=8", "-seed=1", "-timeout=60", "-rss_limit_mb=0", str(tmp_path / "corpus")],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Done" in r.stderr
