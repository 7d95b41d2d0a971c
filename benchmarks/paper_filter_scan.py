"""How the filter constants for the paper's unit (``configs/paper_nesl.toml``) were chosen,
and the noise floor of the static experiment. Not a test.

``--floor``: the static 1100-s run (true calibration, filter constants ``--params``) with
the NESL-ARS preset's stochastic error terms switched off one at a time ("full −term") and
on one at a time from an error-free unit ("ideal +term"), plus an independent floor: a
numpy complementary filter ``x ← x + (ω − b̂) dt + (θ_acc − x) dt/τ`` (bias b̂: a 30-s
running mean at rest) on the same readings, best over τ.

default (scan): every combination of ``GRID`` on the five experiments of the units of
``--seeds`` (paper calibration), printing each figure; the chosen constants minimise the
static peak-to-peak subject to every other criterion met with a third of margin
(≤ 2/3 of its criterion). Scan on seeds other than the one reproduce-paper reports (0).
The recorded scan (docs/SIMULATION.md) ran on the base file before its own choices and
mag_noise were written into it (gyr_noise etc. are overridden by the grid; mag_noise was
0.04 and the compass fit axis-aligned then, neither of which touches the tilt figures the
choice rests on).
Runtime: about 6 min for 72 combinations × 2 units on a 2-core CPU; ``--floor`` about 2 min.

    PYTHONPATH=. python benchmarks/paper_filter_scan.py --seeds 1 2 --json OUT.json
    PYTHONPATH=. python benchmarks/paper_filter_scan.py --floor
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import itertools
import json
import sys

import jax
import numpy as np

from acs_jax.sim.calibration_procedures import paper_calibration
from acs_jax.filter.files import load_filter
from acs_jax.rotation import quat_to_rpy
from acs_jax.sim.paper import EXPERIMENTS, PAPER_FIGURES, PAPER_PARAMS, estimate, score, simulate_experiments
from acs_jax.sim.sensor_spec import load_sensor_preset
from acs_jax.sim.sensors import draw_unit, errors_to_calibration

GRID = {
    "gyr_noise": [1.0e-3, 1.4e-3, 2.0e-3],
    "acc_noise": [7e-4, 1.0e-3, 1.5e-3],
    "acc_lp_earth_hz": [0.1, 0.2, 0.3, 0.5],
    "bias_rest_noise": [7e-4, 1.5e-3],
}

Z3 = np.zeros(3)
TERMS = {
    "acc_noise": ("acc", {"noise_density": Z3}),
    "acc_quant": ("acc", {"lsb": Z3}),
    "acc_bias_rw": ("acc", {"bias_rw": Z3}),
    "acc_temp": ("acc", {"temp_bias_std": np.zeros((3, 2)), "temp_scale_std": np.zeros((3, 2))}),
    "gyr_noise": ("gyr", {"noise_density": Z3, "adc_noise_lsb": 0.0}),
    "gyr_quant": ("gyr", {"lsb": Z3}),
    "gyr_bias_rw": ("gyr", {"bias_rw": Z3}),
    "gyr_temp": ("gyr", {"temp_bias_std": np.zeros((3, 2)), "temp_scale_std": np.zeros((3, 2))}),
}


def _without(spec, names):
    for n in names:
        tri, kw = TERMS[n]
        spec = dc.replace(spec, **{tri: dc.replace(getattr(spec, tri), **kw)})
    return spec


def _complementary_floor(rec, calib) -> tuple[float, float]:
    """(best peak-to-peak over τ, its τ) of the numpy complementary filter on the static run."""
    M, b = np.asarray(calib.acc_M, float), np.asarray(calib.acc_b, float)
    Mg, bg = np.asarray(calib.gyr_M, float), np.asarray(calib.gyr_b, float)
    a = np.linalg.solve(M, (rec.acc - b).T).T
    w = np.linalg.solve(Mg, (rec.gyr - bg).T).T
    dt, m = 1.0 / rec.sample_rate, rec.t >= 10.0
    meas = np.stack([np.arctan2(a[:, 1], a[:, 2]), np.arctan2(-a[:, 0], np.hypot(a[:, 1], a[:, 2]))], 1)
    best = (np.inf, 0.0)
    for tau in (0.5, 0.7, 1.0, 1.4, 2.0, 3.0):
        x, bias, out = meas[0].copy(), np.zeros(2), np.empty_like(meas)
        for k in range(len(meas)):
            bias += dt / 30.0 * (w[k, :2] - bias)
            x += (w[k, :2] - bias) * dt + (meas[k] - x) * dt / tau
            out[k] = x
        pp = float(np.max(np.ptp(np.rad2deg(out[m]), axis=0)))
        best = min(best, (pp, tau))
    return best


def floor(args) -> dict:
    full = load_sensor_preset(args.sensor)
    params, config = load_filter(args.params)
    key = jax.random.PRNGKey(args.seeds[0])
    ex = EXPERIMENTS[0]
    cases = [("full", [])] + [(f"full -{t}", [t]) for t in TERMS] + [("ideal", list(TERMS))] + \
        [(f"ideal +{t}", [u for u in TERMS if u != t]) for t in TERMS]
    rows = {}
    print(f"{'case':22s} {'roll p2p':>9s} {'pitch p2p':>9s} {'roll sd':>8s} {'pitch sd':>8s}  [deg]")
    for name, off in cases:
        spec = _without(full, off)
        unit = draw_unit(spec, jax.random.fold_in(key, 0))
        _, rec = simulate_experiments(unit, spec, args.seeds[0], False, key)[0]
        calib = errors_to_calibration(unit)
        rpy = np.rad2deg(np.asarray(quat_to_rpy(estimate(params, config, rec, calib, ex.use_mag))))[rec.t >= 10.0]
        r = [float(np.ptp(rpy[:, 0])), float(np.ptp(rpy[:, 1])), float(np.std(rpy[:, 0])), float(np.std(rpy[:, 1]))]
        rows[name] = r
        print(f"{name:22s} {r[0]:9.3f} {r[1]:9.3f} {r[2]:8.3f} {r[3]:8.3f}", flush=True)
        if name == "full":
            pp, tau = _complementary_floor(rec, calib)
            rows["complementary_floor"] = {"p2p_deg": pp, "tau_s": tau}
            print(f"{'  complementary floor':22s} {pp:9.3f} (best τ = {tau} s)", flush=True)
    return rows


def scan(args) -> list:
    spec = load_sensor_preset(args.sensor)
    base, config = load_filter(args.params)
    units = []
    for seed in args.seeds:
        key = jax.random.PRNGKey(seed)
        unit = draw_unit(spec, jax.random.fold_in(key, 0))
        units.append((simulate_experiments(unit, spec, seed, False, key),
                      paper_calibration(unit, spec, jax.random.fold_in(key, 1))))
    keys = list(PAPER_FIGURES)
    print(" ".join(f"{k[:10]:>10s}" for k in GRID), "|", " ".join(f"{k[:12]:>12s}" for k in keys), "(worst unit)")
    rows = []
    for vals in itertools.product(*GRID.values()):
        kv = dict(zip(GRID, vals))
        p = base.replace(**kv)
        per = [score(p, recs, cal, config) for recs, cal in units]
        worst = {k: max(s[k] for s in per) for k in keys}
        ok = all(worst[k] <= 2 / 3 * PAPER_FIGURES[k][2] for k in keys if k != "static_rollpitch_drift_deg")
        rows.append({"params": kv, "worst": worst, "margin_ok": ok})
        print(" ".join(f"{v:10.4g}" for v in vals), "|", " ".join(f"{worst[k]:12.3f}" for k in keys),
              "" if ok else "(margin)", flush=True)
    good = [r for r in rows if r["margin_ok"]]
    if good:
        best = min(good, key=lambda r: r["worst"]["static_rollpitch_drift_deg"])
        print("chosen:", best["params"], "static", round(best["worst"]["static_rollpitch_drift_deg"], 3))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--floor", action="store_true", help="error-term and complementary-filter floor of the static run")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2], help="units to scan on (default 1 2)")
    ap.add_argument("--sensor", default="nesl_ars", help="sensor preset (default nesl_ars)")
    ap.add_argument("--params", default=str(PAPER_PARAMS), help="base filter constants (default configs/paper_nesl.toml)")
    ap.add_argument("--json", default=None, metavar="OUT", help="write the rows as JSON")
    args = ap.parse_args(argv)
    rows = floor(args) if args.floor else scan(args)
    if args.json:
        from acs_jax.atomic import atomic_write

        with atomic_write(args.json) as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
