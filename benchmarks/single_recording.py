"""One recording, end to end: ``acs-jax estimate`` / ``evaluate`` as a user runs them (issue 14).

Side by side in one run:

* ``acs-jax estimate`` (a subprocess, wall time and its peak RSS from GNU ``time``) on
  (a) one BROAD trial (``02_undisturbed_slow_rotation_B``, 53 k samples) and (b) a 1-hour
  286 Hz recording (the BROAD trials joined end to end until 1.03 M samples, written once
  as a plain ``.npz``), each with a **cold** cache (an empty ``ACS_JAX_CACHE``: no C
  library, no JAX compilation cache) and then **warm** (the same folder again), for
  ``--backend c`` and ``--backend jax``;
* where the warm C run's time goes (imports, loading, filter, CSV) measured in-process;
* steady-state samples/s of the filter alone on one recording (C through the host binding,
  JAX through ``acs_jax.filter.run`` in chunks, compiled beforehand);
* VQF online (``vqf.VQF(Ts).updateBatch``) and ``vqf.offlineVQF`` on the same arrays;
* ``acs-jax evaluate`` on the 21 BROAD trials (cold and warm cache).

Targets (issue 14): (b) ≤ 5 s wall with a cold cache and ≤ 300 MB peak RSS; steady state ≥
VQF online's samples/s; ``evaluate`` on the 21 trials ≤ 10 s wall.

    python benchmarks/single_recording.py [--skip-jax-long] [--out benchmarks/results/single_recording.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import REPO, broad_files, data_root  # noqa: E402

TRIAL = "02_undisturbed_slow_rotation_B.hdf5"
HOUR_SAMPLES = 1_030_000
RATE = 286.0


def run_cli_rss(argv, cache: Path, timeout: int = 900) -> dict:
    """One ``python -m acs_jax ...`` run: wall time (s), peak RSS (MB) and exit code.

    The peak RSS is GNU time's ``%M`` (its child's, with that child's own helper processes):
    a child forked straight from this process would report this process's RSS at the fork
    as its own peak (Linux keeps the high-water mark across ``exec``)."""
    env = {**os.environ, "ACS_JAX_CACHE": str(cache), "PYTHONPATH": str(REPO)}
    with tempfile.TemporaryDirectory() as td:
        mf = Path(td) / "rss"
        t0 = time.perf_counter()
        p = subprocess.run(["/usr/bin/time", "-f", "%M", "-o", str(mf), sys.executable, "-m", "acs_jax",
                            *map(str, argv)], cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           timeout=timeout)
        wall = time.perf_counter() - t0
        lines = [x for x in mf.read_text().split() if x.isdigit()] if mf.exists() else []
        rss = int(lines[-1]) / 1024.0 if lines else float("nan")
    err = p.stderr.decode(errors="replace")
    return {"wall_s": round(wall, 3), "peak_rss_mb": round(rss, 1), "rc": p.returncode,
            **({"stderr_tail": err[-600:]} if p.returncode else {})}


def hour_recording(path: Path) -> int:
    """Join the BROAD trials (time re-based, continuous) until HOUR_SAMPLES; plain .npz."""
    from acs_jax.io import load_recording

    g, a, m, n = [], [], [], 0
    files = broad_files()
    k = 0
    while n < HOUR_SAMPLES:
        r = load_recording(files[k % len(files)])
        k += 1
        if not r.has_mag:
            continue
        g.append(r.gyr)
        a.append(r.acc)
        m.append(r.mag)
        n += r.n
    gyr, acc, mag = (np.concatenate(x)[:HOUR_SAMPLES] for x in (g, a, m))
    t = np.arange(HOUR_SAMPLES) / RATE
    np.savez(path, t=t, gyr=gyr, acc=acc, mag=mag)
    return HOUR_SAMPLES


def best_of(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def steady_state(rec_a, rec_b, with_jax: bool) -> dict:
    """Samples/s of the filter alone (no I/O), compiled/built beforehand; VQF on the same arrays."""
    import vqf

    from acs_jax.api import FilterSource, _run_c, _run_jax

    out = {}
    src = FilterSource()
    for name, r in (("a", rec_a), ("b", rec_b)):
        args = (r.gyr, r.acc, r.mag, r.temp, r.dt, True)
        _run_c(src, *args)  # build / index
        tc = best_of(lambda: _run_c(src, *args), 3)
        out[f"c_{name}"] = {"s": round(tc, 4), "samples_per_s": round(r.n / tc)}
        g, ac, mg = (np.ascontiguousarray(x, np.float64) for x in (r.gyr, r.acc, r.mag))
        ts = 1.0 / RATE
        tv = best_of(lambda: vqf.VQF(ts).updateBatch(g, ac, mg), 3)
        out[f"vqf_online_{name}"] = {"s": round(tv, 4), "samples_per_s": round(r.n / tv)}
        to = best_of(lambda: vqf.offlineVQF(g, ac, mg, ts), 2 if name == "b" else 3)
        out[f"vqf_offline_{name}"] = {"s": round(to, 4), "samples_per_s": round(r.n / to)}
    if with_jax:
        r = rec_a
        args = (r.gyr, r.acc, r.mag, r.temp, r.dt, True)
        _run_jax(src, *args)  # compile
        tj = best_of(lambda: _run_jax(src, *args), 2)
        out["jax_a"] = {"s": round(tj, 4), "samples_per_s": round(r.n / tj)}
    return out


def breakdown(path: Path, cache: Path) -> dict:
    """Where a warm ``estimate --backend c`` spends its time, in-process (same steps as the CLI)."""
    code = r'''
import json, sys, time
t0 = time.perf_counter()
import numpy as np
import acs_jax.cli.main, acs_jax.cli.estimate as e, acs_jax.api as api
from acs_jax.io import load_recording
t1 = time.perf_counter()
rec = load_recording(sys.argv[1])
t2 = time.perf_counter()
q, used, b = api.filter_quaternions(api.FilterSource(), rec.gyr, rec.acc, rec.mag, rec.temp, rec.dt, backend="c")
t3 = time.perf_counter()
e.write_attitude_csv(sys.argv[2], e.attitude_table(rec.t, q, "enu"))
t4 = time.perf_counter()
print(json.dumps({"imports_s": t1 - t0, "load_s": t2 - t1, "filter_s": t3 - t2, "csv_s": t4 - t3,
                  "jax_imported": "jax" in sys.modules, "backend": b}))
'''
    env = {**os.environ, "ACS_JAX_CACHE": str(cache), "PYTHONPATH": str(REPO)}
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, str(path), str(cache.parent / "bd.csv")], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=900)
    total = time.perf_counter() - t0
    if p.returncode:
        return {"error": p.stderr[-400:]}
    d = {k: (round(v, 3) if isinstance(v, float) else v) for k, v in json.loads(p.stdout.strip().splitlines()[-1]).items()}
    d["process_s"] = round(total, 3)
    return d


def markdown(res: dict) -> str:
    """The tables of benchmarks/RESULTS.md from the results."""
    e, ev, ss = res["estimate"], res["evaluate"], res["steady_state"]
    na, nb = res["inputs"]["a"]["samples"], res["inputs"]["b"]["samples"]
    lines = ["| run | backend | cache | wall [s] | peak RSS [MB] |", "|---|---|---|---:|---:|"]
    for case, label in (("a", f"`estimate`, (a) one BROAD trial ({na / 1e3:.0f} k samples)"),
                        ("b", f"`estimate`, (b) 1 h at 286 Hz ({nb / 1e6:.2f} M samples)")):
        for b in ("c", "jax"):
            for t in ("cold", "warm"):
                r = e.get(f"{b}_{case}_{t}")
                if r:
                    lines.append(f"| {label} | {b} | {t} | {r['wall_s']:.2f} | {r['peak_rss_mb']:.0f} |")
    for b in ("c", "jax"):
        for t in ("cold", "warm"):
            r = ev.get(f"{b}_{t}")
            if r:
                lines.append(f"| `evaluate`, 21 BROAD trials | {b} | {t} | {r['wall_s']:.2f} | {r['peak_rss_mb']:.0f} |")
    lines += ["", "| filter alone (no I/O), steady state | (a) samples/s | (b) samples/s |", "|---|---:|---:|"]
    for k, label in (("c", "acs_jax C (host binding)"), ("jax", "acs_jax JAX (`filter.run`, 8192-sample chunks)"),
                     ("vqf_online", "VQF online (`VQF.updateBatch`)"), ("vqf_offline", "VQF offline (`offlineVQF`)")):
        a, b = ss.get(f"{k}_a"), ss.get(f"{k}_b")
        fa = f"{a['samples_per_s']:.3g}" if a else "–"
        fb = f"{b['samples_per_s']:.3g}" if b else "–"
        lines.append(f"| {label} | {fa} | {fb} |")
    bd = res.get("breakdown_c_b_warm", {})
    if "csv_s" in bd:
        lines += ["", f"Warm C run on (b), in-process: imports {bd['imports_s']:.2f} s, loading {bd['load_s']:.2f} s, "
                      f"filter {bd['filter_s']:.2f} s, CSV {bd['csv_s']:.2f} s (JAX imported: {bd['jax_imported']})."]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(REPO / "benchmarks" / "results" / "single_recording.json"))
    ap.add_argument("--skip-jax-long", action="store_true", help="no --backend jax runs on the 1-hour recording")
    ap.add_argument("--quick", action="store_true", help="smoke run: (b) of 100 k samples, no JAX on it, no JSON")
    args = ap.parse_args()
    global HOUR_SAMPLES
    if args.quick:
        HOUR_SAMPLES, args.skip_jax_long = 100_000, True

    from acs_jax.io import load_recording

    trial = data_root() / "broad" / TRIAL
    results: dict = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                                 "python": platform.python_version(),
                                 "loadavg_start": [round(x, 2) for x in os.getloadavg()]},
                     "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
                     "command": "python benchmarks/single_recording.py" + (" --skip-jax-long" if args.skip_jax_long else ""),
                     "estimate": {}, "evaluate": {}}
    with tempfile.TemporaryDirectory(prefix="acs_single_") as tmp:
        tmp = Path(tmp)
        hour = tmp / "hour_286hz.npz"
        n_b = hour_recording(hour)
        rec_a = load_recording(trial)
        results["inputs"] = {"a": {"file": TRIAL, "samples": rec_a.n}, "b": {"file": "BROAD trials joined (.npz)", "samples": n_b}}
        for backend in ("c", "jax"):
            for case, path in (("a", trial), ("b", hour)):
                if backend == "jax" and case == "b" and args.skip_jax_long:
                    continue
                cache = tmp / f"cache_{backend}_{case}"
                for temp in ("cold", "warm"):
                    r = run_cli_rss(["estimate", path, "--backend", backend, "--out", tmp / "out.csv"], cache)
                    results["estimate"][f"{backend}_{case}_{temp}"] = r
                    print(f"estimate {backend:3s} ({case}) {temp}: {r['wall_s']:.2f} s, {r['peak_rss_mb']:.0f} MB"
                          + (f"  rc={r['rc']} {r.get('stderr_tail', '')}" if r["rc"] else ""), flush=True)
        results["breakdown_c_b_warm"] = breakdown(hour, tmp / "cache_c_b")
        print("breakdown (c, b, warm):", results["breakdown_c_b_warm"], flush=True)
        broad = data_root() / "broad"
        for backend in ("c", "jax"):
            cache = tmp / f"cache_eval_{backend}"
            for temp in ("cold", "warm"):
                r = run_cli_rss(["evaluate", broad, "--backend", backend], cache)
                results["evaluate"][f"{backend}_{temp}"] = r
                print(f"evaluate {backend:3s} 21 trials {temp}: {r['wall_s']:.2f} s, {r['peak_rss_mb']:.0f} MB"
                      + (f"  rc={r['rc']} {r.get('stderr_tail', '')}" if r["rc"] else ""), flush=True)
        rec_b = load_recording(hour)
        results["steady_state"] = steady_state(rec_a, rec_b, with_jax=True)
    ss = results["steady_state"]
    for k, v in ss.items():
        print(f"steady {k:16s} {v['s']:8.4f} s  {v['samples_per_s']:>12,d} samples/s")
    e, ev = results["estimate"], results["evaluate"]
    results["targets"] = {
        "b_cold_le_5s": {"c": e.get("c_b_cold", {}).get("wall_s"), "met": (e.get("c_b_cold", {}).get("wall_s") or 1e9) <= 5.0},
        "b_rss_le_300MB": {"c_cold": e.get("c_b_cold", {}).get("peak_rss_mb"),
                           "met": (e.get("c_b_cold", {}).get("peak_rss_mb") or 1e9) <= 300.0},
        "steady_ge_vqf_online": {"c_b": ss["c_b"]["samples_per_s"], "vqf_online_b": ss["vqf_online_b"]["samples_per_s"],
                                 "met": ss["c_b"]["samples_per_s"] >= ss["vqf_online_b"]["samples_per_s"]},
        "evaluate_le_10s": {"c_warm": ev.get("c_warm", {}).get("wall_s"), "c_cold": ev.get("c_cold", {}).get("wall_s"),
                            "met_warm": (ev.get("c_warm", {}).get("wall_s") or 1e9) <= 10.0},
    }
    results["machine"]["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    results["markdown"] = markdown(results)
    print(results["markdown"])
    print(json.dumps(results["targets"], indent=1))
    if not args.quick:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
