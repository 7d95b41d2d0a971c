"""Cross-compiling the exported filter for microcontrollers and running it in QEMU.

Targets (``arm-none-eabi-gcc``, soft float unless noted):

================ ====================================================== ===============
name             flags                                                  QEMU board
================ ====================================================== ===============
arm7tdmi-arm     ``-mcpu=arm7tdmi -marm``                               versatilepb (ARM926 runs ARMv4T code)
arm7tdmi-thumb   ``-mcpu=arm7tdmi -mthumb``                             versatilepb
cortex-m3        ``-mcpu=cortex-m3 -mthumb``                            mps2-an385
cortex-m4f       ``-mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard`` mps2-an386
================ ====================================================== ===============

All builds use ``-ffp-contract=off`` (no fused multiply-add on the M4F), so every target
computes the same float32 roundings as the host build; linked images are built with
``-flto`` (see :func:`build_elf`).

**Instruction counting** (:func:`count_instructions`): QEMU runs the ``-DACS_COUNT``
build with ``-singlestep -d exec,nochain``, so every executed instruction is its own
translation block and is logged once as ``Trace …: <host ptr> [<tb>/<pc>/…]``. The
program brackets each ``acs_update`` call with two empty, non-inlined marker functions;
the count of one update is the number of logged instructions from the first instruction
of ``acs_marker_begin`` to the first of ``acs_marker_end``, minus the marker's own
return and the call into ``acs_update`` … exactly: lines strictly after the begin
marker's last instruction up to (excluding) the end marker's first, i.e. everything the
call to ``acs_update`` executes, including argument set-up, soft-float library calls
and ``sqrtf``. The count is deterministic (QEMU is an instruction-set simulator; no
caches, no timing), so it is repeatable to the instruction.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from acs_jax.export.sources import C_UNITS, FIRMWARE_SRC

__all__ = ["TARGETS", "Target", "have_toolchain", "have_qemu", "write_vector_header", "build_elf", "run_qemu",
           "parse_quat_lines", "count_instructions", "count_by_function", "object_sizes", "image_sizes", "TargetError"]

TARGET_SRC = FIRMWARE_SRC / "targets"
CROSS = "arm-none-eabi-gcc"
QEMU = "qemu-system-arm"
COMMON = ("-std=c99", "-Wall", "-Wextra", "-pedantic", "-Wdouble-promotion", "-Werror", "-ffp-contract=off",
          "-fno-math-errno", "-ffunction-sections", "-fdata-sections")


class TargetError(RuntimeError):
    """A cross build or a QEMU run failed (the message holds the tool's output)."""


@dataclass(frozen=True)
class Target:
    name: str
    cpu_flags: tuple[str, ...]
    board: str
    m_profile: bool


TARGETS = {
    t.name: t
    for t in (
        Target("arm7tdmi-arm", ("-mcpu=arm7tdmi", "-marm", "-mfloat-abi=soft"), "versatilepb", False),
        Target("arm7tdmi-thumb", ("-mcpu=arm7tdmi", "-mthumb", "-mthumb-interwork", "-mfloat-abi=soft"), "versatilepb", False),
        Target("cortex-m3", ("-mcpu=cortex-m3", "-mthumb", "-mfloat-abi=soft"), "mps2-an385", True),
        Target("cortex-m4f", ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"), "mps2-an386", True),
    )
}


def have_toolchain() -> bool:
    return shutil.which(CROSS) is not None and shutil.which("arm-none-eabi-size") is not None


def have_qemu() -> bool:
    return shutil.which(QEMU) is not None


def _run(cmd, what: str, timeout: float = 300.0, **kw) -> subprocess.CompletedProcess:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, **kw)
    if r.returncode != 0:
        raise TargetError(f"{what} failed ({r.returncode}): {' '.join(map(str, cmd))}\n{r.stdout[-2000:]}{r.stderr[-4000:]}")
    return r


def write_vector_header(path: str | Path, gyr, acc, mag, temp, dt, use_mag: bool = True, q0=None,
                        correct_every: int | None = None, align: bool = False) -> None:
    """``vector_data.h``: N samples as float32 bit patterns (gyr, acc, mag, temp, dt), the
    settings (``correct_every`` None: the exported default) and, for the counting build,
    whether to start with alignment (``align``) instead of aligned at ``q0``."""
    n = len(dt)
    rows = np.column_stack([np.asarray(gyr, np.float32), np.asarray(acc, np.float32),
                            np.zeros((n, 3), np.float32) if mag is None else np.asarray(mag, np.float32),
                            np.full(n, 25.0, np.float32) if temp is None else np.asarray(temp, np.float32),
                            np.asarray(dt, np.float32)]).astype(np.float32)
    words = rows.reshape(-1).view(np.uint32)
    q0w = np.asarray([1, 0, 0, 0] if q0 is None else q0, np.float32)
    lines = ["/* GENERATED test vector: gyr[3] acc[3] mag[3] temp dt per sample, float32 bits */",
             "#include <stdint.h>", f"#define ACS_VEC_N {n}UL", f"#define ACS_VEC_USE_MAG {int(bool(use_mag))}",
             *([f"#define ACS_VEC_CORRECT_EVERY {int(correct_every)}UL"] if correct_every is not None else []),
             *(["#define ACS_VEC_ALIGN 1"] if align else []),
             "static const float acs_vec_q0[4] = {" + ", ".join(f"{float(v).hex()}f" for v in q0w) + "};",
             "static const uint32_t acs_vec[ACS_VEC_N * 11UL] = {"]
    for i in range(0, words.size, 8):
        lines.append("    " + ", ".join(f"0x{w:08x}u" for w in words[i:i + 8]) + ",")
    lines.append("};")
    Path(path).write_text("\n".join(lines) + "\n")


def _cflags(t: Target, opt: str) -> list[str]:
    return [*COMMON, *t.cpu_flags, opt]


def build_elf(fw_dir: str | Path, target: str, out_dir: str | Path, vector_dir: str | Path | None = None,
              count: bool = False, opt: str = "-O2", main: str = "vector_main.c",
              lto: bool | None = None) -> Path:
    """Link a test program for ``target`` (vector runner or, ``main='size_main.c'``, the size probe).

    ``lto`` (None: on unless ``$ACS_LTO`` is "0"): compile and link with ``-flto``, so that
    the filter's parts (one small .c file per concept) inline into ``acs_update`` as one
    file would (Cortex-M4F: 235 instead of ~330 instructions between corrections); it
    changes no rounding (``-ffp-contract=off`` holds at link time too)."""
    if lto is None:
        lto = os.environ.get("ACS_LTO", "1") != "0"
    t = TARGETS[target]
    fw, out = Path(fw_dir), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    elf = out / f"{Path(main).stem}-{target}{'-count' if count else ''}.elf"
    start = TARGET_SRC / ("startup_cm.c" if t.m_profile else "startup_arm.S")
    ld = TARGET_SRC / ("link_mps2.ld" if t.m_profile else "link_versatile.ld")
    inc = ["-I", fw, "-I", TARGET_SRC] + (["-I", vector_dir] if vector_dir else [])
    cmd = [CROSS, *_cflags(t, opt), *(["-flto"] if lto else []), *(["-DACS_COUNT"] if count else []), *inc, "-nostartfiles",
           "--specs=nano.specs", "-T", ld, "-Wl,--gc-sections", "-o", elf, start, TARGET_SRC / "semihost.c",
           TARGET_SRC / main, *(fw / c for c in C_UNITS), "-lm"]
    _run(cmd, f"{target} build")
    return elf


def qemu_cmd(elf: str | Path, target: str) -> list[str]:
    t = TARGETS[target]
    return [QEMU, "-M", t.board, "-nographic", "-monitor", "none", "-serial", "none",
            "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)]


def run_qemu(elf: str | Path, target: str, timeout: float = 120.0) -> str:
    """Run a program on its QEMU board; returns what it printed through semihosting."""
    r = _run(qemu_cmd(elf, target), f"QEMU {target}", timeout=timeout)
    return r.stderr + r.stdout  # QEMU writes semihosting console output to stderr


def parse_quat_lines(text: str) -> np.ndarray:
    """The vector runner's output (hex float32 bit patterns) as an (N, 4) float32 array."""
    rows = [ln.split() for ln in text.splitlines() if re.fullmatch(r"[0-9a-f]{8}( [0-9a-f]{8}){3}", ln.strip())]
    return np.asarray([[int(w, 16) for w in r] for r in rows], dtype=np.uint32).view(np.float32).reshape(-1, 4)


def _symbol_addrs(elf: Path, names: tuple[str, ...]) -> dict[str, int]:
    r = _run(["arm-none-eabi-nm", elf], "nm")
    out = {}
    for ln in r.stdout.splitlines():
        parts = ln.split()
        if len(parts) == 3 and parts[2] in names:
            out[parts[2]] = int(parts[0], 16) & ~1
    missing = set(names) - set(out)
    if missing:
        raise TargetError(f"{elf}: symbols {', '.join(sorted(missing))} not found")
    return out


def count_instructions(elf: str | Path, target: str, log_dir: str | Path, timeout: float = 300.0,
                       begin: str = "acs_marker_begin", end: str = "acs_marker_end") -> list[int]:
    """Instructions executed by each bracketed call (see the module docstring)."""
    elf = Path(elf)
    addrs = _symbol_addrs(elf, (begin, end))
    log = Path(log_dir) / f"{elf.stem}.exec.log"
    cmd = qemu_cmd(elf, target)
    cmd[1:1] = ["-singlestep", "-d", "exec,nochain", "-D", str(log)]
    _run(cmd, f"QEMU {target} (counting)", timeout=timeout)
    pat = re.compile(r"\[[0-9a-f]+/([0-9a-f]+)/")
    counts, inside, n = [], False, 0
    b, e = addrs[begin], addrs[end]
    after_begin = False
    with open(log) as f:
        for ln in f:
            m = pat.search(ln)
            if not m:
                continue
            pc = int(m.group(1), 16)
            if pc == b:
                inside, n, after_begin = True, 0, True
                continue
            if pc == e and inside:
                counts.append(n)
                inside = False
                continue
            if inside:
                n += 1
    try:
        os.remove(log)
    except OSError:
        pass
    if not counts:
        raise TargetError(f"{elf}: no marker pairs found in the QEMU log")
    return counts


def count_by_function(elf: str | Path, target: str, log_dir: str | Path, timeout: float = 300.0) -> dict[str, float]:
    """Mean instructions per bracketed call, split by the function (symbol) they execute in."""
    import bisect

    elf = Path(elf)
    r = _run(["arm-none-eabi-nm", "-n", elf], "nm")
    syms = [(int(a, 16) & ~1, n) for a, t, n in (ln.split() for ln in r.stdout.splitlines() if len(ln.split()) == 3)
            if t in "tTW"]
    addrs = [a for a, _ in syms]
    marks = _symbol_addrs(elf, ("acs_marker_begin", "acs_marker_end"))
    log = Path(log_dir) / f"{elf.stem}.byfn.log"
    cmd = qemu_cmd(elf, target)
    cmd[1:1] = ["-singlestep", "-d", "exec,nochain", "-D", str(log)]
    _run(cmd, f"QEMU {target} (counting)", timeout=timeout)
    pat = re.compile(r"\[[0-9a-f]+/([0-9a-f]+)/")
    by, inside, calls = {}, False, 0
    with open(log) as f:
        for ln in f:
            m = pat.search(ln)
            if not m:
                continue
            pc = int(m.group(1), 16)
            if pc == marks["acs_marker_begin"]:
                inside = True
                calls += 1
                continue
            if pc == marks["acs_marker_end"]:
                inside = False
                continue
            if inside:
                name = syms[bisect.bisect_right(addrs, pc) - 1][1]
                by[name] = by.get(name, 0) + 1
    os.remove(log)
    return {k: v / max(calls, 1) for k, v in sorted(by.items(), key=lambda kv: -kv[1])}


def _size(paths) -> dict[str, int]:
    r = _run(["arm-none-eabi-size", "-t", *paths], "arm-none-eabi-size")
    last = r.stdout.strip().splitlines()[-1].split()
    return {"text": int(last[0]), "data": int(last[1]), "bss": int(last[2])}


def object_sizes(fw_dir: str | Path, target: str, out_dir: str | Path, opt: str = "-O2") -> dict:
    """``arm-none-eabi-size`` of the filter's objects (every unit of C_UNITS) and stack use."""
    t = TARGETS[target]
    fw, out = Path(fw_dir), Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    objs = []
    for src in C_UNITS:
        o = out / f"{Path(src).stem}-{target}.o"
        _run([CROSS, *_cflags(t, opt), "-fstack-usage", "-I", fw, "-c", "-o", o, fw / src], f"{target} compile")
        objs.append(o)
    sizes = _size(objs)
    su = {}
    for o in objs:
        p = o.with_suffix(".su")
        if p.exists():
            for ln in p.read_text().splitlines():
                fn, nbytes = ln.split("\t")[0].split(":")[-1], int(ln.split("\t")[1])
                su[fn] = nbytes
    sizes["stack_by_function"] = su
    return sizes


def image_sizes(elf: str | Path) -> dict[str, int]:
    """text/data/bss of a linked image (flash = text + data, static RAM = data + bss)."""
    return _size([elf])
