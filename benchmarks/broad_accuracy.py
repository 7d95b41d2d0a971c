"""BROAD accuracy: our filter (default or given parameters, 9D and 6D) and peers, same trials, one run.

Peers (benchmark-only dependencies): VQF online and offline (``vqf``), x-io Fusion AHRS
(``imufusion``, its recommended settings), Madgwick with β = 0.12 (``ahrs``) and, when
``--tuned`` files exist, our tuned parameters. Metric: BROAD (Laidig et al. 2021) —
total / heading / inclination RMSE over each trial's movement mask, mean over trials.

    python benchmarks/broad_accuracy.py [--data DIR] [--params FILE …] [--quick] [--json OUT]

Prints a table and writes JSON (per-trial and mean values, machine and date).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import platform
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from acs_jax.io.broad import load_broad  # noqa: E402
from acs_jax.metrics import broad_rmse  # noqa: E402

Q_Z90 = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # rotation +90° about z


def qmul(p, q):
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw], -1)


def nwu_to_enu(q):
    """Body→NWU to body→ENU: ENU = Rz(+90°) NWU."""
    return qmul(np.broadcast_to(Q_Z90, q.shape), q)


def ours(recs, params_path, use_mag):
    """The file's parameters and [config] (9D/6D from ``use_mag``), all trials in one
    streamed batch (``acs_jax.batch.run_quats``: vmap of the scan driver)."""
    from acs_jax.batch import make_batch, run_quats
    from acs_jax.filter.files import load_filter
    p, config = load_filter(params_path)
    q = np.asarray(run_quats(p, config.replace(use_mag=use_mag), make_batch(recs), progress=False), dtype=np.float64)
    return [q[: r.n, k] for k, r in enumerate(recs)]


def vqf_online(rec, use_mag):
    import vqf

    o = vqf.VQF(1.0 / rec.sample_rate).updateBatch(np.ascontiguousarray(rec.gyr), np.ascontiguousarray(rec.acc),
                                                   np.ascontiguousarray(rec.mag) if use_mag else None)
    return o["quat9D"] if use_mag else o["quat6D"]


def vqf_offline(rec, use_mag):
    import vqf

    o = vqf.offlineVQF(np.ascontiguousarray(rec.gyr), np.ascontiguousarray(rec.acc),
                       np.ascontiguousarray(rec.mag) if use_mag else None, 1.0 / rec.sample_rate)
    return o["quat9D"] if use_mag else o["quat6D"]


def fusion(rec, use_mag):
    import imufusion

    fs = rec.sample_rate
    ahrs = imufusion.Ahrs()
    # recommended settings (Fusion README): gain 0.5, rejection 10°, 5 s timeout; NWU frame, converted below
    ahrs.set_settings(imufusion.AhrsSettings(sample_rate=fs, convention=imufusion.CONVENTION_NWU, gain=0.5,
                                             gyroscope_range=2000.0, acceleration_rejection=10.0,
                                             magnetic_rejection=10.0, rejection_timeout=5.0))
    ahrs.set_sample_period(1.0 / fs)
    g = np.rad2deg(rec.gyr)
    a = rec.acc / 9.81
    out = np.empty((rec.n, 4))
    for k in range(rec.n):
        if use_mag:
            ahrs.update(g[k], a[k], rec.mag[k])
        else:
            ahrs.update_no_magnetometer(g[k], a[k])
        out[k] = ahrs.get_quaternion()
    return nwu_to_enu(out)


def madgwick(rec, use_mag, beta=0.12):
    from ahrs.filters import Madgwick

    if use_mag:
        q = Madgwick(gyr=rec.gyr, acc=rec.acc, mag=rec.mag, frequency=rec.sample_rate, gain=beta).Q
    else:
        q = Madgwick(gyr=rec.gyr, acc=rec.acc, frequency=rec.sample_rate, gain=beta).Q
    # ahrs' Madgwick works in a north-west-up earth frame (gravity +z, field in the x-z plane)
    return nwu_to_enu(q)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=os.environ.get("ACS_JAX_DATA", str(ROOT.parent / "shared" / "data")),
                    help="data root holding broad/ (default $ACS_JAX_DATA or ../shared/data)")
    ap.add_argument("--params", nargs="*", default=None,
                    help="our parameter files to evaluate (default: configs/default.toml and, if present, configs/tuned_broad*.toml)")
    ap.add_argument("--peers", default="vqf,vqf_offline,fusion,madgwick", help="comma-separated peers to run")
    ap.add_argument("--quick", action="store_true", help="only the first 4 trials")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "broad_accuracy.json"), help="JSON output path")
    args = ap.parse_args(argv)

    files = sorted(glob.glob(os.path.join(args.data, "broad", "*.hdf5")) + glob.glob(os.path.join(args.data, "broad", "*.mat")))
    if not files:
        print(f"no BROAD trials under {args.data}/broad", file=sys.stderr)
        return 2
    if args.quick:
        files = files[:4]
    recs = [load_broad(f) for f in files]
    names = [r.name for r in recs]

    params = args.params
    if params is None:
        params = [str(ROOT / "configs" / "default.toml")]
        for extra in ("tuned_broad.toml", "tuned_broad_6d.toml"):
            if (ROOT / "configs" / extra).exists():
                params.append(str(ROOT / "configs" / extra))

    methods = []  # (label, mode, fn(rec, use_mag) or batch)
    results: dict[str, dict] = {}
    timings = {}

    def record(label, use_mag, quats, seconds):
        per = [broad_rmse(q, r.quat_ref, r.eval_mask) for q, r in zip(quats, recs)]
        label = f"{label} {'9D' if use_mag else '6D'}"
        results[label] = {
            "mode": "9D" if use_mag else "6D",
            "per_trial": {n: m for n, m in zip(names, per)},
            "mean": {k: float(np.mean([m[k] for m in per])) for k in ("total", "heading", "inclination")},
            "seconds": seconds,
        }
        m = results[label]["mean"]
        print(f"{label:37s} total {m['total']:6.3f}  heading {m['heading']:6.3f}  "
              f"inclination {m['inclination']:6.3f}   ({seconds:.1f} s)", flush=True)

    for pth in params:
        stem = Path(pth).stem
        for use_mag in (True, False):
            if stem.endswith("_6d") and use_mag:
                continue
            t0 = time.perf_counter()
            qs = ours(recs, pth, use_mag)
            record(f"acs_jax[{stem}]", use_mag, qs, time.perf_counter() - t0)

    peers = {"vqf": ("VQF online (default)", vqf_online), "vqf_offline": ("VQF offline (default)", vqf_offline),
             "fusion": ("Fusion AHRS (recommended)", fusion), "madgwick": ("Madgwick beta=0.12 (ahrs)", madgwick)}
    for key in [p for p in args.peers.split(",") if p]:
        label, fn = peers[key]
        for use_mag in (True, False):
            t0 = time.perf_counter()
            qs = [np.asarray(fn(r, use_mag), dtype=np.float64) for r in recs]
            record(label, use_mag, qs, time.perf_counter() - t0)

    print()
    print(f"{'method':40s} {'mode':4s} {'total':>7s} {'heading':>8s} {'incl.':>7s}")
    for label, r in results.items():
        m = r["mean"]
        print(f"{label:40s} {r['mode']:4s} {m['total']:7.3f} {m['heading']:8.3f} {m['inclination']:7.3f}")

    out = {
        "benchmark": "broad_accuracy",
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count()},
        "trials": names,
        "results": results,
    }
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    from acs_jax.atomic import atomic_write

    with atomic_write(args.json) as f:
        json.dump(out, f, indent=1)
    print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
