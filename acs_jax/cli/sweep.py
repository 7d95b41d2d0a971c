"""``acs-jax sweep``: grid search over filter parameters, BROAD metric for every
(parameter set, recording) pair, in batched calls; JSON summary and a landscape plot.

Example::

    acs-jax sweep --recordings '../shared/data/broad/*.hdf5' '../shared/data/broad/*.mat' \\
        --param acc_noise=0.005:0.5:21 --param mag_noise=0.03:3:21 --log --out sweep.json --plot sweep.png

Recordings are read through :func:`acs_jax.io.load_recording` (every format ``estimate``
and ``evaluate`` read: BROAD, CSV layouts, ``.npz``, MCAP), their reference brought to ENU
and cleaned as ``evaluate`` does, and scored by the same engine
(:class:`acs_jax.filter.scan.MetricSums` in the scan driver). ``--calib`` applies a sensor
calibration to every recording.

Only :class:`~acs_jax.filter.params.FilterParams` fields are swept. The
:class:`~acs_jax.filter.config.FilterConfig` settings (``correct_every``, ``use_mag``, …) are
static — one compiled schedule per batch — so they come from the ``[config]`` table of
``--params``; to compare ``correct_every`` values, run one sweep per value.

A ``--config`` TOML file may hold the same settings in a ``[sweep]`` table
(``recordings = [...]``, ``params = "file.toml"``, ``calib = "calib.toml"``,
``param = ["name=a:b:n", ...]``, ``format``, ``log``, ``no_mag``, ``chunk``, ``max_pairs``,
``unroll``, ``out``, ``plot``); command-line options override it.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import time
from pathlib import Path

import numpy as np

from acs_jax.cli.main import CLIError

_KEYS = ("recordings", "params", "calib", "format", "param", "log", "no_mag", "chunk", "max_pairs", "unroll", "cpu_devices",
         "out", "plot")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="grid search over filter parameters: BROAD metric for every parameter set × recording",
        description="Evaluate a grid of filter parameter sets on recordings in batched JAX calls and report the BROAD "
        "metric (total / heading / inclination RMSE in degrees) of every pair, the mean over recordings and the best point.",
    )
    p.add_argument("--config", metavar="FILE.toml", help="TOML file with a [sweep] table holding any of the options below")
    p.add_argument("--recordings", nargs="+", metavar="GLOB",
                   help="recording files with a reference orientation, any format acs-jax reads (BROAD .hdf5/.mat, CSV, "
                        ".npz, .mcap); globs are expanded")
    p.add_argument("--format", metavar="FMT", help="input format for every recording (default: by suffix / CSV header; "
                   "see acs-jax estimate --help)")
    p.add_argument("--params", metavar="FILE",
                   help="TOML file whose [filter] table fixes the parameters not swept and whose [config] table sets the "
                        "filter's structure (correct_every, use_mag) for every set (default: configs/default.toml; with --no-mag configs/default_6d.toml)")
    p.add_argument("--calib", metavar="FILE", help="sensor calibration ([calibration] TOML) applied to every recording")
    p.add_argument("--param", action="append", metavar="NAME=START:STOP:NUM",
                   help="sweep FilterParams field NAME over NUM values from START to STOP (repeat for a 2-D or larger grid); "
                        "[config] settings such as correct_every are static: run one sweep per value")
    p.add_argument("--log", action="store_true", default=None, help="log-spaced grid values (default: linear)")
    p.add_argument("--no-mag", dest="no_mag", action="store_true", default=None, help="6D filter: ignore the magnetometer (judge on inclination)")
    p.add_argument("--chunk", type=int, help="time steps per device call (default 4096)")
    p.add_argument("--max-pairs", dest="max_pairs", type=int, help="parameter-set × recording pairs per batched call (default 65536)")
    p.add_argument("--unroll", type=int, help="lax.scan unroll factor (default 1: fastest compile; 2-8 can run faster)")
    p.add_argument("--cpu-devices", dest="cpu_devices", type=int,
                   help="on a CPU: shard the parameter sets over N XLA devices, one core each (default: all cores)")
    p.add_argument("--out", metavar="sweep.json", help="JSON output (required)")
    p.add_argument("--plot", metavar="sweep.png", help="plot of the error landscape (1-D curve or 2-D heatmap of mean total RMSE)")
    p.set_defaults(func=main)


def _settings(args) -> dict:
    s: dict = {}
    if args.config:
        from acs_jax.config import read_toml

        try:
            table = read_toml(args.config).get("sweep", {})
        except ValueError as e:
            raise CLIError(str(e)) from None
        unknown = set(table) - set(_KEYS)
        if unknown:
            raise CLIError(f"{args.config}: [sweep] unknown key(s) {', '.join(sorted(unknown))}; known: {', '.join(_KEYS)}")
        s.update(table)
        base = Path(args.config).parent
        for k in ("params", "calib", "out", "plot"):
            if isinstance(s.get(k), str) and not Path(s[k]).is_absolute():
                s[k] = str(base / s[k])
        if "recordings" in s:
            s["recordings"] = [r if Path(r).is_absolute() else str(base / r) for r in s["recordings"]]
    for k in _KEYS:
        v = getattr(args, k, None)
        if v is not None:
            s[k] = v
    return s


def _parse_param(text: str):
    try:
        name, rng = text.split("=", 1)
        a, b, n = rng.split(":")
        return name.strip(), float(a), float(b), int(n)
    except ValueError:
        raise CLIError(f"--param {text!r}: expected NAME=START:STOP:NUM, e.g. acc_noise=0.01:0.5:11") from None


def _load(files: list[str], fmt: str | None):
    """Every file through :func:`acs_jax.io.load_recording`, its reference prepared as
    ``evaluate`` does (ENU, non-unit rows masked out; none left is an error)."""
    from acs_jax.cli.common import note
    from acs_jax.cli.evaluate import prepare_reference
    from acs_jax.io import load_recording

    recs = []
    for f in files:
        r = load_recording(f, fmt)
        for w in r.extras.get("warnings", ()):
            note(f"warning: {w}")
        recs.append(prepare_reference(r, f))
    return recs


def _plot(path: str, res, axes: dict, log: bool) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from acs_jax.atomic import atomic_path

    names = list(axes)
    mean = res.mean
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    if len(names) == 1:
        x = axes[names[0]]
        for j, m in enumerate(("total", "heading", "inclination")):
            ax.plot(x, mean[:, j], marker="o", label=m)
        ax.set_xlabel(names[0])
        ax.set_ylabel("mean RMSE over recordings [°]")
        ax.legend()
        if log:
            ax.set_xscale("log")
    else:
        x, y = axes[names[0]], axes[names[1]]
        z = mean[:, 0].reshape(len(x), len(y), -1).min(axis=-1)  # further axes: best over them
        im = ax.pcolormesh(y, x, z, shading="nearest", cmap="viridis")
        fig.colorbar(im, ax=ax, label="mean total RMSE [°]" + (" (best over other axes)" if len(names) > 2 else ""))
        i, j = np.unravel_index(np.nanargmin(z), z.shape)
        ax.plot(y[j], x[i], "r*", ms=12)
        ax.set_xlabel(names[1])
        ax.set_ylabel(names[0])
        if log:
            ax.set_xscale("log")
            ax.set_yscale("log")
    ax.set_title(f"sweep over {len(res.recordings)} recording(s)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".") or "png", dpi=120)
    plt.close(fig)


def main(args) -> int:
    s = _settings(args)
    if not s.get("out"):
        raise CLIError("--out is required (JSON output file)")
    if not s.get("param"):
        raise CLIError("give at least one --param NAME=START:STOP:NUM")
    pats = s.get("recordings") or []
    files = sorted({f for p in pats for f in (glob.glob(p) or ([p] if Path(p).exists() else []))})
    if not files:
        raise CLIError(f"no recordings match {' '.join(pats) if pats else '(none given: --recordings)'}")

    from acs_jax.batch.cpu import apply_cpu_batch_flags

    n_cpu = int(s.get("cpu_devices") or (os.cpu_count() or 1))
    apply_cpu_batch_flags(n_cpu)  # before JAX starts; CPU-only flags (a GPU backend ignores them)

    import jax

    from acs_jax.batch import batch_mesh, make_batch
    from acs_jax.batch.sweep import METRICS, axis_values, check_sweepable, grid_params, sweep
    from acs_jax.cli.common import load_calib
    from acs_jax.filter.files import load_filter
    log = bool(s.get("log", False))
    axes = {}
    for text in s["param"]:
        name, a, b, n = _parse_param(text)
        try:
            check_sweepable(name)
            axes[name] = axis_values(a, b, n, log)
        except (KeyError, ValueError) as e:
            raise CLIError(f"--param {text}: {e.args[0] if e.args else e}") from None
    try:
        base, config = load_filter(s.get("params"), use_mag=not s.get("no_mag"))  # no --params: the mode's defaults
        params, points = grid_params(base, axes)
    except ValueError as e:
        raise CLIError(f"--params {s.get('params')}: {e}" if s.get("params") else str(e)) from None
    calib = load_calib(s.get("calib"))
    if s.get("no_mag"):
        config = config.replace(use_mag=False)
    recs = _load(files, s.get("format"))
    if config.use_mag:
        no_mag = [r.source or r.name for r in recs if not r.has_mag]
        if no_mag:
            raise CLIError(f"{no_mag[0]}: no magnetometer; a sweep runs one filter mode for all recordings: "
                           "give --no-mag (6-axis, judged on inclination) or leave that recording out")
    batch = make_batch(recs)
    try:
        config = batch.resolve(config)
    except ValueError as e:
        raise CLIError(str(e)) from None
    t0 = time.perf_counter()
    res = sweep(params, config, batch, calib=calib, names=tuple(axes), points=points,
                max_pairs=int(s.get("max_pairs", 1 << 16)), chunk=int(s.get("chunk", 4096)), unroll=int(s.get("unroll", 1)),
                mesh=batch_mesh() if jax.device_count() > 1 else None)
    wall = time.perf_counter() - t0
    key = "total" if config.use_mag else "inclination"
    b = res.best(key)
    P = points.shape[0]
    doc = {
        "grid": {n: axes[n].tolist() for n in axes},
        "log": log,
        "use_mag": config.use_mag,
        "config": config.to_toml_table(),
        "calib": s.get("calib"),
        "devices": [str(d) for d in jax.devices()],
        "base_params": base.values(),
        "recordings": list(res.recordings),
        "files": files,
        "metrics": list(METRICS),
        "points": points.tolist(),
        "rmse_deg": res.rmse.tolist(),  # [set][recording][metric]
        "mean_deg": res.mean.tolist(),  # [set][metric], mean over recordings
        "best": {"index": b, "by": key, "params": dict(zip(axes, points[b].tolist())),
                 "mean_deg": dict(zip(METRICS, res.mean[b].tolist()))},
        "n_sets": P,
        "n_samples": int(batch.n_samples) * P,
        "wall_s": wall,
    }
    from acs_jax.atomic import atomic_write

    with atomic_write(s["out"]) as f:
        json.dump(doc, f, indent=1)
    if s.get("plot"):
        _plot(s["plot"], res, axes, log)
    best = ", ".join(f"{k}={v:.6g}" for k, v in doc["best"]["params"].items())
    print(f"{P} sets × {batch.R} recordings in {wall:.1f} s; best ({key}) {best}: "
          + ", ".join(f"{m} {v:.3f}°" for m, v in doc["best"]["mean_deg"].items()))
    return 0
