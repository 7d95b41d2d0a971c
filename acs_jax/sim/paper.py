"""Reproducing the paper's verification experiments (docs/PAPER.md §6) in simulation.

:func:`reproduce` simulates one NESL-ARS unit (drawn from the preset's spread), records the
five experiments with it, corrects the readings with a calibration — by default the paper's
own procedures run on that unit (:func:`~acs_jax.sim.calibration_procedures.paper_calibration`:
a simulated six-position test for the accelerometer and a ±100 °/s rate table for the gyro,
fitted as the paper did); ``calibrate=true_calibration`` uses the unit's *true* error
parameters instead — runs the attitude filter (by default with ``configs/paper_nesl.toml``,
the filter constants for the paper's unit) and reads off the paper's figures:

================================ ==============================================================
key                              definition (all in degrees)
================================ ==============================================================
static_rollpitch_drift_deg       max of the peak-to-peak estimated roll and pitch (every 50 Hz
                                 output sample) over the static run after the first 10 s
                                 (start-up: 3 s settling + alignment, then convergence), no
                                 magnetometer
roll_step_error_deg              max |roll error| while holding the −30° step
pitch_step_error_deg             max |pitch error| while holding the −10°, +10° and 0° steps
centripetal_max_error_deg        max inclination (tilt) error from the start of the spin-up to
                                 the end (30° roll, 60 °/s, 15 cm off-axis)
yaw_plus90_error_deg             mean |turn-angle error| while holding +90°
yaw_minus90_error_deg            mean |turn-angle error| while holding −90°
================================ ==============================================================

Further static figures (not pass criteria): ``static_rollpitch_max_dev_deg``, the largest
|deviation from the run's mean| (a "±" reading of "within 0.3°"), and
``static_rollpitch_drift_1s_deg``, the peak-to-peak of 1-s means (slow drift without the
sample-to-sample noise).

Yaw is compared as the turn angle from the initial heading (the filter's north is magnetic
north, the truth's is geographic north: they differ by the declination).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import jax
import numpy as np

from acs_jax.atomic import atomic_path, atomic_write
from acs_jax.calibration.model import Calibration
from acs_jax.config import CONFIG_DIR
from acs_jax.filter.files import load_filter
from acs_jax.filter import FilterConfig, Quaternions, run, to_inputs
from acs_jax.metrics import error_angles
from acs_jax.recording import Recording
from acs_jax.rotation import quat_to_rpy
from acs_jax.sim.scenarios import get_scenario
from acs_jax.sim.sensor_spec import SensorSpec, load_sensor_preset
from acs_jax.sim.sensors import SensorErrors, corrupt, draw_unit, errors_to_calibration

__all__ = ["PAPER_FIGURES", "EXPERIMENTS", "PAPER_PARAMS", "reproduce", "simulate_experiments", "estimate", "score", "true_calibration", "calibration_residuals",
           "summary_markdown"]

# filter constants for the paper's unit (see the file's header and docs/SIMULATION.md)
PAPER_PARAMS = CONFIG_DIR / "paper_nesl.toml"

# key -> (paper's figure, how the paper states it, our pass criterion value)
PAPER_FIGURES = {
    "static_rollpitch_drift_deg": (0.3, "roll/pitch stable within ~0.3°", 0.3),
    "roll_step_error_deg": (1.5, "reaches −30° within 1.5°", 1.5),
    "pitch_step_error_deg": (None, "tracks each 10° step closely (no figure; we require ≤ 1.5°)", 1.5),
    "centripetal_max_error_deg": (None, "output stays stable (no figure; we require ≤ 1.5°)", 1.5),
    "yaw_plus90_error_deg": (1.2, "mean error 1.2° at +90°", 1.2),
    "yaw_minus90_error_deg": (1.4, "mean error 1.4° at −90°", 1.4),
}


@dataclass(frozen=True)
class Experiment:
    key: str
    scenario: str
    seconds: float
    quick_seconds: float
    use_mag: bool
    quick_options: dict = field(default_factory=dict)


EXPERIMENTS = (
    Experiment("static", "paper_static", 1100.0, 60.0, False),
    Experiment("roll_step", "paper_roll_step", 60.0, 30.0, True),
    Experiment("pitch_steps", "paper_pitch_steps", 80.0, 45.0, True, {"hold_s": 10.0}),
    Experiment("centripetal", "paper_centripetal", 90.0, 45.0, True),
    Experiment("yaw", "paper_yaw", 110.0, 60.0, True, {"hold_s": 10.0}),
)

# calibrate(errors, spec, key) -> Calibration
CalibrateFn = Callable[[SensorErrors, SensorSpec, jax.Array], Calibration]


def true_calibration(errors: SensorErrors, spec: SensorSpec, key) -> Calibration:
    """``calibrate=`` for an ideal calibration: the unit's true deterministic errors."""
    return errors_to_calibration(errors)


def calibration_residuals(est: Calibration, truth: Calibration, gravity: float = 9.81) -> dict:
    """How far an estimated calibration is from the unit's true one (largest |error| per block).

    ``acc_M``/``gyr_M``: max |M̂ − M| (dimensionless); ``acc_b_mg``: max |b̂ − b| in mg and
    ``acc_b_tilt_deg`` the tilt it implies at rest (atan(Δb/g)); ``gyr_b_dps``: max |b̂ − b| in °/s;
    ``mag_b_xy_uT``: max |b̂ − b| of the horizontal hard-iron offsets, µT (the two-axis compass
    calibration's centre also absorbs the cross-axis leak of the vertical field, so it is not 0
    even for a perfect fit). The temperature terms are not fitted by the paper's procedures
    and not compared."""
    def mx(a, b):
        return float(np.max(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))

    db = mx(est.acc_b, truth.acc_b)
    return {
        "acc_M_max_abs_error": mx(est.acc_M, truth.acc_M),
        "acc_b_max_abs_error_mg": db / gravity * 1e3,
        "acc_b_tilt_deg": float(np.rad2deg(np.arctan2(db, gravity))),
        "gyr_M_max_abs_error": mx(est.gyr_M, truth.gyr_M),
        "gyr_b_max_abs_error_dps": float(np.rad2deg(mx(est.gyr_b, truth.gyr_b))),
        "mag_b_xy_max_abs_error_uT": mx(est.mag_b[:2], truth.mag_b[:2]),
    }


def _sec(rec: Recording, name: str) -> tuple[int, int]:
    for s, a, b in rec.extras["sections"]:
        if s == name:
            return int(a), int(b)
    raise KeyError(f"{rec.name}: no section {name!r}")


def _wrap_deg(a):
    return (np.asarray(a) + 180.0) % 360.0 - 180.0


def _metrics(key: str, rec: Recording, q_est: np.ndarray) -> tuple[dict, dict]:
    """(summary entries, per-sample series for plotting) of one experiment."""
    rpy_e = np.rad2deg(np.asarray(quat_to_rpy(q_est.astype(np.float32)), np.float64))
    rpy_t = np.rad2deg(np.asarray(quat_to_rpy(rec.quat_ref.astype(np.float32)), np.float64))
    _, _, incl = error_angles(q_est.astype(np.float32), rec.quat_ref.astype(np.float32))
    incl = np.rad2deg(np.asarray(incl))
    err = _wrap_deg(rpy_e - rpy_t)
    t = rec.t
    out: dict[str, float] = {}
    a0, b0 = _sec(rec, "initial") if key != "static" else (0, 0)
    if key != "static":
        # yaw as turn angle relative to the end of the initial rest
        k0 = slice(max(a0, b0 - int(2 * rec.sample_rate)), b0)
        ye = _wrap_deg(rpy_e[:, 2] - np.mean(rpy_e[k0, 2]))
        yt = _wrap_deg(rpy_t[:, 2] - np.mean(rpy_t[k0, 2]))
        err[:, 2] = _wrap_deg(ye - yt)
        rpy_e = rpy_e.copy()
        rpy_e[:, 2], rpy_t = ye, np.column_stack([rpy_t[:, :2], yt])
    if key == "static":
        m = t >= 10.0
        pp_r = float(np.ptp(rpy_e[m, 0]))
        pp_p = float(np.ptp(rpy_e[m, 1]))
        out["static_rollpitch_drift_deg"] = max(pp_r, pp_p)
        # two readings of "stable within x°" that the paper may have meant (further figures only):
        # the largest deviation from the run's mean, and the peak-to-peak of the 1-s means
        rp = rpy_e[m, :2]
        out["static_rollpitch_max_dev_deg"] = float(np.max(np.abs(rp - rp.mean(0))))
        k = max(int(round(rec.sample_rate)), 1)
        nb = rp.shape[0] // k
        out["static_rollpitch_drift_1s_deg"] = float(np.max(np.ptp(rp[:nb * k].reshape(nb, k, 2).mean(1), axis=0)))
        out["static_roll_p2p_deg"] = pp_r
        out["static_pitch_p2p_deg"] = pp_p
        out["static_roll_offset_deg"] = float(np.mean(err[m, 0]))
        out["static_pitch_offset_deg"] = float(np.mean(err[m, 1]))
        out["static_yaw_drift_deg"] = float(np.ptp(rpy_e[m, 2]))
    elif key == "roll_step":
        a, b = _sec(rec, "step")
        out["roll_step_error_deg"] = float(np.max(np.abs(err[a:b, 0])))
        out["roll_step_max_error_run_deg"] = float(np.max(np.abs(err[b0:, 0])))
    elif key == "pitch_steps":
        vals = [np.max(np.abs(err[slice(*_sec(rec, s)), 1])) for s in ("step_-10", "step_+10", "step_+0")]
        out["pitch_step_error_deg"] = float(max(vals))
        out["pitch_step_max_error_run_deg"] = float(np.max(np.abs(err[b0:, 1])))
    elif key == "centripetal":
        a = _sec(rec, "rolled")[1]
        out["centripetal_max_error_deg"] = float(np.max(incl[a:]))
        r0, r1 = _sec(rec, "rotation")
        out["centripetal_mean_error_deg"] = float(np.mean(incl[r0:r1]))
    elif key == "yaw":
        for s, k in (("plus90", "yaw_plus90_error_deg"), ("minus90", "yaw_minus90_error_deg")):
            a, b = _sec(rec, s)
            out[k] = float(np.mean(np.abs(err[a:b, 2])))
    series = {"t": t, "est": rpy_e, "true": rpy_t, "err": err, "incl": incl}
    return out, series


def _figure(path: Path, title: str, s: dict, show_yaw: bool = True) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    names = ("roll", "pitch", "yaw" if show_yaw else "yaw (gyro only)")
    for i, (nm, c) in enumerate(zip(names, ("C0", "C1", "C2"))):
        ax[0].plot(s["t"], s["est"][:, i], c, lw=1.2, label=f"{nm} (filter)")
        ax[0].plot(s["t"], s["true"][:, i], c, lw=0.8, ls="--", label=f"{nm} (truth)")
        ax[1].plot(s["t"], s["err"][:, i], c, lw=1.0, label=f"{nm} error")
    ax[1].plot(s["t"], s["incl"], "k", lw=0.8, label="tilt error")
    ax[0].set_ylabel("attitude [deg]")
    ax[1].set_ylabel("error [deg]")
    ax[1].set_xlabel("time [s]")
    ax[0].set_title(title)
    ax[0].legend(fontsize=7, ncol=3, loc="best")
    ax[1].legend(fontsize=7, ncol=4, loc="best")
    for a in ax:
        a.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def summary_markdown(summary: dict) -> str:
    """The side-by-side table (ours vs the paper) as Markdown."""
    lines = [
        "# Paper experiments in simulation (docs/PAPER.md §6)",
        "",
        f"Sensor preset `{summary['sensor']}`, seed {summary['seed']}, "
        f"{'quick' if summary['quick'] else 'full-length'} runs, calibration: {summary['calibration']['method']}, "
        f"filter parameters: `{summary['filter_params']}`.",
        "",
        "| experiment | ours [deg] | paper | criterion | pass |",
        "|---|---:|---|---:|:---:|",
    ]
    for k, (fig, text, crit) in PAPER_FIGURES.items():
        v = summary.get(k)
        ok = summary["pass"].get(k)
        lines.append(f"| `{k}` | {v:.3f} | {text} | ≤ {crit} | {'yes' if ok else '**NO**'} |")
    extra = [k for k in summary if k.endswith("_deg") and k not in PAPER_FIGURES]
    if extra:
        lines += ["", "Further figures (degrees):", ""]
        lines += [f"- `{k}`: {summary[k]:.3f}" for k in extra]
    c = summary["calibration"]
    if "acc_M_max_abs_error" in c:
        lines += ["", "Calibration residuals (estimated − true, largest over the axes): "
                  f"accelerometer M {c['acc_M_max_abs_error']:.4f}, bias {c['acc_b_max_abs_error_mg']:.2f} mg "
                  f"(≙ {c['acc_b_tilt_deg']:.3f}° tilt); gyro M {c['gyr_M_max_abs_error']:.4f}, "
                  f"bias {c['gyr_b_max_abs_error_dps']:.3f} °/s; magnetometer x/y offset {c['mag_b_xy_max_abs_error_uT']:.2f} µT."]
    lines += ["", f"Wall time {summary['wall_s']:.1f} s.", ""]
    return "\n".join(lines)


def simulate_experiments(unit: SensorErrors, spec: SensorSpec, seed: int, quick: bool, key) -> list:
    """``[(Experiment, Recording)]``: the five experiments recorded with ``unit`` (noise from
    ``fold_in(key, 100 + i)``; the static run without magnetometer)."""
    out = []
    for i, ex in enumerate(EXPERIMENTS):
        sc = get_scenario(ex.scenario)
        opts = {"sim_hz": spec.sim_rate_hz, **(ex.quick_options if quick else {})}
        ideal = sc.make(ex.quick_seconds if quick else ex.seconds, seed, **opts)
        rec = corrupt(unit, ideal, jax.random.fold_in(key, 100 + i))
        out.append((ex, rec if ex.use_mag else rec.without_mag()))
    return out


def estimate(params, config: FilterConfig, rec: Recording, calib: Calibration, use_mag: bool | None = None) -> np.ndarray:
    """The filter's quaternions (N, 4) for one recording (:func:`acs_jax.filter.run`: fixed
    chunk shapes, so runs of any length share one compile). ``use_mag`` (None: the config's)
    is also off when the recording has no magnetometer; a schedule in Hz is resolved for
    the recording's rate."""
    mag = config.use_mag if use_mag is None else use_mag
    cfg = config.for_dt(rec.dt).replace(use_mag=bool(mag and rec.has_mag))
    return np.asarray(run(params, cfg, to_inputs(rec), calib, reducer=Quaternions()))[:rec.n]


def score(params, recs: list, calib: Calibration, config: FilterConfig | None = None) -> dict:
    """All summary figures of :func:`_metrics` for ``recs`` (from :func:`simulate_experiments`)."""
    config = FilterConfig() if config is None else config
    out: dict = {}
    for ex, rec in recs:
        out.update(_metrics(ex.key, rec, estimate(params, config, rec, calib, ex.use_mag))[0])
    return out


def reproduce(out_dir: str | Path, seed: int = 0, quick: bool = False, sensor: str | SensorSpec = "nesl_ars",
              params_path: str | Path | None = None, calibrate: CalibrateFn | None = None,
              progress: bool = True) -> dict:
    """Run the five experiments; write figures, ``summary.json`` and ``summary.md`` to ``out_dir``.

    ``calibrate(errors, spec, key) -> Calibration`` estimates the unit's calibration; the
    default is :func:`~acs_jax.sim.calibration_procedures.paper_calibration` (the paper's
    six-position and rate-table tests simulated with that unit and fitted), and
    :func:`true_calibration` uses the true errors. ``params_path`` defaults to
    :data:`PAPER_PARAMS` for the ``nesl_ars`` preset and to ``configs/default.toml`` for any
    other sensor. Returns the summary dict.
    """
    from tqdm import tqdm

    t_start = time.time()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    spec = sensor if isinstance(sensor, SensorSpec) else load_sensor_preset(sensor)
    if params_path is None:  # the paper's constants are for the paper's unit only
        params_path = PAPER_PARAMS if spec.name == "nesl_ars" else CONFIG_DIR / "default.toml"
    params_path = Path(params_path)
    params, config = load_filter(params_path)
    key = jax.random.PRNGKey(seed)
    unit = draw_unit(spec, jax.random.fold_in(key, 0))
    if calibrate is None:
        from acs_jax.sim.calibration_procedures import paper_calibration as calibrate
    calib = calibrate(unit, spec, jax.random.fold_in(key, 1))
    method = {"paper_calibration":
              "paper's procedures (simulated six-position test, rate table and two-axis compass, fitted)",
              "true_calibration": "true error parameters of the unit"}.get(
        getattr(calibrate, "__name__", ""), getattr(calibrate, "__name__", "custom"))
    cal_info = {"method": method, **calibration_residuals(calib, errors_to_calibration(unit), float(params.value("gravity")))}
    summary: dict = {}
    figures = []
    recs = simulate_experiments(unit, spec, seed, quick, key)
    for ex, rec in tqdm(recs, desc="reproduce-paper", disable=not progress, file=None):
        vals, series = _metrics(ex.key, rec, estimate(params, config, rec, calib, ex.use_mag))
        summary.update(vals)
        fig = out_dir / f"{ex.key}.png"
        _figure(fig, f"{ex.scenario} ({spec.name}, {'quick' if quick else 'full'})", series, ex.use_mag)
        figures.append(fig.name)
    summary["pass"] = {k: bool(summary[k] <= crit) for k, (_, _, crit) in PAPER_FIGURES.items()}
    summary["paper"] = {k: {"figure_deg": f, "statement": s, "criterion_deg": c}
                        for k, (f, s, c) in PAPER_FIGURES.items()}
    summary.update({
        "sensor": spec.name, "seed": int(seed), "quick": bool(quick), "figures": figures,
        "calibration": cal_info,
        "filter_params": str(params_path), "wall_s": time.time() - t_start,
    })
    with atomic_write(out_dir / "summary.json") as f:
        json.dump(summary, f, indent=2)
    with atomic_write(out_dir / "summary.md") as f:
        f.write(summary_markdown(summary))
    return summary
