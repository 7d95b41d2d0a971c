"""From a tuning config to tuned parameters: load recordings, split, fit, write, cross-validate."""

from __future__ import annotations

import datetime
from dataclasses import replace
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from acs_jax.filter.files import load_filter, save_filter_params
from acs_jax.filter.config import FilterConfig
from acs_jax.filter.params import FilterParams
from acs_jax.recording import Recording, RecordingError
from acs_jax.tune.config import TuneConfig, resolve_recordings
from acs_jax.tune.objective import make_data
from acs_jax.tune.train import Trainer, TrainResult

__all__ = ["load_recordings", "split", "initial_params", "filter_config", "build_trainer", "tune", "cross_validate",
           "save_result", "validation_warnings"]


def load_recordings(cfg: TuneConfig) -> list[Recording]:
    """The recordings a config names (files in any format :func:`acs_jax.io.load_recording` reads, or simulated)."""
    if cfg.loader == "sim":
        from acs_jax.tune.simdata import simulate_recordings

        recs = simulate_recordings(cfg.sim)
    else:
        paths = resolve_recordings(cfg.recordings, cfg.path)
        if not paths:
            raise RecordingError(f"{cfg.path}: [data] recordings {list(cfg.recordings)} match no file")
        if cfg.loader not in ("broad", "npz", "auto"):
            raise RecordingError(f"{cfg.path}: [data] loader must be auto, broad, npz or sim, got {cfg.loader!r}")
        from acs_jax.io import load_recording as load  # every format acs-jax reads
        recs = [load(p) for p in paths]
    if cfg.max_samples > 0 or cfg.skip_samples > 0:
        stop = None if cfg.max_samples <= 0 else cfg.skip_samples + cfg.max_samples
        recs = [r.slice(cfg.skip_samples, stop) for r in recs]
    if not cfg.settings.use_mag:
        recs = [r.without_mag() for r in recs]
    return recs


def split(n: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic train/validation split of ``n`` recordings."""
    perm = np.random.default_rng([seed, 12345]).permutation(n)
    n_val = int(round(val_fraction * n))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def initial_params(cfg: TuneConfig) -> FilterParams:
    """The start (and prior) of the tuning: the start file's ``[filter]``; without one, the
    shipped defaults of the mode (6-axis: ``configs/default_6d.toml``); then ``init_values``."""
    p = load_filter(cfg.init_file, use_mag=bool(cfg.settings.use_mag))[0]
    return p.replace(**cfg.init_values) if cfg.init_values else p


def filter_config(cfg: TuneConfig) -> FilterConfig:
    """The structure tuned for: the start file's ``[config]`` (the mode's defaults if none), 9D/6D from ``[tune] use_mag``."""
    c = load_filter(cfg.init_file, use_mag=bool(cfg.settings.use_mag))[1]
    return c.replace(use_mag=bool(cfg.settings.use_mag))


def build_trainer(cfg: TuneConfig, recs: list[Recording], train_idx, val_idx, settings=None,
                  val_recs: list[Recording] | None = None) -> Trainer:
    """A :class:`Trainer` on ``recs[train_idx]``, validated on ``recs[val_idx]`` plus ``val_recs``."""
    s = cfg.settings if settings is None else settings
    val = [recs[i] for i in val_idx] + list(val_recs or [])
    length = max(r.n for r in [*recs, *val])
    tr = make_data([recs[i] for i in train_idx], s.seg_len, length=length)
    va = make_data(val, s.seg_len, length=length) if val else None
    config = filter_config(cfg).for_dt(np.concatenate([np.asarray(recs[i].dt) for i in train_idx]))
    return Trainer(initial_params(cfg), None, cfg.free, tr, va, cfg.loss, s, config=config)


def tune(cfg: TuneConfig, recs=None, checkpoint=None, resume=None, progress=None, stop_at=None, val_recs=None):
    """Fit on the config's training split (validated on its validation split and on
    ``val_recs``: recordings the tuning never trains on); returns (trainer, result)."""
    recs = load_recordings(cfg) if recs is None else recs
    if val_recs and not cfg.settings.use_mag:
        val_recs = [r.without_mag() for r in val_recs]
    tr, va = split(len(recs), cfg.val_fraction, cfg.settings.seed)
    trainer = build_trainer(cfg, recs, tr, va, val_recs=val_recs)
    return trainer, trainer.fit(checkpoint=checkpoint, resume=resume, progress=progress, stop_at=stop_at)


def validation_warnings(res: TrainResult, component: int) -> list[str]:
    """Lines warning that validation got worse while training (``component``: 0 total, 2 inclination)."""
    hist = [h for h in res.history if h.get("val_rmse") is not None]
    if not hist:
        return []
    out = []
    v0 = hist[0]["val_rmse"][component]
    best = min(hist, key=lambda h: h["sel"])
    last = hist[-1]["val_rmse"][component]
    name = ["total", "heading", "inclination"][component]
    if last > v0 + 1e-6:
        out.append(f"validation {name} RMSE got worse while training: {v0:.3f}° at the start, {last:.3f}° at step "
                   f"{hist[-1]['step']} (the file keeps step {best['step']}: {best['val_rmse'][component]:.3f}°)")
    if res.stopped_early:
        out.append(f"stopped early: validation did not improve for [tune] patience evaluations after step {best['step']}")
    if best["step"] == 0:
        out.append("no step improved the validation set: the start values are kept (tuning does not generalise here; "
                   "consider more varied training data or a larger [tune] prior_weight)")
    return out


def cross_validate(cfg: TuneConfig, k: int, recs=None, progress=None) -> dict:
    """K-fold over recordings: train on K−1 folds (``[cv] steps``), RMSE on the held-out fold.

    Returns per-fold and mean training / held-out RMSE (deg, the judged component:
    total for 9D, inclination for 6D).
    """
    recs = load_recordings(cfg) if recs is None else recs
    n = len(recs)
    if not 2 <= k <= n:
        raise ValueError(f"--cv K must be between 2 and the number of recordings ({n}), got {k}")
    perm = np.random.default_rng([cfg.settings.seed, 999]).permutation(n)
    folds = np.array_split(perm, k)
    comp = 0 if cfg.settings.use_mag else 2
    s = replace(cfg.settings, steps=cfg.cv_steps)
    out = {"folds": [], "component": ["total", "heading", "inclination"][comp]}
    held_all = np.zeros(n)
    for f, held in enumerate(folds):
        train = np.sort(np.setdiff1d(perm, held))
        trainer = build_trainer(cfg, recs, train, np.sort(held), settings=replace(s, patience=10**6))
        res = trainer.fit(progress=progress)
        # no early stopping on the held-out fold: take the final parameters
        theta = res.final_theta
        r_tr, _, _ = trainer.evaluate(theta, trainer.train)
        r_ho, _, _ = trainer.evaluate(theta, trainer.val)
        held_all[np.sort(held)] = r_ho[:, comp]
        out["folds"].append({"held_out": [recs[i].name for i in np.sort(held)],
                             "train_rmse": float(r_tr[:, comp].mean()), "held_out_rmse": float(r_ho[:, comp].mean())})
    out["train_rmse"] = float(np.mean([f_["train_rmse"] for f_ in out["folds"]]))
    out["held_out_rmse"] = float(held_all.mean())
    out["ratio"] = out["held_out_rmse"] / out["train_rmse"]
    return out


def save_result(path, cfg: TuneConfig, trainer: Trainer, res: TrainResult, extra: dict | None = None) -> dict:
    """Write the tuned ``[filter]`` table plus a ``[tuning]`` meta table; returns the meta."""
    p, _ = trainer.params_of(res.theta)
    r_tr, _, _ = trainer.evaluate(res.theta, trainer.train)
    meta = {
        "config": str(cfg.path.name),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "mode": "9D" if cfg.settings.use_mag else "6D",
        "free": list(cfg.free.filter),
        "prior_weight": float(trainer.s.prior_weight),
        "steps_done": res.steps_done,
        "best_step": res.best_step,
        "seconds": round(res.seconds, 1),
        "train_recordings": list(trainer.train.names),
        "val_recordings": list(trainer.val.names) if trainer.val is not None else [],
        "train_rmse_total_deg": float(r_tr[:, 0].mean()),
        "train_rmse_heading_deg": float(r_tr[:, 1].mean()),
        "train_rmse_inclination_deg": float(r_tr[:, 2].mean()),
    }
    if trainer.val is not None:
        r_va, _, _ = trainer.evaluate(res.theta, trainer.val)
        meta.update(val_rmse_total_deg=float(r_va[:, 0].mean()), val_rmse_inclination_deg=float(r_va[:, 2].mean()))
    if extra:
        meta.update(extra)
    header = (f"acs_jax filter parameters tuned by `acs-jax tune --config {cfg.path.name}`.\n"
              "Read with acs_jax.filter.files.load_filter; [tuning] records how they were made.")
    save_filter_params(path, p, extra_tables={"tuning": meta}, header=header, config=trainer.config)
    return meta
