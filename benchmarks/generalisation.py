"""Generalisation (issue 15): every filter on every group of the corpus, side by side, one run.

Filters (the same inputs for all):

* ``ours default``  — ``configs/default.toml`` (9D; 6D: ``configs/default_6d.toml`` if it
  exists, else the same file with ``use_mag = false``), through :func:`acs_jax.filter.run`
  in fixed chunks;
* ``ours tuned_broad`` — ``configs/tuned_broad.toml`` (9D) and ``configs/tuned_broad_6d.toml`` (6D);
* ``VQF online`` (``vqf.VQF.updateBatch``) and ``VQF offline`` (``vqf.offlineVQF``), defaults;
* ``Fusion`` (``imufusion``: gain 0.5, rejection 10°, time-out 5 s, as benchmarks/broad_accuracy.py);
* ``Madgwick β 0.12`` (:mod:`acs_jax.tune.madgwick`).

Groups:

* **BROAD** (21 trials, 286 Hz, ``trials.json``): motion type (rotation, translation,
  combined) and each disturbance kind; then **decimated** to 143, 95 and 48 Hz
  (:func:`acs_jax.sim.decimate.decimate`, k = 2, 3, 6: block means, reference at the block
  centre), all trials and the same groups.
* **Rasteiro** (ABB robot, :mod:`acs_jax.io.rasteiro`; reference lag estimated per file,
  magnetometer sphere-fitted on the file itself): by unit and speed — ``slow`` is eV50p
  (150 mm/s), ``fast`` V_300 … V1500. Time stamps are bursty PC receive times, so every
  recording is resampled onto a uniform 100 Hz grid (:func:`acs_jax.sim.decimate.resample`)
  before any filter sees it (VQF, Fusion and Madgwick need one fixed period). Scored with
  :mod:`acs_jax.metrics_align` (constant body misalignment and earth heading offset
  fitted per trial on each filter's own output), since the robot frames are neither the
  IMU's nor magnetic north.
* **qmt full body** (``qmt_fullbody/``: 16 body-worn 6-axis units, 100 Hz walking; the
  reference is the vendor's own estimate in each segment's frame): 6D only, scored with the
  fitted misalignment as Rasteiro. No tuning and no default was chosen on it.
* **Simulated magnetic disturbances** (:mod:`acs_jax.sim`: the trajectory builder, the
  BMI088 + BMM150 sensor model with its magnetometer calibrated by the unit's true hard/soft
  iron, the dipole field of :func:`acs_jax.sim.hexapod.convert.dipole_field_uT`): dipoles
  passing by, sustained ferrous surroundings, a step change of the field direction, a magnet
  that becomes attached to the body; at 50, 100 and 300 Hz, ``--seeds`` trials each.
* **Simulated fast hand-moved sensor** (:mod:`acs_jax.sim.hand_motion`, since session 15):
  turns of 40–110° in 0.3–0.8 s about a centre 0.05–0.4 m away (gyro 99th percentile ≈ 7 rad/s,
  up to ≈ 11), in a clean field and in ferrous surroundings, at 40, 90, 107 and 125 Hz (the
  rates of the issue's unseen recordings), ``--seeds`` trials each.

Per group: mean over its trials of the 9D total, 9D heading and 6D inclination RMSE (deg;
BROAD metric over the evaluation mask), and the worst trial's 9D heading RMSE divided by
VQF online's on the same trial (issue 15's "no heading collapse": ≤ 2).

    python benchmarks/generalisation.py [--quick] [--seeds N] [--json OUT] [--only broad,decimated,rasteiro,qmt,sim]

Prints the tables (plain and markdown) and writes JSON (per-trial values).
Nothing is cached.
"""

from __future__ import annotations

import argparse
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

from benchmarks._common import machine, revision, write_json  # noqa: E402

METHODS = ("ours default", "ours tuned_broad", "VQF online", "VQF offline", "Fusion", "Madgwick b0.12")
CHUNK = 4096  # samples per compiled chunk of our filter (one compile per filter config)
Q_Z90 = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])


def data_root() -> Path:
    env = os.environ.get("ACS_JAX_DATA")
    return Path(env) if env else (ROOT.parent / "shared" / "data").resolve()


def _qmul(p, q):
    from acs_jax.io.quat_np import qmul

    return qmul(p, q)


# ============================================================================ filters
class Ours:
    """Our filter from a parameter file (9D) and its 6D counterpart."""

    def __init__(self, path9: Path, path6: Path | None):
        from acs_jax.filter.files import load_filter
        self.p9, self.c9 = load_filter(path9)
        self.c9 = self.c9.replace(use_mag=True)
        if path6 is not None and path6.exists():
            self.p6, self.c6 = load_filter(path6)
        else:
            self.p6, self.c6 = self.p9, self.c9
        self.c6 = self.c6.replace(use_mag=False)
        self.files = (str(path9.relative_to(ROOT)), str((path6 if path6 is not None and path6.exists() else path9).relative_to(ROOT)))

    def __call__(self, rec, use_mag):
        from acs_jax.filter import Quaternions, run

        p, c = (self.p9, self.c9) if use_mag else (self.p6, self.c6)
        if hasattr(c, "for_rate"):
            c = c.for_rate(rec.sample_rate)  # a schedule set in Hz, resolved for this recording
        n_pad = -(-rec.n // CHUNK) * CHUNK
        q = run(p, c, np_inputs(rec, n_pad), reducer=Quaternions(), chunk=CHUNK)
        return np.asarray(q, np.float64)[: rec.n]


def np_inputs(rec, length: int):
    """:class:`acs_jax.filter.Inputs` with NumPy float32 leaves, padded with invalid samples to
    ``length``: the filter's chunks are then slices of host arrays, and no small JAX op is
    compiled anew for every recording length (as with ``to_inputs``' device arrays)."""
    from acs_jax.filter import Inputs

    n, pad = rec.n, length - rec.n

    def p(a, fill=0.0):
        a = np.asarray(a, np.float32)
        return np.concatenate([a, np.full((pad,) + a.shape[1:], fill, np.float32)]) if pad else a

    dt = rec.dt
    mag = rec.mag if rec.mag is not None else np.zeros((n, 3))
    temp = rec.temp if rec.temp is not None else np.full(n, 25.0)
    return Inputs(gyr=p(rec.gyr), acc=p(rec.acc), mag=p(mag), temp=p(temp, 25.0), dt=p(dt, float(dt[-1])),
                  valid=np.concatenate([np.ones(n, bool), np.zeros(pad, bool)]))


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
    return _qmul(np.broadcast_to(Q_Z90, out.shape), out)  # NWU → ENU


def _bucket(n: int) -> int:
    b = 4096
    while b < n:
        b *= 2
    return b


def madgwick(rec, use_mag, beta=0.12):
    from acs_jax.tune.madgwick import MadgwickParams, madgwick_run

    p = MadgwickParams.from_values({"beta": beta}) if hasattr(MadgwickParams, "from_values") else MadgwickParams.default().replace(beta=beta)
    q = madgwick_run(p, np_inputs(rec, _bucket(rec.n)), use_mag=use_mag)  # padded: one compile per bucket
    return np.asarray(q, np.float64)[: rec.n]


def make_methods():
    cfg = ROOT / "configs"
    d6 = cfg / "default_6d.toml"
    return {
        "ours default": Ours(cfg / "default.toml", d6 if d6.exists() else None),
        "ours tuned_broad": Ours(cfg / "tuned_broad.toml", cfg / "tuned_broad_6d.toml"),
        "VQF online": vqf_online,
        "VQF offline": vqf_offline,
        "Fusion": fusion,
        "Madgwick b0.12": madgwick,
    }


# ============================================================================ corpus
def broad_trials(quick: bool):
    import glob

    from acs_jax.io.broad import load_broad

    d = data_root() / "broad"
    meta = json.loads((d / "trials.json").read_text())
    cats = {g["name"]: g["category"] for g in meta["groups"]}
    files = sorted(f for f in glob.glob(str(d / "*")) if f.endswith((".hdf5", ".mat")))
    recs, seen = [], set()
    for f in files:
        name = Path(f).stem
        gs = [g for g in meta["trials"].get(name, {}).get("groups", []) if cats.get(g) in ("motion", "disturbance")]
        if quick and set(gs) <= seen:  # --quick: only trials that add a group not yet covered
            continue
        seen |= set(gs)
        recs.append((load_broad(f), gs))
    return recs


def rasteiro_trials(quick: bool):
    from acs_jax.io.rasteiro import load_rasteiro, rasteiro_files
    from acs_jax.sim.decimate import resample

    out = []
    for f in rasteiro_files(data_root() / "rasteiro"):
        speed = f.parent.parent.name
        if quick and speed not in ("eV50p", "V1000"):
            continue
        rec = resample(load_rasteiro(f), 100.0)
        out.append((rec, [f"{f.stem}/{'slow' if speed == 'eV50p' else 'fast'}"]))
    return out


def qmt_trials(quick: bool):
    """qmt's full-body example (``qmt_fullbody/``, MIT, TU Berlin): 16 body-worn 6-axis units,
    100 s of walking and arm motion at 100 Hz, no magnetometer. The reference is each unit's
    ``quat``, the vendor's own estimate expressed in its segment's frame (a constant rotation
    away from the sensor frame, 108-156 deg here), so it is scored like Rasteiro, with the
    misalignment and heading offset fitted per trial (:mod:`acs_jax.metrics_align`). The
    first 3 s are not scored. 6-axis only: the 9D cells are NaN."""
    import scipy.io as sio

    from acs_jax.recording import Recording

    f = data_root() / "qmt_fullbody" / "full_body_example_data.mat"
    if not f.exists():
        print(f"qmt: {f} not found, skipped", flush=True)
        return []
    d = sio.loadmat(f, squeeze_me=True, struct_as_record=False)
    t = np.asarray(d["t"], np.float64) - float(d["t"][0])
    names = [k for k in d if not k.startswith("__") and k != "t"]
    out = []
    for k in names[:4] if quick else names:
        s = d[k]
        rec = Recording(t=t, gyr=np.asarray(s.gyr, np.float64), acc=np.asarray(s.acc, np.float64),
                        quat_ref=np.asarray(s.quat, np.float64), eval_mask=t > 3.0, name=f"qmt/{k}", frame="enu",
                        source=str(f))
        out.append((rec, ["qmt full body/100Hz"]))
    return out


# ---------------------------------------------------------------------------- simulated disturbances
from acs_jax.sim.disturbances import (  # noqa: E402  (moved to the library; the tuner simulates other seeds)
    SCENARIOS, SIM_FIELD, SIM_HZ, dipole_field_uT, disturbance_recordings, sim_ideal)


def sim_trials(quick: bool, seeds: int, seconds: float = 60.0):
    """The benchmark's simulated trials: seeds 0 … ``seeds`` − 1 (only 0 with ``quick``): the
    magnetic disturbances at 50/100/300 Hz, and the fast hand-moved sensor
    (:mod:`acs_jax.sim.hand_motion`) at the issue's unseen rates, 40/90/107/125 Hz."""
    from acs_jax.sim.hand_motion import HAND_RATES, hand_recordings

    seeds = range(1 if quick else seeds)
    return disturbance_recordings(seeds, (50.0, 100.0, 300.0), seconds) + hand_recordings(seeds, HAND_RATES, seconds)


# ============================================================================ scoring
def score(q, rec, use_mag, align: bool):
    from acs_jax.metrics_align import aligned_rmse, broad_rmse_np

    q = np.asarray(q, np.float64)
    if not np.all(np.isfinite(q)):
        return {"total": float("nan"), "heading": float("nan"), "inclination": float("nan")}
    if align:
        return aligned_rmse(q, rec.quat_ref, rec.eval_mask)
    return broad_rmse_np(q, rec.quat_ref, rec.eval_mask)


def evaluate(trials, methods, align: bool, per_trial: dict, timings: dict, tag: str):
    """Run every method (9D and 6D) on every trial; fills ``per_trial[name][method]``."""
    for rec, _ in trials:
        per_trial.setdefault(rec.name, {})
    for mname, fn in methods.items():
        t0 = time.perf_counter()
        for rec, _ in trials:
            row = {}
            for use_mag in (True, False):
                if use_mag and rec.mag is None:  # a 6-axis recording: no 9D cell
                    row["9D"] = {"total": float("nan"), "heading": float("nan"), "inclination": float("nan")}
                    continue
                try:
                    m = score(fn(rec, use_mag), rec, use_mag, align)
                except Exception as e:  # a peer failing on one file must not end the run
                    m = {"total": float("nan"), "heading": float("nan"), "inclination": float("nan"),
                         "error": f"{type(e).__name__}: {e}"}
                row["9D" if use_mag else "6D"] = m
            per_trial[rec.name][mname] = row
        dt = time.perf_counter() - t0
        timings.setdefault(tag, {})[mname] = dt
        print(f"  {tag:10s} {mname:18s} {len(trials):3d} trials  {dt:7.1f} s", flush=True)


def summarise(groups: dict[str, list[str]], per_trial: dict) -> dict:
    out = {}
    for g, names in groups.items():
        row = {"trials": len(names)}
        for mname in METHODS:
            vals = [per_trial[n][mname] for n in names if mname in per_trial.get(n, {})]
            if not vals:
                continue
            t9 = [v["9D"]["total"] for v in vals]
            h9 = [v["9D"]["heading"] for v in vals]
            i6 = [v["6D"]["inclination"] for v in vals]
            ratio = [per_trial[n][mname]["9D"]["heading"] / per_trial[n]["VQF online"]["9D"]["heading"]
                     for n in names if "VQF online" in per_trial[n]]
            worst = int(np.nanargmax(h9)) if np.any(np.isfinite(h9)) else 0
            row[mname] = {"9D_total": float(np.mean(t9)), "9D_heading": float(np.mean(h9)),
                          "6D_inclination": float(np.mean(i6)),
                          "worst_heading_ratio_vqf": float(np.nanmax(ratio)) if ratio else float("nan"),
                          "worst_heading_trial": names[worst], "worst_heading": float(h9[worst])}
        out[g] = row
    return out


SHORT = {"ours default": "ours def", "ours tuned_broad": "ours tuned", "VQF online": "VQF on", "VQF offline": "VQF off",
         "Fusion": "Fusion", "Madgwick b0.12": "Madg .12"}
METRICS = (("9D_total", "9D total RMSE (deg)"), ("9D_heading", "9D heading RMSE (deg)"),
           ("6D_inclination", "6D inclination RMSE (deg)"),
           ("worst_heading_ratio_vqf", "worst trial's 9D heading RMSE / VQF online's (<= 2: no collapse)"))


def tables(summary: dict, markdown: bool) -> str:
    lines = []
    for key, title in METRICS:
        if markdown:
            lines += [f"**{title}**", "", "| group | n | " + " | ".join(SHORT[m] for m in METHODS) + " |",
                      "|---|---:|" + "---:|" * len(METHODS)]
        else:
            lines += [title, f"{'group':38s} {'n':>3s} " + " ".join(f"{SHORT[m]:>10s}" for m in METHODS)]
        for g, row in summary.items():
            vals = [row.get(m, {}).get(key, float("nan")) for m in METHODS]
            if markdown:
                lines.append(f"| {g} | {row['trials']} | " + " | ".join(f"{v:.2f}" if np.isfinite(v) else "–" for v in vals) + " |")
            else:
                lines.append(f"{g:38s} {row['trials']:3d} " + " ".join(f"{v:10.2f}" for v in vals))
        lines.append("")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="one BROAD trial per group, Rasteiro eV50p and V1000 only, one seed per simulated scenario")
    ap.add_argument("--seeds", type=int, default=3, help="simulated trials per scenario and rate (default 3)")
    ap.add_argument("--only", default="broad,decimated,rasteiro,qmt,sim", help="comma-separated parts to run")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "results" / "generalisation.json"))
    args = ap.parse_args(argv)
    parts = set(args.only.split(","))
    t_start = time.perf_counter()
    methods = make_methods()
    per_trial: dict = {}
    groups: dict[str, list[str]] = {}
    timings: dict = {}

    if parts & {"broad", "decimated"}:
        from acs_jax.sim.decimate import decimate

        trials = broad_trials(args.quick)
        print(f"BROAD: {len(trials)} trials", flush=True)
        rates = ([1] if "broad" in parts else []) + ([2, 3, 6] if "decimated" in parts else [])
        for k in rates:
            tk = [(decimate(r, k), gs) for r, gs in trials]
            tag = "broad" if k == 1 else f"broad/{286 / k:.0f}Hz"
            evaluate(tk, methods, False, per_trial, timings, tag)
            sfx = "" if k == 1 else f" @{286 / k:.0f}Hz"
            groups[f"BROAD all{sfx}"] = [r.name for r, _ in tk]
            for r, gs in tk:
                for g in gs:
                    groups.setdefault(f"BROAD {g}{sfx}", []).append(r.name)
    if "rasteiro" in parts:
        trials = rasteiro_trials(args.quick)
        print(f"Rasteiro: {len(trials)} trials", flush=True)
        evaluate(trials, methods, True, per_trial, timings, "rasteiro")
        for r, gs in trials:
            groups.setdefault(f"Rasteiro {gs[0]}", []).append(r.name)
    if "qmt" in parts:
        trials = qmt_trials(args.quick)
        print(f"qmt full body: {len(trials)} trials", flush=True)
        if trials:
            evaluate(trials, methods, True, per_trial, timings, "qmt")
        for r, gs in trials:
            groups.setdefault(gs[0], []).append(r.name)
    if "sim" in parts:
        trials = sim_trials(args.quick, args.seeds)
        print(f"simulated: {len(trials)} trials", flush=True)
        evaluate(trials, methods, False, per_trial, timings, "sim")
        for r, gs in trials:
            groups.setdefault(gs[0], []).append(r.name)

    summary = summarise(groups, per_trial)
    print()
    print(tables(summary, markdown=False))
    md = tables(summary, markdown=True)
    seconds = time.perf_counter() - t_start
    print(f"total {seconds:.0f} s")
    out = {
        "benchmark": "generalisation", "commit": revision(),
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "machine": machine(), "platform": platform.platform(),
        "command": "python benchmarks/generalisation.py " + " ".join(argv if argv is not None else sys.argv[1:]),
        "methods": {k: (v.files if isinstance(v, Ours) else k) for k, v in methods.items()},
        "seconds": seconds, "timings_s": timings,
        "groups": {g: names for g, names in groups.items()},
        "summary": summary, "per_trial": per_trial, "markdown": md,
    }
    write_json(args.json, out)
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
