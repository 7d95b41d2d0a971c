"""Firmware benchmark: host samples/s and ARM instructions per update, side by side with
x-io Fusion's C AHRS and VQF's C++.

* **Host** (this machine, one core): samples/s of the exported C update (``acs_run`` loop,
  gcc -O2 -ffp-contract=off, default parameters, 9-axis), of Fusion's ``FusionAhrsUpdate``
  (built now from the ``imufusion`` source distribution: ``pip download --no-binary
  imufusion --no-deps imufusion``, its ``Fusion/*.c`` compiled with gcc -O2 into a
  shared library with a small loop), and of VQF's C++ (``vqf.VQF.updateBatch``: the
  package's compiled C++ loop), all over the same BROAD-like recording.
* **ARM** (QEMU, see :mod:`acs_jax.export.targets`): instructions per update on each
  target (``-singlestep -d exec,nochain``, marker functions around each call), MEAN and
  WORST, and ``FusionAhrsUpdate`` compiled with the same flags (``-O2 -flto
  -ffp-contract=off``) and counted the same way over the same samples. With
  ``correct_every`` = N the filter has two kinds of update (propagation only; propagation
  + correction, every N-th); each schedule of ``SCHEDULES`` (the shipped 12, and 1: one
  correction per sample) is counted over whole intervals of a recorded vector with
  constant dt (the mean sets the CPU load), over the same vector with dt changing every
  sample (the per-dt cache misses: the worst case of a jittery clock), and over the
  start-up (coarse alignment) updates; "worst" is the largest single update of all three.
  ARM7TDMI at the paper's 55 MHz: µs = instructions × CPI / 55, for CPI = 1 (the
  instruction count itself) and CPI = 2 (a typical ARM7TDMI figure for load/branch-heavy
  soft-float code from flash with one wait state); the worst update is checked against
  the sample period at 50 Hz (the paper's unit) and 100 Hz.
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
void acs_marker_begin(void) __attribute__((noinline, noclone, used));
void acs_marker_end(void) __attribute__((noinline, noclone, used));
void acs_marker_begin(void) { __asm__ volatile("@ acs_marker_begin" ::: "memory"); }
void acs_marker_end(void) { __asm__ volatile("@ acs_marker_end" ::: "memory"); }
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


SCHEDULES = (12, 1)  # the shipped schedule, and one correction per sample
DEADLINES_HZ = (50.0, 100.0)  # the paper's unit runs at 50 Hz
ARM7_HZ = 55e6  # the paper's ARM7TDMI clock


def _stats(c) -> dict:
    c = np.asarray(c)
    return {"mean": round(float(c.mean()), 1), "worst": int(c.max()), "median": int(np.median(c)), "n": int(c.size)}


def arm_counts(arr, fusion_dir: Path | None, tmp: Path) -> dict:
    """Instructions per update on every target, mean and worst, at each schedule of
    SCHEDULES: over whole correction intervals of a recorded vector (constant dt), the
    same with dt changing every sample, and over the start-up (alignment) updates."""
    if not (T.have_toolchain() and T.have_qemu()):
        return {}
    p = FilterParams.default()
    fw = tmp / "fw"
    export_firmware(p, fw)
    f = host_filter(p)
    q, _ = f.run(*(arr[k][:1000] for k in ("gyr", "acc", "mag", "temp", "dt")))
    k0 = 1000
    out = {tg: {} for tg in T.TARGETS}

    def vec(name, sl, **kw):
        d = tmp / name
        d.mkdir(exist_ok=True)
        T.write_vector_header(d / "vector_data.h", sl["gyr"], sl["acc"], sl["mag"], sl["temp"], sl["dt"], **kw)
        return d

    for ce in SCHEDULES:
        m = 1 + 4 * max(ce, 12)  # one warm-up update, then whole correction intervals
        sl = {k: arr[k][k0:k0 + m] for k in ("gyr", "acc", "mag", "temp", "dt")}
        slj = dict(sl, dt=(sl["dt"] * (1.0 + 0.01 * (np.arange(m) % 3))).astype(np.float32))  # the per-dt cache misses
        n_al = int(np.ceil(0.3 / float(np.median(arr["dt"]))))  # beyond align_settle_s + align_avg_s = 0.2 s
        sla = {k: arr[k][:n_al] for k in ("gyr", "acc", "mag", "temp", "dt")}
        dirs = {"steady": vec(f"v{ce}", sl, q0=q[-1], correct_every=ce),
                "dt_changes": vec(f"vj{ce}", slj, q0=q[-1], correct_every=ce),
                "startup": vec(f"va{ce}", sla, correct_every=ce, align=True)}
        for tg in T.TARGETS:
            r = {}
            for kind, d in dirs.items():
                c = T.count_instructions(T.build_elf(fw, tg, tmp / f"b-{kind}-{ce}", vector_dir=d, count=True), tg, tmp)
                c = c[1:] if kind != "startup" else c
                r[kind] = _stats(c)
                if kind == "steady":
                    r[kind]["between_corrections"] = int(np.min(c)) if ce == 1 else int(np.median(c))
            r["worst_any"] = max(r[k]["worst"] for k in dirs)
            out[tg][f"correct_every={ce}"] = r
    if fusion_dir is not None:
        m = 1 + 4 * 12
        sl = {k: arr[k][k0:k0 + m] for k in ("gyr", "acc", "mag", "temp", "dt")}
        fvec = tmp / "fvec"
        fvec.mkdir()
        T.write_vector_header(fvec / "vector_data.h", np.degrees(sl["gyr"]), sl["acc"] / 9.80665, sl["mag"], sl["temp"], sl["dt"])
        main = fvec / "fusion_main.c"
        main.write_text(FUSION_TARGET_MAIN % dict(FUSION_SETTINGS, rate=f"{1.0 / float(np.median(arr['dt'])):.6f}"))
        for tg, t in T.TARGETS.items():
            elf = tmp / f"fusion-{tg}.elf"
            start = T.TARGET_SRC / ("startup_cm.c" if t.m_profile else "startup_arm.S")
            ld = T.TARGET_SRC / ("link_mps2.ld" if t.m_profile else "link_versatile.ld")
            cmd = [T.CROSS, "-std=c99", "-O2", "-flto", "-ffp-contract=off", "-fno-math-errno", "-ffunction-sections",
                   "-fdata-sections", *t.cpu_flags, "-I", str(fusion_dir), "-I", str(fvec), "-I", str(T.TARGET_SRC),
                   "-nostartfiles", "--specs=nano.specs", "-T", str(ld), "-Wl,--gc-sections", "-o", str(elf), str(start),
                   str(T.TARGET_SRC / "semihost.c"), str(main), *glob.glob(str(fusion_dir / "*.c")), "-lm"]
            subprocess.run(cmd, check=True, capture_output=True)
            out[tg]["FusionAhrsUpdate"] = _stats(T.count_instructions(elf, tg, tmp)[1:])
    return out


def arm7_timing(counts: dict) -> dict:
    """ARM7TDMI at 55 MHz: µs per update (mean, worst) at CPI 1 and 2, and the worst
    update's share of the sample period at each deadline of DEADLINES_HZ."""
    out = {}
    for tg in ("arm7tdmi-arm", "arm7tdmi-thumb"):
        if tg not in counts:
            continue
        rows = {f"acs_update correct_every={ce}": (counts[tg][f"correct_every={ce}"]["steady"]["mean"],
                                                   counts[tg][f"correct_every={ce}"]["worst_any"]) for ce in SCHEDULES}
        if "FusionAhrsUpdate" in counts[tg]:
            rows["FusionAhrsUpdate"] = (counts[tg]["FusionAhrsUpdate"]["mean"], counts[tg]["FusionAhrsUpdate"]["worst"])
        out[tg] = {}
        for name, (mean, worst) in rows.items():
            r = {}
            for cpi in (1, 2):
                r[f"CPI={cpi}"] = {"mean_us": round(mean * cpi / ARM7_HZ * 1e6, 1), "worst_us": round(worst * cpi / ARM7_HZ * 1e6, 1),
                                   **{f"worst_share_of_{int(hz)}Hz_period_percent": round(100.0 * worst * cpi / ARM7_HZ * hz, 2)
                                      for hz in DEADLINES_HZ},
                                   **{f"mean_cpu_load_{int(hz)}Hz_percent": round(100.0 * mean * cpi / ARM7_HZ * hz, 2)
                                      for hz in DEADLINES_HZ}}
            out[tg][name] = r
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
    counts = res["arm_instructions_per_update"]
    if counts:
        res["arm7_55MHz"] = arm7_timing(counts)
    print(f"host ({res['machine']}, {res['recording']}, {args.n} samples):")
    for k, v in res["host_samples_per_s"].items():
        print(f"  {k:32s} {v / 1e6:8.2f} M samples/s   {1e9 / v:8.1f} ns/update")
    if counts:
        print("instructions per update (QEMU count; -O2 -flto -ffp-contract=off), mean / worst:")
        print("  steady: whole correction intervals, constant dt; dt changes: dt differs every sample;")
        print("  start-up: the first 0.3 s (coarse alignment); worst: over all three")
        print(f"  {'target':16s} {'N':>3s} {'mean':>8s} {'between':>8s} {'worst':>7s} {'dt chg mean/worst':>18s} "
              f"{'start-up worst':>15s} {'worst':>7s} {'Fusion mean/worst':>18s}")
        for tg, c in counts.items():
            fu = c.get("FusionAhrsUpdate")
            for ce in SCHEDULES:
                r = c[f"correct_every={ce}"]
                fus = f"{fu['mean']:.0f} / {fu['worst']}" if fu else "-"
                print(f"  {tg:16s} {ce:3d} {r['steady']['mean']:8.1f} {r['steady']['between_corrections']:8d} "
                      f"{r['steady']['worst']:7d} {r['dt_changes']['mean']:9.1f} / {r['dt_changes']['worst']:<6d} "
                      f"{r['startup']['worst']:15d} {r['worst_any']:7d} {fus:>18s}")
        print("ARM7TDMI at 55 MHz: microseconds per update, mean / worst (worst's share of the sample period):")
        for tg, rows in res["arm7_55MHz"].items():
            for name, r in rows.items():
                cells = []
                for cpi in (1, 2):
                    x = r[f"CPI={cpi}"]
                    cells.append(f"CPI {cpi}: {x['mean_us']:7.1f} / {x['worst_us']:7.1f} us "
                                 f"(50 Hz {x['worst_share_of_50Hz_period_percent']:.2f} %, 100 Hz {x['worst_share_of_100Hz_period_percent']:.2f} %)")
                print(f"  {tg:15s} {name:28s} " + "   ".join(cells))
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
