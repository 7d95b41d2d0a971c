"""``acs-jax tune``: fit filter parameters by gradient descent on recordings (see acs_jax.tune)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "tune",
        help="fit filter parameters by gradient descent on recordings with reference orientation",
        description="Fit the free filter parameters named in a tuning config by gradient descent (Adam) through "
        "the filter over whole recordings, with validation RMSE, early stopping and checkpoints; write a "
        "parameter file ([filter] + [tuning] tables) that estimate/evaluate/export read.",
    )
    p.add_argument("--config", required=True, help="tuning config (TOML), e.g. configs/broad.toml")
    p.add_argument("--out", default=None, help="parameter file to write (default: tuned_<config name>.toml beside the config)")
    p.add_argument("--checkpoint", default=None, help="checkpoint file written every [tune] checkpoint_every steps (default: <out>.ckpt.npz)")
    p.add_argument("--resume", default=None, metavar="CKPT", help="continue from a checkpoint written by an earlier run of the same config")
    p.add_argument("--plot", default=None, metavar="DIR", help="write loss-curve and parameter-trajectory PNGs to DIR")
    p.add_argument("--validate", nargs="+", default=None, metavar="FILE",
                   help="validation recordings (any format acs-jax reads, with a reference) kept out of training: "
                        "reported beside the training figures, used for early stopping and the choice of the step "
                        "kept; a warning says when validation got worse while training")
    p.add_argument("--cv", type=int, default=0, metavar="K", help="instead of tuning once, report K-fold held-out RMSE (train on K-1 folds)")
    p.add_argument("--steps", type=int, default=None, help="override [tune] steps (and [cv] steps)")
    p.add_argument("--json", default=None, help="also write the run summary as JSON here")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from tqdm import tqdm

    from acs_jax.atomic import atomic_write
    from acs_jax.cli.main import CLIError
    from acs_jax.tune import runner
    from acs_jax.tune.config import load_tune_config

    try:
        cfg = load_tune_config(args.config)
    except ValueError as e:
        raise CLIError(str(e)) from None
    if args.steps is not None:
        cfg = replace(cfg, settings=replace(cfg.settings, steps=args.steps), cv_steps=args.steps)
    progress = None if args.quiet else (lambda **kw: tqdm(file=sys.stderr, desc="tune", **kw))
    recs = runner.load_recordings(cfg)
    val_recs = None
    if args.validate:
        from acs_jax.io import load_recording

        val_recs = [load_recording(f) for f in args.validate]
        missing = [r.source or r.name for r in val_recs if r.quat_ref is None]
        if missing:
            raise CLIError(f"--validate {missing[0]}: no reference orientation to validate against")
    if args.cv:
        try:
            out = runner.cross_validate(cfg, args.cv, recs=recs, progress=progress)
        except ValueError as e:
            raise CLIError(str(e)) from None
        for i, f in enumerate(out["folds"]):
            print(f"fold {i + 1}: train {f['train_rmse']:.3f}°  held-out {f['held_out_rmse']:.3f}°  ({', '.join(f['held_out'])})")
        print(f"{args.cv}-fold {out['component']} RMSE: train {out['train_rmse']:.3f}°, held-out {out['held_out_rmse']:.3f}° "
              f"(held-out / train = {out['ratio']:.3f})")
        summary = out
    else:
        out_path = Path(args.out) if args.out else cfg.path.parent / f"tuned_{cfg.path.stem}.toml"
        ckpt = Path(args.checkpoint) if args.checkpoint else out_path.with_suffix(".ckpt.npz")
        try:
            trainer, res = runner.tune(cfg, recs=recs, checkpoint=ckpt, resume=args.resume, progress=progress,
                                       val_recs=val_recs)
        except (ValueError, FloatingPointError) as e:
            raise CLIError(str(e)) from None
        meta = runner.save_result(out_path, cfg, trainer, res)
        print(f"wrote {out_path} (best step {res.best_step} of {res.steps_done}, {res.seconds:.0f} s): "
              f"training RMSE total {meta['train_rmse_total_deg']:.3f}°, inclination {meta['train_rmse_inclination_deg']:.3f}°"
              + (f"; validation total {meta['val_rmse_total_deg']:.3f}°, inclination {meta['val_rmse_inclination_deg']:.3f}°"
                 if "val_rmse_total_deg" in meta else ""))
        comp = 0 if cfg.settings.use_mag else 2
        hist = [h for h in res.history if h.get("val_rmse") is not None]
        if hist:
            h0, hb = hist[0], min(hist, key=lambda h: h["sel"])
            print(f"{['total', 'heading', 'inclination'][comp]} RMSE  train {res.history[0]['train_rmse'][comp]:.3f}° -> "
                  f"{hb['train_rmse'][comp]:.3f}°   validation {h0['val_rmse'][comp]:.3f}° -> {hb['val_rmse'][comp]:.3f}° "
                  f"(start -> kept step {hb['step']})")
        for w in runner.validation_warnings(res, comp):
            print(f"warning: {w}", file=sys.stderr)
        if args.plot:
            from acs_jax.tune.plot import plot_history

            for f in plot_history(res.history, args.plot):
                print(f"wrote {f}")
        summary = {"meta": meta, "history": res.history}
    if args.json:
        with atomic_write(args.json) as f:
            json.dump(summary, f, indent=1)
    return 0
