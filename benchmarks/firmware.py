"""Firmware benchmark: host samples/s and ARM instructions per update, side by side with
x-io Fusion's C AHRS and VQF's C++.

* **Host** (this machine, one core): samples/s of the exported C update (``acs_run`` loop,
  gcc -O2 -ffp-contract=off, default parameters, 9-axis), of Fusion's ``FusionAhrsUpdate``
  (built now from the ``imufusion`` source distribution: ``pip download --no-binary
  imufusion --no-deps imufusion``, its ``Fusion/*.c`` compiled with gcc -O2 into a
  shared library with a small loop), and of VQF's C++ (``vqf.VQF.updateBatch``: the
  package's compiled C++ loop), all over the same BROAD-like recording.
* **ARM** (QEMU, see :mod:`acs_jax.export.targets`): instructions per update on each
  target (``-singlestep -d exec,nochain``, marker functions around each call), and
  ``FusionAhrsUpdate`` compiled with the same flags and counted the same way. With
  ``correct_every`` = N the filter has two kinds of update (propagation only; propagation
  + correction, every N-th): ``acs_update`` is the mean over 4 whole intervals of a
  recorded vector (what sets the CPU load), and both kinds are listed; Fusion's figure is
  its mean over the same number of updates. CPU load at
  100 Hz on the paper's 55 MHz ARM7TDMI = instructions × CPI × 100 / 55e6, given for
  CPI = 1 (the instruction count itself) and CPI = 2 (a typical ARM7TDMI figure for
  load/branch-heavy soft-float code running from flash with one wait state).
* Flash and RAM of the filter (``arm-none-eabi-size``: filter objects, linked size probe).

Run: ``PYTHONPATH=. python benchmarks/firmware.py [--json OUT] [--n 200000]``.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import json
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from acs_jax.export import export_firmware  # noqa: E402
from acs_jax.export import targets as T  # noqa: E402
from acs_jax.export.host import host_filter  # noqa: E402
from acs_jax.filter import FilterParams  # noqa: E402

F = ctypes.POINTER(ctypes.c_float)
FUSION_SETTINGS = dict(gain=0.5, gyroscopeRange=2000.0, accelerationRejection=10.0, magneticRejection=10.0, rejectionTimeout=5.0)

FUSION_LOOP = r"""
#include "Fusion.h"
static FusionAhrs ahrs;
void fusion_run(unsigned long n, const float *g, const float *a, const float *m, float rate, float *q);
void fusion_run(unsigned long n, const float *g, const float *a, const float *m, float rate, float *q)
{
    unsigned long k;
    FusionAhrsSettings s = fusionAhrsDefaultSettings;
    s.sampleRate = rate; s.convention = FusionConventionEnu; s.gain = %(gain)sf;
    s.gyroscopeRange = %(gyroscopeRange)sf; s.accelerationRejection = %(accelerationRejection)sf;
    s.magneticRejection = %(magneticRejection)sf; s.rejectionTimeout = %(rejectionTimeout)sf;
    FusionAhrsInitialise(&ahrs);
    FusionAhrsSetSettings(&ahrs, &s);
    for (k = 0; k < n; ++k) {
        FusionVector gv = {{g[3*k], g[3*k+1], g[3*k+2]}};
        FusionVector av = {{a[3*k], a[3*k+1], a[3*k+2]}};
        FusionVector mv = {{m[3*k], m[3*k+1], m[3*k+2]}};
        FusionQuaternion qq;
        FusionAhrsUpdate(&ahrs, gv, av, mv);
        qq = FusionAhrsGetQuaternion(&ahrs);
        q[4*k] = qq.element.w; q[4*k+1] = qq.element.x; q[4*k+2] = qq.element.y; q[4*k+3] = qq.element.z;
    }
}
"""

FUSION_TARGET_MAIN = r"""
#include <stdint.h>
#include <string.h>
#include "Fusion.h"
#include "vector_data.h"
void acs_marker_begin(void) __attribute__((noinline));
void acs_marker_end(void) __attribute__((noinline));
void acs_marker_begin(void) { __asm__ volatile("" ::: "memory"); }
void acs_marker_end(void) { __asm__ volatile("" ::: "memory"); }
static float word(unsigned long i) { float f; uint32_t u = acs_vec[i]; memcpy(&f, &u, sizeof f); return f; }
int main(void)
{
    static FusionAhrs ahrs;
    unsigned long k;
    FusionAhrsSettings s = fusionAhrsDefaultSettings;
    s.sampleRate = %(rate)sf; s.convention = FusionConventionEnu; s.gain = %(gain)sf;
    s.gyroscopeRange = %(gyroscopeRange)sf; s.accelerationRejection = %(accelerationRejection)sf;
    s.magneticRejection = %(magneticRejection)sf; s.rejectionTimeout = %(rejectionTimeout)sf;
    FusionAhrsInitialise(&ahrs);
    FusionAhrsSetSettings(&ahrs, &s);
    for (k = 0; k < ACS_VEC_N; ++k) {
        const unsigned long b = 11 * k;
        FusionVector gv = {{word(b), word(b + 1), word(b + 2)}};
        FusionVector av = {{word(b + 3), word(b + 4), word(b + 5)}};
        FusionVector mv = {{word(b + 6), word(b + 7), word(b + 8)}};
        acs_marker_begin();
        FusionAhrsUpdate(&ahrs, gv, av, mv);
        acs_marker_end();
    }
    return 0;
}
"""


def fetch_fusion(tmp: Path) -> Path:
    """Download and unpack the imufusion sdist; returns its ``Fusion`` C directory."""
    r = subprocess.run([sys.executable, "-m", "pip", "download", "--no-binary", "imufusion", "--no-deps", "imufusion",
                        "-d", str(tmp)], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"pip download imufusion failed: {r.stderr[-500:]}")
    sdist = sorted(tmp.glob("imufusion-*.tar.gz"))[-1]
    shutil.unpack_archive(sdist, tmp)
    return next(tmp.glob("imufusion-*/Fusion"))


def recording(n: int):
    """A BROAD trial if present (tiled to n samples), else a simulated one."""
    from tests.conftest import data_root

    path = data_root() / "broad" / "02_undisturbed_slow_rotation_B.hdf5"
    if path.exists():
        from acs_jax.filter import to_inputs
        from acs_jax.io.broad import load_broad

        rec = load_broad(path)
        inp = to_inputs(rec)
        arr = {k: np.asarray(getattr(inp, k)) for k in ("gyr", "acc", "mag", "temp", "dt")}
        src = path.name
    else:
        from tests.firmware_helpers import simulate

        arr, src = simulate(20000, fs=285.714), "simulated"
    reps = -(-n // len(arr["dt"]))
    arr = {k: np.ascontiguousarray(np.concatenate([v] * reps)[:n]) for k, v in arr.items()}
    return arr, src


def best_of(fn, repeat=5) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def host_rates(arr, fusion_dir: Path | None, tmp: Path) -> dict:
    n = len(arr["dt"])
    fs = float(1.0 / np.median(arr["dt"]))
    out = {}
    f = host_filter(FilterParams.default())

    def ours():
        f.reset()
        f.run(arr["gyr"], arr["acc"], arr["mag"], arr["temp"], arr["dt"])

    out["acs_jax C (acs_update)"] = n / best_of(ours)
    if fusion_dir is not None:
        src = tmp / "fusion_loop.c"
        src.write_text(FUSION_LOOP % FUSION_SETTINGS)
        lib = tmp / "libfusion.so"
        subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-I", str(fusion_dir), "-o", str(lib),
                        str(src), *glob.glob(str(fusion_dir / "*.c")), "-lm"], check=True, capture_output=True)
        L = ctypes.CDLL(str(lib))
        L.fusion_run.argtypes = [ctypes.c_ulong, F, F, F, ctypes.c_float, F]
        g = np.ascontiguousarray(np.degrees(arr["gyr"]), np.float32)
        a = np.ascontiguousarray(arr["acc"] / 9.80665, np.float32)
        m = np.ascontiguousarray(arr["mag"], np.float32)
        q = np.empty((n, 4), np.float32)
        out["Fusion C (FusionAhrsUpdate)"] = n / best_of(lambda: L.fusion_run(n, *(x.ctypes.data_as(F) for x in (g, a, m)), fs, q.ctypes.data_as(F)))
    try:
        from vqf import VQF

        g64, a64, m64 = (np.ascontiguousarray(arr[k], np.float64) for k in ("gyr", "acc", "mag"))
        dt = float(np.median(arr["dt"]))
        out["VQF C++ (updateBatch)"] = n / best_of(lambda: VQF(dt).updateBatch(g64, a64, m64), repeat=3)
    except ImportError:
        pass
    return out


def arm_counts(arr, fusion_dir: Path | None, tmp: Path) -> dict:
    if not (T.have_toolchain() and T.have_qemu()):
        return {}
    p = FilterParams.default()
    fw = tmp / "fw"
    export_firmware(p, fw)
    f = host_filter(p)
    q, _ = f.run(*(arr[k][:1000] for k in ("gyr", "acc", "mag", "temp", "dt")))
    # whole correction intervals: 1 warm-up update + 4 intervals of correct_every updates each
    ce = int(p.values()["correct_every"])
    k0, m = 1000, 1 + 4 * max(ce, 4)
    sl = {k: arr[k][k0:k0 + m] for k in ("gyr", "acc", "mag", "temp", "dt")}
    vec = tmp / "vec"
    vec.mkdir()
    T.write_vector_header(vec / "vector_data.h", sl["gyr"], sl["acc"], sl["mag"], sl["temp"], sl["dt"], q0=q[-1])
    # a second vector whose dt changes every sample (jittery clock: the per-dt cache misses)
    jit = tmp / "vecjit"
    jit.mkdir()
    dtj = (sl["dt"] * (1.0 + 0.01 * np.arange(m) % 3)).astype(np.float32)
    T.write_vector_header(jit / "vector_data.h", sl["gyr"], sl["acc"], sl["mag"], sl["temp"], dtj, q0=q[-1])
    out = {}
    for tg in T.TARGETS:
        c = T.count_instructions(T.build_elf(fw, tg, tmp / "b", vector_dir=vec, count=True), tg, tmp)
        cj = T.count_instructions(T.build_elf(fw, tg, tmp / "bj", vector_dir=jit, count=True), tg, tmp)
        c, cj = np.asarray(c[1:]), np.asarray(cj[1:])
        # mean over whole intervals (the CPU load); the propagation-only and correction updates apart
        out[tg] = {"acs_update": int(round(c.mean())), "acs_update_dt_changes": int(round(cj.mean())),
                   "acs_update_between_corrections": int(np.median(c)), "acs_update_correction": int(c.max()),
                   "acs_update_dt_changes_correction": int(cj.max()), "correct_every": ce}
    if fusion_dir is not None:
        fvec = tmp / "fvec"
        fvec.mkdir()
        T.write_vector_header(fvec / "vector_data.h", np.degrees(sl["gyr"]), sl["acc"] / 9.80665, sl["mag"], sl["temp"], sl["dt"])
        main = fvec / "fusion_main.c"
        main.write_text(FUSION_TARGET_MAIN % dict(FUSION_SETTINGS, rate=f"{1.0 / float(np.median(arr['dt'])):.6f}"))
        for tg, t in T.TARGETS.items():
            elf = tmp / f"fusion-{tg}.elf"
            start = T.TARGET_SRC / ("startup_cm.c" if t.m_profile else "startup_arm.S")
            ld = T.TARGET_SRC / ("link_mps2.ld" if t.m_profile else "link_versatile.ld")
            cmd = [T.CROSS, "-std=c99", "-O2", "-ffp-contract=off", "-fno-math-errno", "-ffunction-sections", "-fdata-sections",
                   *t.cpu_flags, "-I", str(fusion_dir), "-I", str(fvec), "-I", str(T.TARGET_SRC), "-nostartfiles",
                   "--specs=nano.specs", "-T", str(ld), "-Wl,--gc-sections", "-o", str(elf), str(start),
                   str(T.TARGET_SRC / "semihost.c"), str(main), *glob.glob(str(fusion_dir / "*.c")), "-lm"]
            subprocess.run(cmd, check=True, capture_output=True)
            c = np.asarray(T.count_instructions(elf, tg, tmp)[1:])
            out[tg]["FusionAhrsUpdate"] = int(round(c.mean()))
            out[tg]["FusionAhrsUpdate_max"] = int(c.max())
    return out


def sizes(tmp: Path) -> dict:
    if not T.have_toolchain():
        return {}
    fw = tmp / "fw"
    if not fw.exists():
        export_firmware(FilterParams.default(), fw)
    out = {}
    for tg in T.TARGETS:
        o = T.object_sizes(fw, tg, tmp / "o")
        img = T.image_sizes(T.build_elf(fw, tg, tmp / "s", main="size_main.c"))
        out[tg] = {"filter_text": o["text"], "filter_data_bss": o["data"] + o["bss"],
                   "max_stack_frame": max(o["stack_by_function"].values()),
                   "image_flash": img["text"] + img["data"], "image_ram_static": img["data"] + img["bss"]}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=200_000, help="host samples per timing run")
    ap.add_argument("--json", type=Path, default=None, help="write the results as JSON here")
    ap.add_argument("--no-fusion", action="store_true", help="skip downloading/building Fusion")
    args = ap.parse_args()
    arr, src = recording(args.n)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        fusion_dir = None if args.no_fusion else fetch_fusion(tmp / "fusion")
        res = {
            "machine": f"{platform.node()} {platform.machine()} {platform.processor() or ''}".strip(),
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "recording": src, "n": args.n, "fusion_settings": FUSION_SETTINGS,
            "host_samples_per_s": host_rates(arr, fusion_dir, tmp),
            "arm_instructions_per_update": arm_counts(arr, fusion_dir, tmp),
            "arm_sizes_bytes": sizes(tmp),
        }
    arm7 = res["arm_instructions_per_update"].get("arm7tdmi-arm", {}).get("acs_update")
    if arm7:
        res["arm7_55MHz_100Hz_cpu_load_percent"] = {f"CPI={c}": 100.0 * arm7 * c * 100 / 55e6 for c in (1, 2)}
        th = res["arm_instructions_per_update"]["arm7tdmi-thumb"]["acs_update"]
        res["arm7thumb_55MHz_100Hz_cpu_load_percent"] = {f"CPI={c}": 100.0 * th * c * 100 / 55e6 for c in (1, 2)}
    print(f"host ({res['machine']}, {res['recording']}, {args.n} samples):")
    for k, v in res["host_samples_per_s"].items():
        print(f"  {k:32s} {v / 1e6:8.2f} M samples/s   {1e9 / v:8.1f} ns/update")
    if res["arm_instructions_per_update"]:
        print("instructions per update (QEMU, -O2 -ffp-contract=off):")
        print(f"  mean per update over whole correction intervals (correct_every = "
              f"{next(iter(res['arm_instructions_per_update'].values()))['correct_every']}); "
              "'between'/'correction': the two kinds of update")
        print(f"  {'target':16s} {'acs_update':>11s} {'between':>8s} {'correction':>11s} {'(dt changes)':>13s} "
              f"{'FusionAhrsUpdate':>17s} {'(max)':>6s}")
        for tg, c in res["arm_instructions_per_update"].items():
            print(f"  {tg:16s} {c['acs_update']:11d} {c['acs_update_between_corrections']:8d} {c['acs_update_correction']:11d} "
                  f"{c['acs_update_dt_changes']:13d} {c.get('FusionAhrsUpdate', float('nan')):17} {c.get('FusionAhrsUpdate_max', float('nan')):6}")
    if arm7:
        print("ARM7TDMI 55 MHz, 100 Hz CPU load: ARM", {k: round(v, 2) for k, v in res["arm7_55MHz_100Hz_cpu_load_percent"].items()},
              "Thumb", {k: round(v, 2) for k, v in res["arm7thumb_55MHz_100Hz_cpu_load_percent"].items()})
    if res["arm_sizes_bytes"]:
        print("sizes (bytes):")
        for tg, s in res["arm_sizes_bytes"].items():
            print(f"  {tg:16s} " + "  ".join(f"{k}={v}" for k, v in s.items()))
    if args.json:
        from acs_jax.atomic import atomic_write

        with atomic_write(args.json) as f:
            json.dump(res, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
