"""A MEMS gyro's turn-on bias: every filter on the 21 BROAD trials with a constant gyro bias added.

BROAD's gyro is calibrated; an uncalibrated MEMS unit (MPU-type, BMI-type) starts with a bias of
0.5–5 °/s. This adds a constant bias of ``--biases`` °/s (one fixed direction, the same for
every trial) to the gyro of every trial and runs, side by side on the same inputs:

* ``ours default`` — ``configs/default.toml`` (9D) / ``configs/default_6d.toml`` (6D);
* ``ours init_bias_std 0.05`` — the same with the start-up bias prior widened to 0.05 rad/s
  (2.9 °/s), as a user with an uncalibrated unit would set it;
* ``VQF online`` and ``VQF offline`` (``vqf``, defaults: their bias estimate is clipped at 2 °/s).

Cells: mean over the trials of the BROAD metric (RMSE over the movement samples, deg): 6D
inclination and 9D total.

    python benchmarks/gyro_bias.py [--biases 0,1,3,6,10] [--quick] [--json OUT]

Prints a table and writes JSON (per-trial values).
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks._common import revision, write_json  # noqa: E402

DIRECTION = np.array([0.6, -0.7, 0.4]) / np.linalg.norm([0.6, -0.7, 0.4])  # unit vector, body frame


def make_methods():
    from acs_jax.filter.files import load_filter
    from benchmarks.generalisation import Ours, vqf_offline, vqf_online

    cfg = ROOT / "configs"
    default = Ours(cfg / "default.toml", cfg / "default_6d.toml")
    wide = Ours(cfg / "default.toml", cfg / "default_6d.toml")
    wide.p9 = load_filter(cfg / "default.toml")[0].replace(init_bias_std=0.05)
    wide.p6 = load_filter(cfg / "default_6d.toml")[0].replace(init_bias_std=0.05)
    return {"ours default": default, "ours init_bias_std 0.05": wide, "VQF online": vqf_online,
            "VQF offline": vqf_offline}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--biases", default="0,1,3,6,10", help="added gyro bias norms, deg/s (comma-separated)")
    ap.add_argument("--quick", action="store_true", help="one BROAD trial per group")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "gyro_bias.json"))
    args = ap.parse_args(argv)
    from benchmarks.generalisation import broad_trials, score

    biases = [float(x) for x in args.biases.split(",") if x]
    t0 = time.perf_counter()
    trials = broad_trials(args.quick)
    methods = make_methods()
    per_trial: dict = {}
    summary: dict = {}
    for bdeg in biases:
        b = np.deg2rad(bdeg) * DIRECTION
        for mname, fn in methods.items():
            v6, v9 = [], []
            for rec, _ in trials:
                r = dataclasses.replace(rec, gyr=rec.gyr + b)
                i6 = score(fn(r, False), r, False, False)["inclination"]
                t9 = score(fn(r, True), r, True, False)["total"]
                per_trial.setdefault(f"{bdeg:g}", {}).setdefault(mname, {})[rec.name] = {"6D_inclination": i6,
                                                                                          "9D_total": t9}
                v6.append(i6)
                v9.append(t9)
            summary.setdefault(f"{bdeg:g}", {})[mname] = {"6D_inclination": float(np.mean(v6)),
                                                          "9D_total": float(np.mean(v9)),
                                                          "6D_worst": float(np.max(v6)), "9D_worst": float(np.max(v9))}
            print(f"  bias {bdeg:4g} deg/s  {mname:24s} 6D {np.mean(v6):7.3f}  9D {np.mean(v9):7.3f}", flush=True)
    names = list(methods)
    lines = [f"BROAD, {len(trials)} trials, constant gyro bias added (deg/s): mean RMSE, deg (worst trial)", "",
             "| bias [°/s] | " + " | ".join(f"{m}: 6D incl. / 9D total" for m in names) + " |",
             "|---:|" + "---|" * len(names)]
    for bk, row in summary.items():
        lines.append(f"| {bk} | " + " | ".join(
            f"{row[m]['6D_inclination']:.2f} ({row[m]['6D_worst']:.1f}) / {row[m]['9D_total']:.2f} ({row[m]['9D_worst']:.1f})"
            for m in names) + " |")
    md = "\n".join(lines)
    print("\n" + md)
    seconds = time.perf_counter() - t0
    out = {"benchmark": "gyro_bias", "commit": revision(), "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
           "platform": platform.platform(), "direction": DIRECTION.tolist(), "biases_deg_s": biases,
           "command": "python benchmarks/gyro_bias.py " + " ".join(argv if argv is not None else sys.argv[1:]),
           "seconds": seconds, "summary": summary, "per_trial": per_trial, "markdown": md}
    write_json(args.json, out)
    print(f"total {seconds:.0f} s; wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
