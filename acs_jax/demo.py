"""The whole story on simulated data, as functions: simulate → calibrate → tune → evaluate →
export → report (``acs-jax demo``, :mod:`acs_jax.cli.demo`).

1. :func:`simulate` — the MJX hexapod (:mod:`acs_jax.sim.hexapod`) walks; one batched run
   gives the training and the fresh evaluation robots (one XLA compile), and one unit of the
   paper's IMU (``nesl_ars`` preset, errors drawn once) sees every walk
   (:func:`acs_jax.sim.sensors.corrupt`).
2. :func:`calibrate` — the paper's six-position (accelerometer, eq. 1) and rate-table (gyro,
   eq. 2) tests simulated with that same unit and fitted
   (:func:`acs_jax.sim.calibration_procedures.paper_calibration`); fitted vs true parameters.
3. :func:`tune` — Adam on the differentiable filter over two thirds of the training walks
   (:mod:`acs_jax.tune`), loss = mean per-recording RMSE of the total error angle (Huber) plus
   a pull towards the defaults; the step kept is the one best on the other third (step 0, the
   defaults, included).
4. :func:`evaluate` — BROAD metric (:func:`acs_jax.metrics.broad_rmse`) of default and tuned
   parameters, and of Madgwick's filter (β = 0.1 rad/s) as a baseline, on the training and
   the fresh walks.
5. :func:`export` — C99 firmware (:mod:`acs_jax.export`), built for the host and run through
   ctypes on an evaluation walk: the largest angle between the C and JAX attitudes.
6. :func:`report` — figures + ``index.md`` and a Foxglove MCAP (:func:`acs_jax.report.report_bundle`).

Steps whose capability is missing from this build (no ``acs_jax.tune``, no
``acs_jax.export``, no C compiler) raise :class:`Unavailable`; :func:`run_demo` reports that
plainly and goes on. Every number lands in ``summary.json``.
"""

from __future__ import annotations

import importlib
import json
import os
import resource
import shutil
import time
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from acs_jax.atomic import atomic_write
from acs_jax.recording import Recording

__all__ = ["Sizes", "SIZES", "Unavailable", "simulate", "calibrate", "tune", "evaluate", "export", "report",
           "run_demo", "calibration_table", "quat_angle"]

METRICS = ("total", "heading", "inclination")


class Unavailable(RuntimeError):
    """A capability this build lacks (a module not installed, no C compiler): the step is skipped."""


@dataclass(frozen=True)
class Sizes:
    """How much to simulate and tune. ``seconds`` per walk at 100 Hz; ``seg_len`` samples per
    tuning segment (the walk is padded to a multiple of it)."""

    n_train: int
    n_eval: int
    seconds: float
    tune_steps: int
    seg_len: int
    calib_hold_s: float


SIZES = {
    "full": Sizes(n_train=6, n_eval=2, seconds=20.0, tune_steps=40, seg_len=512, calib_hold_s=10.0),
    "quick": Sizes(n_train=2, n_eval=1, seconds=8.0, tune_steps=10, seg_len=256, calib_hold_s=4.0),
}

def filter_config():
    """The filter's structure for the demo: the default :class:`~acs_jax.filter.config.FilterConfig` (9D)."""
    from acs_jax.filter.config import FilterConfig

    return FilterConfig(use_mag=True)


C_TOL_DEG = 0.01  # the C firmware must equal the JAX filter to this angle (deg)
START_S = 1.0  # s: the simulated robots stand still this long before walking (alignment time)

# the filter parameters the demo tunes (the rest keep their defaults)
FREE = ("gyr_noise", "acc_noise", "acc_lp_earth_hz", "acc_gate_threshold", "acc_gate_gain", "mag_noise",
        "bias_noise", "bias_rest_noise", "bias_motion_gain")


def _optional(module: str, what: str):
    """Import ``module`` or raise :class:`Unavailable` naming ``what`` (only for the module itself
    or a submodule of it missing; other import errors are real bugs and propagate)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name and (module == e.name or module.startswith(e.name + ".") or e.name.startswith(module)):
            raise Unavailable(f"{what} not available in this build (no module {e.name})") from None
        raise


# ------------------------------------------------------------------ 1. simulate
def simulate(sizes: Sizes, seed: int = 0):
    """Training and evaluation walks seen by one simulated unit of the paper's IMU.

    Returns ``(train, evaluation, errors, spec)``: lists of :class:`Recording` (body→ENU truth
    in ``quat_ref``; ``eval_mask`` = after the :data:`START_S` standing start), the unit's
    true errors and the sensor spec.
    """
    import jax

    from acs_jax.sim.hexapod.simulate import simulate_batch
    from acs_jax.sim.sensors import corrupt, draw_unit, load_sensor_preset

    n = sizes.n_train + sizes.n_eval
    # declination 0: the truth's north is magnetic north, the filter's (it has no declination input)
    ideal = simulate_batch(n, sizes.seconds, seed, rate_hz=100.0, gait="mixed", name="walk", declination_deg=0.0)
    spec = load_sensor_preset("nesl_ars")
    k_unit, k_noise = jax.random.split(jax.random.PRNGKey(seed))
    errors = draw_unit(spec, k_unit)
    keys = jax.random.split(k_noise, n)
    recs = []
    for i, (m, k) in enumerate(zip(ideal, keys)):
        r = corrupt(errors, m, k)  # at the unit's output rate (nesl_ars: the paper's 50 Hz)
        tag = f"train_{i}" if i < sizes.n_train else f"eval_{i - sizes.n_train}"
        # judged after the standing start, where every filter aligns (its first samples precede
        # any alignment and would dominate an RMSE over a short walk)
        mask = r.t >= START_S
        if r.eval_mask is not None:
            mask &= np.asarray(r.eval_mask, bool)
        recs.append(Recording(t=r.t, gyr=r.gyr, acc=r.acc, mag=r.mag, temp=r.temp, quat_ref=r.quat_ref,
                              eval_mask=mask, name=f"hexapod_{tag}", frame=r.frame, source=r.source,
                              extras=r.extras))
    return recs[:sizes.n_train], recs[sizes.n_train:], errors, spec


# ------------------------------------------------------------------ 2. calibrate
def calibration_table(fit, truth) -> list[dict]:
    """Fitted vs true accelerometer/gyro/magnetometer biases and scale factors (diag of M) and the largest
    misalignment (off-diagonal of M) error, per axis; biases in m/s², °/s and µT."""
    rows = []
    for sensor, unit, k in (("acc", "m/s²", 1.0), ("gyr", "°/s", 180.0 / np.pi), ("mag", "µT", 1.0)):
        Mf, Mt = np.asarray(getattr(fit, f"{sensor}_M"), float), np.asarray(getattr(truth, f"{sensor}_M"), float)
        bf, bt = np.asarray(getattr(fit, f"{sensor}_b"), float), np.asarray(getattr(truth, f"{sensor}_b"), float)
        for ax in range(3):
            rows.append({"param": f"{sensor} bias {'xyz'[ax]} [{unit}]", "fitted": float(bf[ax] * k), "true": float(bt[ax] * k)})
        for ax in range(3):
            rows.append({"param": f"{sensor} scale {'xyz'[ax]} [-]", "fitted": float(Mf[ax, ax]), "true": float(Mt[ax, ax])})
        off = ~np.eye(3, dtype=bool)
        rows.append({"param": f"{sensor} misalignment, largest error [-]", "fitted": float(np.abs(Mf - Mt)[off].max()),
                     "true": 0.0})
    return rows


def calibrate(errors, spec, out_dir: Path, seed: int = 0, hold_s: float = 10.0):
    """Simulated six-position + rate-table sessions of the unit, fitted; writes ``calib.toml``.

    Returns ``(calibration, info)`` with the fitted-vs-true table in ``info["table"]``.
    """
    import jax

    import jax.numpy as jnp

    from acs_jax.calibration.io import save_calibration
    from acs_jax.calibration.magnetometer import ellipsoid_fit
    from acs_jax.sim.calibration_procedures import paper_calibration
    from acs_jax.sim.scenarios import get_scenario
    from acs_jax.sim.sensors import corrupt, errors_to_calibration

    k_paper, k_mag = jax.random.split(jax.random.PRNGKey(seed + 1000))
    with warnings.catch_warnings():  # the fits ask for float64 where JAX runs float32: not news to a user
        warnings.filterwarnings("ignore", message="Explicitly requested dtype")
        calib = paper_calibration(errors, spec, k_paper, seconds_per_face=hold_s)
        # the magnetometer: the paper compensates distortion in the filter only; an ellipsoid fit
        # (hard + soft iron) on a rate-table session's readings (three full turns) removes the
        # unit's offsets, which would otherwise bias the heading by tens of degrees
        session = corrupt(errors, get_scenario("rate_table").make(None, 0, sim_hz=spec.sim_rate_hz), k_mag)
        mag_fit = ellipsoid_fit(session.mag, base=calib, dtype=jnp.float32, source="simulated rate-table session")
        calib = mag_fit.calibration
    path = out_dir / "calib.toml"
    save_calibration(path, calib, report=[mag_fit, {"demo": {"procedure": "simulated six-position + rate table "
                                                             "(+ magnetometer ellipsoid fit)", "unit": spec.name}}])
    table = calibration_table(calib, errors_to_calibration(errors))
    return calib, {"path": str(path.resolve()), "table": table}


# ------------------------------------------------------------------ 3. tune
PRIOR_WEIGHT = 1e-3  # λ of the pull towards the defaults, λ Σ (θ − θ₀)² on the raw values (as benchmarks/corpus_tuning.py)


def split_walks(train: list[Recording]) -> tuple[list[Recording], list[Recording]]:
    """The training walks split into the walks the fit descends on and the validation walks
    that choose the kept step: every third walk (at least one, and at least one left to fit)."""
    if len(train) < 2:
        return list(train), []
    val = [r for i, r in enumerate(train) if i % 3 == 2] or [train[-1]]
    fit = [r for r in train if all(r is not v for v in val)]
    return fit, val


def tune(train: list[Recording], calib, sizes: Sizes, out_dir: Path, progress=None):
    """Adam on the free filter parameters over the training walks; writes ``tuned.toml``.

    Loss: mean over walks of the RMSE of the total BROAD error angle (Huber, δ = 5°), plus
    ``PRIOR_WEIGHT · Σ (θ − θ₀)²`` towards the defaults. The training walks are split
    (:func:`split_walks`): the fit descends on some, and the kept parameters are those of the
    evaluated step (every ``tune_steps // 4``, step 0 = the defaults included) with the lowest
    RMSE on the others, so a fit that helps only the walks it descends on is not kept.
    Returns ``(tuned FilterParams, info)``; raises :class:`Unavailable` without ``acs_jax.tune``.
    """
    _optional("acs_jax.tune", "tuning")
    from acs_jax.filter.files import save_filter_params
    from acs_jax.filter.params import FilterParams
    from acs_jax.tune import FreeSet, LossSpec, Trainer, TrainSettings, make_data

    s = TrainSettings(steps=sizes.tune_steps, lr=0.08, lr_final=0.1, clip=1.0, seed=0, seg_len=sizes.seg_len,
                      chunk=64, eval_every=max(1, sizes.tune_steps // 4), patience=10**6, checkpoint_every=10**6,
                      use_mag=True, prior_weight=PRIOR_WEIGHT)
    fit_walks, val_walks = split_walks(train)
    data = make_data(fit_walks, sizes.seg_len)
    val = make_data(val_walks, sizes.seg_len) if val_walks else None
    spec = LossSpec(w_total=1.0, huber_deg=5.0, reduce="rmse")
    config = filter_config()
    trainer = Trainer(FilterParams.default(), calib, FreeSet(FREE), data, val, spec, s, config=config)
    res = trainer.fit(progress=progress)
    params, _ = trainer.params_of(res.theta)
    h0, hb = res.history[0], next(h for h in res.history if h["step"] == res.best_step)
    meta = {"steps": res.steps_done, "best_step": res.best_step, "seconds": round(res.seconds, 2),
            "train_recordings": list(data.names), "val_recordings": list(val.names) if val is not None else [],
            "free": list(FREE), "prior_weight": PRIOR_WEIGHT,
            "train_total_rmse_deg_before": h0["train_rmse"][0], "train_total_rmse_deg_after": hb["train_rmse"][0],
            "val_total_rmse_deg_before": h0["val_rmse"][0] if h0["val_rmse"] else float("nan"),
            "val_total_rmse_deg_after": hb["val_rmse"][0] if hb["val_rmse"] else float("nan")}
    history = [{"step": h["step"], "fit_total_rmse_deg": h["train_rmse"][0],
                "val_total_rmse_deg": h["val_rmse"][0] if h["val_rmse"] else None} for h in res.history]
    path = out_dir / "tuned.toml"
    save_filter_params(path, params, extra_tables={"tuning": meta},
                       header="acs_jax filter parameters tuned by `acs-jax demo` on simulated hexapod walks", config=config)
    changed = {n: {"default": float(np.asarray(FilterParams.default().value(n))), "tuned": float(np.asarray(params.value(n)))}
               for n in FREE}
    return params, {**meta, "history": history, "path": str(path.resolve()), "params": changed}


# ------------------------------------------------------------------ 4. evaluate
def _filter(params, recs: list[Recording], calib) -> list[np.ndarray]:
    """Attitude (N, 4) body→ENU of each recording (one padded batch, vmap of the scan driver)."""
    from acs_jax.batch.data import make_batch
    from acs_jax.filter.run import run_batch
    from acs_jax.filter.scan import Quaternions

    q = np.asarray(run_batch(params, filter_config(), make_batch(recs).inputs(), calib, reducer=Quaternions()), np.float64)
    return [q[i, :r.n] for i, r in enumerate(recs)]


def _start_quat(rec: Recording, avg_s: float = 0.2) -> np.ndarray:
    """Coarse alignment (paper §4) from the mean specific force and field over the first
    ``avg_s`` seconds after sample 0 (the robots stand still there), body→ENU: the same
    start the ACS filter computes for itself, given to Madgwick so both start alike
    (Madgwick's own start from one sample is left to its slow gradient steps)."""
    from acs_jax.filter.alignment import align_quat

    n = max(1, int(round(avg_s / float(np.median(np.diff(rec.t))))))
    sl = slice(1, 1 + n)
    return np.asarray(align_quat(np.mean(rec.acc[sl], 0).astype(np.float32), np.mean(rec.mag[sl], 0).astype(np.float32)),
                      np.float64)


def _madgwick(recs: list[Recording], calib) -> list[np.ndarray]:
    """Madgwick's filter (β = 0.1 rad/s, 9D) on the *calibrated* readings, started from the
    coarse alignment (:func:`_start_quat`); raises :class:`Unavailable` when no Madgwick
    implementation is installed (``acs_jax.tune.madgwick``, else the ``ahrs`` package)."""
    import jax
    import jax.numpy as jnp

    from acs_jax.calibration.model import correct
    from acs_jax.filter.inputs import to_inputs

    try:
        mw = _optional("acs_jax.tune.madgwick", "JAX Madgwick")
    except Unavailable:
        mw = None
    if mw is None:
        try:
            from ahrs.filters import Madgwick
        except ImportError:
            raise Unavailable("no Madgwick baseline in this build (neither acs_jax.tune.madgwick nor the ahrs "
                              "package)") from None
    else:
        p = mw.MadgwickParams.default()
        run_from = jax.jit(lambda q0, x: jax.lax.scan(lambda st, s: mw.madgwick_step(p, st, s, None, True),
                                                      mw.madgwick_init(p, q0), x)[1].q)
    per_sample = jax.jit(jax.vmap(lambda g, a, m, T: correct(calib, g, a, m, T)))  # the filter's correction
    out = []
    for r in recs:
        g, a, m = (np.asarray(x, np.float64) for x in per_sample(*(jnp.asarray(x, jnp.float32)
                                                                   for x in (r.gyr, r.acc, r.mag, r.temp))))
        rc = Recording(t=r.t, gyr=g, acc=a, mag=m, temp=r.temp, name=r.name, frame=r.frame)
        q0 = _start_quat(rc)
        if mw is not None:
            out.append(np.asarray(run_from(jnp.asarray(q0, jnp.float32), to_inputs(rc)), np.float64))
        else:
            out.append(_ahrs_madgwick(Madgwick, rc, q0))
    return out


def _ahrs_madgwick(Madgwick, rec: Recording, q0: np.ndarray) -> np.ndarray:
    """The ``ahrs`` package's Madgwick (β = 0.1 rad/s) from ``q0`` (body→ENU), as body→ENU.

    ``ahrs`` works body→NWU (earth x = magnetic north, z = up, as in Madgwick's paper);
    ENU = NWU turned +90° about up: ``q_ENU = q_z(90°) ⊗ q_NWU`` (north ↦ +y, west ↦ −x).
    """
    from acs_jax.io.quat_np import qmul

    c = np.sqrt(0.5)
    qz, qz_inv = np.array([c, 0.0, 0.0, c]), np.array([c, 0.0, 0.0, -c])
    f = Madgwick(frequency=1.0 / float(np.median(np.diff(rec.t))), gain=0.1)
    Q = np.empty((rec.n, 4))
    Q[0] = qmul(qz_inv, q0)  # sample by sample: the batch call starts from its own one-sample guess
    for k in range(1, rec.n):
        Q[k] = f.updateMARG(Q[k - 1], gyr=rec.gyr[k], acc=rec.acc[k], mag=rec.mag[k])
    return qmul(qz, Q)


def broad_table(recs: list[Recording], estimates: list[np.ndarray]) -> dict[str, dict[str, float]]:
    """``{recording: {total, heading, inclination}}`` in degrees, plus ``"mean"``."""
    from acs_jax.metrics import broad_rmse

    rows = {r.name: broad_rmse(q, r.quat_ref, r.mask()) for r, q in zip(recs, estimates)}
    rows["mean"] = {k: float(np.mean([v[k] for v in rows.values()])) for k in METRICS}
    return rows


def evaluate(train: list[Recording], evaluation: list[Recording], calib, methods: dict, madgwick: bool = True):
    """BROAD metric of each ``methods`` entry (name → FilterParams) and of Madgwick on the
    training and evaluation walks. Returns ``(table, estimates, notes)``:
    ``table[split][method][recording] = {total, heading, inclination}``,
    ``estimates[method]`` the evaluation-walk attitudes."""
    table = {"train": {}, "eval": {}}
    estimates, notes = {}, []
    for name, params in methods.items():
        for split, recs in (("train", train), ("eval", evaluation)):
            q = _filter(params, recs, calib)
            table[split][name] = broad_table(recs, q)
            if split == "eval":
                estimates[name] = q
    if madgwick:
        try:
            for split, recs in (("train", train), ("eval", evaluation)):
                q = _madgwick(recs, calib)
                table[split]["madgwick"] = broad_table(recs, q)
                if split == "eval":
                    estimates["madgwick"] = q
        except Unavailable as e:
            notes.append(f"{e} — Madgwick baseline skipped")
    return table, estimates, notes


def format_table(table: dict) -> str:
    """The evaluation table as aligned text (mean over walks, degrees)."""
    lines = [f"{'method':<10} {'split':<6} {'walks':>5} " + " ".join(f"{k + ' [°]':>15}" for k in METRICS)]
    for split in ("train", "eval"):
        for m, rows in table[split].items():
            n = len(rows) - 1
            lines.append(f"{m:<10} {split:<6} {n:>5} " + " ".join(f"{rows['mean'][k]:>15.3f}" for k in METRICS))
    return "\n".join(lines)


# ------------------------------------------------------------------ 5. export
def quat_angle(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation angle (rad) between unit quaternions, float64: ``2 atan2(‖v‖, |w|)`` of
    ``p ⊗ q⁻¹`` (accurate for tiny angles, unlike ``acos``)."""
    from acs_jax.io.quat_np import qmul

    e = qmul(p, q * np.array([1.0, -1.0, -1.0, -1.0]))
    return 2.0 * np.arctan2(np.linalg.norm(e[..., 1:], axis=-1), np.abs(e[..., 0]))


def export(params, calib, rec: Recording, out_dir: Path, q_jax: np.ndarray):
    """Export the C firmware into ``out_dir/firmware``, build it for the host, run it on ``rec``
    and compare with the JAX attitude ``q_jax``. Returns info with ``max_angle_deg`` (largest
    angle between C and JAX attitudes over the walk)."""
    ex = _optional("acs_jax.export", "firmware export")
    host = _optional("acs_jax.export.host", "firmware host build")
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise Unavailable(f"C compiler {cc!r} not found — the firmware check needs gcc (or set CC)")
    from acs_jax.filter.inputs import to_inputs

    fw = out_dir / "firmware"
    rate = 1.0 / float(np.median(np.diff(rec.t)))
    tuned = out_dir / "tuned.toml"
    config = filter_config()
    files = ex.export_firmware(params, fw, calib, source=tuned if tuned.exists() else None,
                               extra_sources=[out_dir / "calib.toml"] if tuned.exists() else [], rate_hz=rate,
                               config=config)
    lib = host.build_host(fw)
    cf = host.CFilter(lib, use_mag=config.use_mag, correct_every=config.correct_every)
    x = to_inputs(rec)
    q_c, _ = cf.run(np.asarray(x.gyr), np.asarray(x.acc), np.asarray(x.mag), np.asarray(x.temp), np.asarray(x.dt))
    ang = np.rad2deg(quat_angle(np.asarray(q_c, np.float64), np.asarray(q_jax, np.float64)))
    return {"dir": str(fw.resolve()), "files": [str(Path(f).name) for f in files], "library": str(Path(lib)),
            "recording": rec.name, "samples": rec.n, "max_angle_deg": float(np.max(ang)),
            "mean_angle_deg": float(np.mean(ang)), "agree": bool(np.max(ang) < C_TOL_DEG)}


# ------------------------------------------------------------------ 6. report
LABELS = {"default": "acs_jax (default)", "tuned": "acs_jax (tuned)", "madgwick": "Madgwick (β = 0.1 rad/s)"}


def report(evaluation: list[Recording], estimates: dict, table: dict, out_dir: Path, best: str, story: dict | None = None):
    """Figures + ``report/index.md`` for the ``best`` method on the evaluation walks, the other
    methods as peers, a Foxglove MCAP of the first walk, and (``story``: the summary so far)
    a closing section on how the numbers were made."""
    from acs_jax.report import report_bundle

    peers = {r.name: {LABELS.get(m, m): table["eval"][m][r.name] for m in estimates if m != best} for r in evaluation}
    paths = report_bundle(evaluation, estimates[best], out_dir / "report", peers=peers,
                          title="acs_jax demo: a simulated hexapod walking with the paper's IMU",
                          method=LABELS.get(best, best))
    if story is not None:
        index = Path(paths["report"])
        text = index.read_text() + "\n" + story_markdown(story, table) + "\n"
        with atomic_write(index) as f:
            f.write(text)
    return {k: str(Path(v).resolve()) for k, v in paths.items()}


def story_markdown(S: dict, table: dict) -> str:
    """The closing section of the demo's ``index.md``: how the walks, calibration, tuning and
    firmware check were made, and the default / tuned / Madgwick table on both splits."""
    st, z = S["steps"], S["sizes"]
    lines = ["## How this was made (`acs-jax demo`)", "",
             f"1. **Simulate**: {z['n_train']} training + {z['n_eval']} fresh evaluation walks of {z['seconds']:g} s "
             "(MuJoCo-MJX hexapod, mixed gaits), all seen by one simulated unit of the paper's IMU (`nesl_ars`: "
             f"drawn biases, scale factors, misalignment, noise, {st['simulate']['rate_hz']:.0f} Hz). Judged after "
             f"the {START_S:g} s standing start.",
             "2. **Calibrate**: simulated six-position (accelerometer) and rate-table (gyro) sessions of the same "
             "unit, fitted as in the paper, plus a magnetometer ellipsoid fit on the rate-table readings "
             "(`calib.toml`). Fitted vs true:", "", "| parameter | fitted | true |", "|---|---:|---:|"]
    lines += [f"| {r['param']} | {r['fitted']:.5f} | {r['true']:.5f} |" for r in st["calibrate"]["table"]]
    tu = st["tune"]
    lines += [""]
    if tu.get("available"):
        nv = len(tu.get("val_recordings", []))
        kept = (f"the kept step ({tu['best_step']}) is the one best on the {nv} validation walk(s) "
                f"({tu['val_total_rmse_deg_before']:.3f}° → {tu['val_total_rmse_deg_after']:.3f}°)"
                if nv else "no walk left to validate on, so the step best on the fit walks is kept")
        if nv and tu["best_step"] == 0:
            kept += ": no step beat the defaults there, so `tuned.toml` holds the defaults"
        lines.append(f"3. **Tune**: {tu['steps']} Adam steps on {len(tu['train_recordings'])} of the training walks "
                     f"({', '.join(tu['free'])}), pulled towards the defaults (λ = {tu['prior_weight']:g}); "
                     f"their total RMSE {tu['train_total_rmse_deg_before']:.3f}° → {tu['train_total_rmse_deg_after']:.3f}°; "
                     f"{kept} (`tuned.toml`).")
    else:
        lines.append(f"3. **Tune**: skipped — {tu['reason']}; default parameters used.")
    lines += ["4. **Evaluate**: BROAD metric, mean over walks [°]:", "",
              "| method | split | walks | total | heading | inclination |", "|---|---|---:|---:|---:|---:|"]
    for split in ("train", "eval"):
        for m, rows in table[split].items():
            mean = rows["mean"]
            lines.append(f"| {LABELS.get(m, m)} | {split} | {len(rows) - 1} | " + " | ".join(f"{mean[k]:.3f}" for k in METRICS) + " |")
    lines += _generalisation_notes(table)
    ex = st.get("export", {})
    lines.append("")
    if ex.get("available"):
        verdict = "agrees with JAX to" if ex["agree"] else f"**does not match** JAX (tolerance {C_TOL_DEG}°):"
        lines.append(f"5. **Firmware**: the exported C99 filter, built for this host and run on {ex['recording']}, "
                     f"{verdict} {ex['max_angle_deg']:.1e}° at most (mean {ex['mean_angle_deg']:.1e}°).")
    else:
        lines.append(f"5. **Firmware**: skipped — {ex.get('reason', 'not run')}.")
    lines += ["", "Open the `.mcap` in Foxglove: a 3D panel (display frame `enu`) shows `/tf`; plot "
              "`/acs/rpy.vector.x/y/z` against `/ground_truth/orientation`."]
    return "\n".join(lines)


def _generalisation_notes(table) -> list[str]:
    """Sentences for the evaluate step when the held-out walks tell another story than the
    training walks: tuning that does not carry over, or a peer ahead of the defaults."""
    ev, tr = table.get("eval", {}), table.get("train", {})
    out = []
    if "tuned" in ev and "default" in ev and ev["tuned"]["mean"]["total"] > ev["default"]["mean"]["total"]:
        out.append(f"The tuned set is better on the {len(tr.get('tuned', {})) - 1} training walks "
                   f"({tr['tuned']['mean']['total']:.3f}° against the defaults' {tr['default']['mean']['total']:.3f}°) "
                   f"but worse on the held-out walks ({ev['tuned']['mean']['total']:.3f}° against "
                   f"{ev['default']['mean']['total']:.3f}°): on so few walks the fit follows them, not the unit. "
                   "Judge a tuned set on recordings it never saw (`acs-jax tune --validate FILES`) before "
                   "shipping it; here the defaults are the better choice.")
    for split, rows in (("training", tr), ("held-out", ev)):
        if "madgwick" in rows and "default" in rows and rows["madgwick"]["mean"]["total"] < rows["default"]["mean"]["total"]:
            out.append(f"On the {split} walks Madgwick is ahead of the defaults "
                       f"({rows['madgwick']['mean']['total']:.3f}° against {rows['default']['mean']['total']:.3f}°).")
    return ["", *out] if out else []


# ------------------------------------------------------------------ the story
@dataclass
class _Log:
    """Step timings (wall and process CPU seconds) and the summary being built."""

    summary: dict = field(default_factory=dict)

    @staticmethod
    def cpu() -> float:
        r = resource.getrusage(resource.RUSAGE_SELF)
        return r.ru_utime + r.ru_stime


def run_demo(out_dir: str | Path, quick: bool = False, seed: int = 0, echo: Callable[[str], None] = print,
             progress=None) -> dict:
    """Run all six steps into ``out_dir``; returns the summary (also written to ``summary.json``).

    ``echo`` prints a line; ``progress(total=…, desc=…)`` makes a tqdm-like bar (None: no bars).
    A step that raises :class:`Unavailable` is recorded as skipped with its reason.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sizes = SIZES["quick" if quick else "full"]
    S: dict = {"sizes": asdict(sizes), "seed": seed, "quick": quick, "steps": {}, "outputs": {}}
    t_all, c_all = time.time(), _Log.cpu()
    names = ["simulate", "calibrate", "tune", "evaluate", "export", "report"]
    bar = progress(total=len(names), desc="demo", unit="step") if progress else None

    def begin(i: int, title: str):
        echo(f"\n[{i}/6] {title}")
        if bar is not None:
            bar.set_description(f"demo: {names[i - 1]}")
        return time.time(), _Log.cpu()

    def end(name: str, t0, info: dict):
        info = dict(info)
        info["wall_s"], info["cpu_s"] = round(time.time() - t0[0], 2), round(_Log.cpu() - t0[1], 2)
        S["steps"][name] = info
        if bar is not None:
            bar.update(1)

    # 1 ---------------------------------------------------------------
    t0 = begin(1, f"simulate: {sizes.n_train} + {sizes.n_eval} hexapod walks × {sizes.seconds:g} s (MJX), one "
                  "nesl_ars IMU unit")
    train, evaluation, errors, spec = simulate(sizes, seed)
    rate = 1.0 / float(np.median(np.diff(train[0].t)))
    echo(f"    {len(train)} training + {len(evaluation)} evaluation walks, {train[0].n} samples each at {rate:.0f} Hz")
    end("simulate", t0, {"train": [r.name for r in train], "eval": [r.name for r in evaluation],
                         "samples_per_walk": train[0].n, "rate_hz": rate, "sensor": spec.name})

    # 2 ---------------------------------------------------------------
    t0 = begin(2, "calibrate: simulated six-position + rate-table sessions of the same unit")
    calib, info = calibrate(errors, spec, out, seed, sizes.calib_hold_s)
    echo(f"    {'parameter':<34} {'fitted':>11} {'true':>11}")
    for row in info["table"]:
        echo(f"    {row['param']:<34} {row['fitted']:>11.5f} {row['true']:>11.5f}")
    echo("    (magnetometer: ellipsoid fit; its overall scale and a rotation are unobservable without a reference\n"
         "     field, which leaves heading unaffected: the filter uses the field's direction)")
    S["outputs"]["calibration"] = info["path"]
    end("calibrate", t0, info)

    # 3 ---------------------------------------------------------------
    from acs_jax.filter.params import FilterParams

    default = FilterParams.default()
    n_fit = len(split_walks(train)[0])
    t0 = begin(3, f"tune: {sizes.tune_steps} Adam steps on {n_fit} of the {len(train)} training walks, "
                  f"the step kept chosen on the other {len(train) - n_fit}")
    try:
        pbar = (lambda **kw: progress(desc="tune", leave=False, **kw)) if progress else None
        tuned, info = tune(train, calib, sizes, out, progress=pbar)
        echo(f"    fit walks total RMSE {info['train_total_rmse_deg_before']:.3f}° → "
             f"{info['train_total_rmse_deg_after']:.3f}°, validation walks {info['val_total_rmse_deg_before']:.3f}° → "
             f"{info['val_total_rmse_deg_after']:.3f}° (kept step {info['best_step']}"
             f"{': no step beat the defaults, so the defaults are kept' if info['best_step'] == 0 else ''})")
        for n, v in info["params"].items():
            echo(f"    {n:<22} {v['default']:>10.4g} → {v['tuned']:>10.4g}")
        S["outputs"]["tuned_params"] = info["path"]
        info["available"] = True
    except Unavailable as e:
        echo(f"    {e} — using default parameters")
        tuned, info = None, {"available": False, "reason": str(e)}
    end("tune", t0, info)

    # 4 ---------------------------------------------------------------
    t0 = begin(4, "evaluate: BROAD metric against the simulator's truth, default vs tuned vs Madgwick")
    methods = {"default": default} if tuned is None else {"default": default, "tuned": tuned}
    table, estimates, notes = evaluate(train, evaluation, calib, methods)
    for n in notes:
        echo(f"    {n}")
    echo("    " + format_table(table).replace("\n", "\n    "))
    end("evaluate", t0, {"table": table, "notes": notes})

    # 5 ---------------------------------------------------------------
    best = "tuned" if tuned is not None else "default"
    t0 = begin(5, "export: C99 firmware, host build, C vs JAX on an evaluation walk")
    try:
        info = export(methods[best], calib, evaluation[0], out, estimates[best][0])
        echo(f"    {best} parameters → {info['dir']}; C vs JAX on {info['recording']} ({info['samples']} samples): "
             f"max {info['max_angle_deg']:.2e}°, mean {info['mean_angle_deg']:.2e}°")
        if not info["agree"]:
            echo(f"    WARNING: C and JAX differ by more than {C_TOL_DEG}°: the firmware does not implement this "
                 "filter core (tests/test_firmware_equivalence.py should fail too)")
        S["outputs"]["firmware"] = info["dir"]
        info["available"] = True
    except Unavailable as e:
        echo(f"    {e} — firmware check skipped")
        info = {"available": False, "reason": str(e)}
    end("export", t0, info)

    # 6 ---------------------------------------------------------------
    t0 = begin(6, "report: figures, index.md and a Foxglove MCAP")
    paths = report(evaluation, estimates, table, out, best, story=S)
    S["outputs"]["report"] = paths["report"]
    S["outputs"]["mcap"] = paths["mcap"]
    end("report", t0, paths)
    if bar is not None:
        bar.close()

    S["wall_s"], S["cpu_s"] = round(time.time() - t_all, 2), round(_Log.cpu() - c_all, 2)
    S["outputs"]["summary"] = str((out / "summary.json").resolve())
    with atomic_write(out / "summary.json") as f:
        json.dump(S, f, indent=2, default=float)
    echo(f"\ndone in {S['wall_s']:.0f} s wall, {S['cpu_s']:.0f} CPU-s. Outputs:")
    for k, v in S["outputs"].items():
        echo(f"    {k:<14} {v}")
    echo("Open the MCAP in Foxglove (3D panel, display frame 'enu'; plot /acs/rpy.vector.x/y/z).")
    return S
