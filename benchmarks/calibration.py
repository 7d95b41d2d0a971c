"""Calibration benchmark: time and gravity-norm residuals, ours vs imucal, and our multi-pose fit on imu_tk.

    PYTHONPATH=. python benchmarks/calibration.py [--data DIR] [--json OUT] [--repeat N]

Rows: imucal session — our Ferraris fit (six-position 'axes' + full turns) and the ``imucal``
package's ``FerrarisCalibration`` on the same sections; imu_tk session — the nominal-scale
baseline and our multi-pose fit (static detection + threshold sweep + accelerometer and
gyro). Residual: RMS over the static poses of ``‖mean corrected acc‖ − g`` (m/s²). Times are
wall-clock per fit; "first" includes JIT compilation, "warm" is the median of ``--repeat``
further runs. Runs on CPU or GPU (whatever JAX finds).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _timed(fn, repeat):
    t0 = time.perf_counter()
    out = fn()
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        warm.append(time.perf_counter() - t0)
    return out, first, float(np.median(warm)) if warm else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.environ.get("ACS_JAX_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data")),
                    help="data root holding imucal/ and imu_tk/ (default $ACS_JAX_DATA or ../shared/data)")
    ap.add_argument("--json", default=None, help="write the results as JSON here")
    ap.add_argument("--repeat", type=int, default=3, help="warm repetitions per fit (default 3)")
    args = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    from acs_jax.calibration import correct_acc, ferraris, multipose
    from acs_jax.calibration.session import FACES
    from acs_jax.io.imu_tk import GRAVITY, load_imu_tk
    from acs_jax.io.imucal import load_imucal, load_sections

    root = Path(args.data)
    rows = []

    # ---------------------------------------------------------------- imucal session
    rec = load_imucal(root / "imucal/example_ferraris_session.csv", rate=102.4)
    sec = load_sections(root / "imucal/example_ferraris_session_list.json")
    (acc, gyr), first, warm = _timed(lambda: ferraris(rec, sec, g=9.81, dtype=jnp.float64), args.repeat)
    norms = [np.linalg.norm(np.asarray(correct_acc(acc.calibration, rec.acc[a:b], 25.0)).mean(0)) for a, b in
             (sec[f] for f in FACES)]
    raw = [np.linalg.norm(rec.acc[a:b].mean(0)) for a, b in (sec[f] for f in FACES)]
    rms = lambda v, g: float(np.sqrt(np.mean((np.asarray(v) - g) ** 2)))  # noqa: E731
    rows.append({"session": "imucal", "method": "uncalibrated (datasheet units)", "poses": 6,
                 "gravity_norm_rms": rms(raw, 9.81), "first_s": 0.0, "warm_s": 0.0})
    rows.append({"session": "imucal", "method": "acs_jax ferraris (six-position axes + turns)", "poses": 6,
                 "gravity_norm_rms": rms(norms, 9.81), "first_s": first, "warm_s": warm,
                 "turn_angles_deg": np.asarray(gyr.extra["turn_angles_deg"]).tolist()})
    acc_lsq, f2, w2 = _timed(lambda: ferraris(rec, sec, g=9.81, dtype=jnp.float64, method="lsq")[0], args.repeat)
    rows.append({"session": "imucal", "method": "acs_jax six-position least squares", "poses": 6,
                 "gravity_norm_rms": float(acc_lsq.extra["gravity_norm_rms"]), "first_s": f2, "warm_s": w2})
    try:
        import pandas as pd
        from imucal import FerrarisCalibration
        from imucal.ferraris_calibration import ferraris_regions_from_section_list

        d = pd.read_csv(root / "imucal/example_ferraris_session.csv").set_index("n_samples")
        sl = pd.read_json(root / "imucal/example_ferraris_session_list.json").T
        regions = ferraris_regions_from_section_list(d, sl)
        cal, first, warm = _timed(lambda: FerrarisCalibration().compute(regions, 102.4, "m/s^2", "deg/s"), args.repeat)
        pn = []
        for f in FACES:
            part = d.iloc[sl.loc[f].start:sl.loc[f].end]
            a, _ = cal.calibrate(part[["acc_x", "acc_y", "acc_z"]].to_numpy(), part[["gyr_x", "gyr_y", "gyr_z"]].to_numpy(),
                                 "m/s^2", "deg/s")
            pn.append(np.linalg.norm(a.mean(0)))
        rows.append({"session": "imucal", "method": "imucal.FerrarisCalibration", "poses": 6,
                     "gravity_norm_rms": rms(pn, 9.81), "first_s": first, "warm_s": warm})
    except ImportError as e:
        print(f"imucal peer not available: {e}", file=sys.stderr)

    # ---------------------------------------------------------------- imu_tk session
    rt = load_imu_tk(root / "imu_tk")
    (a2, g2, rep), first, warm = _timed(lambda: multipose(rt, g=GRAVITY, dtype=jnp.float64), args.repeat)
    rows.append({"session": "imu_tk", "method": "nominal scale (offset 32768, 1 g = 3700 counts, gyro 1/6258)",
                 "poses": rep["n_poses"], "gravity_norm_rms": rep["baseline_gravity_norm_rms"], "first_s": 0.0, "warm_s": 0.0})
    rows.append({"session": "imu_tk", "method": "acs_jax multipose (sweep + acc + gyro)", "poses": rep["n_poses"],
                 "gravity_norm_rms": float(a2.extra["gravity_norm_rms"]), "first_s": first, "warm_s": warm,
                 "gyro_direction_rms": float(g2.rms), "threshold_multiple": rep["threshold_multiple"],
                 "min_eigenvalue": rep["min_eigenvalue"], "max_gap_deg": rep["max_gap_deg"]})

    print(f"{'session':8s} {'method':62s} {'poses':>5s} {'|g| RMS m/s2':>13s} {'first s':>8s} {'warm s':>8s}")
    for r in rows:
        print(f"{r['session']:8s} {r['method']:62s} {r['poses']:5d} {r['gravity_norm_rms']:13.5f} {r['first_s']:8.3f} "
              f"{r['warm_s']:8.4f}")
    meta = {"machine": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count(),
            "backend": jax.default_backend(), "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    if args.json:
        from acs_jax.atomic import atomic_write

        with atomic_write(args.json) as f:
            json.dump({"meta": meta, "rows": rows}, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
