"""ARM builds (ARM7TDMI ARM/Thumb, Cortex-M3, Cortex-M4F), sizes, and QEMU runs that are
bit-equal to the host build. Skips with a reason when the cross toolchain or QEMU is absent."""

from __future__ import annotations

import numpy as np
import pytest

from acs_jax.export import export_firmware
from acs_jax.export import targets as T
from acs_jax.export.host import host_filter
from acs_jax.filter import FilterParams
from tests.firmware_helpers import load_vector

pytestmark = pytest.mark.skipif(not T.have_toolchain(), reason="arm-none-eabi-gcc not installed (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi)")
needs_qemu = pytest.mark.skipif(not T.have_qemu(), reason="qemu-system-arm not installed (apt-get install qemu-system-arm)")

N = 400  # samples run in QEMU (covers alignment and filtering)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("targets")
    p = FilterParams.default()
    export_firmware(p, d / "fw")
    v = load_vector("broad_29_stationary_magnet")
    arrays = [v[k][:N] for k in ("gyr", "acc", "mag", "temp", "dt")]
    T.write_vector_header(d / "vector_data.h", *arrays, use_mag=True)
    f = host_filter(p)
    q_host, _ = f.run(*arrays)
    return d, q_host


@pytest.mark.parametrize("target", list(T.TARGETS))
def test_cross_build_and_sizes(work, target):
    d, _ = work
    obj = T.object_sizes(d / "fw", target, d / "obj")  # -Werror: warning-free
    img = T.image_sizes(T.build_elf(d / "fw", target, d / "build", main="size_main.c"))
    assert obj["data"] == 0 and obj["bss"] == 0  # no hidden state: everything is in acs_state
    if target == "cortex-m3":
        stack = max(obj["stack_by_function"].values())
        assert img["text"] + img["data"] <= 16 * 1024, img
        assert img["data"] + img["bss"] + stack <= 2 * 1024, (img, stack)


@needs_qemu
@pytest.mark.parametrize("target", list(T.TARGETS))
def test_qemu_run_is_bit_equal_to_host(work, target):
    d, q_host = work
    elf = T.build_elf(d / "fw", target, d / "build", vector_dir=d)
    q = T.parse_quat_lines(T.run_qemu(elf, target))
    assert q.shape == q_host.shape
    assert np.array_equal(q.view(np.uint32), q_host.view(np.uint32)), f"{target}: {np.sum(np.any(q != q_host, 1))} samples differ"


@needs_qemu
def test_instruction_count_is_deterministic_and_in_budget(work, tmp_path):
    d, q_host = work
    v = load_vector("broad_29_stationary_magnet")
    from acs_jax.export.firmware import resolve_config

    ce = resolve_config(FilterParams.default()).correct_every  # the exported default schedule
    n = 1 + 2 * ce  # one warm-up update, then two whole correction intervals
    arrays = [v[k][200:200 + n] for k in ("gyr", "acc", "mag", "temp", "dt")]
    T.write_vector_header(tmp_path / "vector_data.h", *arrays, use_mag=True, q0=q_host[199])
    elf = T.build_elf(d / "fw", "cortex-m4f", tmp_path, vector_dir=tmp_path, count=True)
    a = T.count_instructions(elf, "cortex-m4f", tmp_path)
    b = T.count_instructions(elf, "cortex-m4f", tmp_path)
    assert a == b and len(a) == n
    c = np.asarray(a[1:])
    # two kinds of update: propagation only, and every ce-th one with the corrections
    # (M4F, hardware float, -flto; 2026-12-17: 235 and 821, mean over an interval 282; with the
    # heading gates 243 and 984, mean 304; with the magnetometer's interval mean, S_m and S_phi
    # summed at every sample, 276 and 1099, mean 344 at ce = 12)
    assert np.sum(c > 400) == 2  # the two correction updates
    assert 150 < np.median(c) < 290 and 500 < c.max() < 1200
    # x-io Fusion's FusionAhrsUpdate: 304 without LTO, 263 with -flto as here (benchmarks/firmware.py)
    assert c.mean() < 360
