"""``acs-jax evaluate``: the BROAD metric of the filter against each recording's reference.

For every recording: the filter's body→ENU attitude, then the error quaternion
``q_err = q_est ⊗ q_ref⁻¹`` and the RMSE (degrees) of the total ``2 acos|w|``, heading
``2 atan|z/w|`` and inclination ``2 acos √(w²+z²)`` errors over the recording's evaluation
mask (:func:`acs_jax.metrics.broad_rmse`); then the mean over recordings. 6-axis runs
(``--no-mag`` or no magnetometer) are judged on inclination.

Speed: ``--backend c`` (the default where a C compiler is found) filters each recording
with the compiled C filter (:func:`acs_jax.api.filter_quaternions`; a warm run imports no
JAX) and scores it with the NumPy metric :func:`acs_jax.api.broad_rmse_np`. With
``--backend jax`` recordings are padded (invalid samples leave the filter state untouched)
to a few common lengths and filtered ``--batch`` at a time with
:func:`acs_jax.filter.run_batch`, so one shape is compiled per length bucket (and kept in
JAX's persistent compilation cache). The buckets minimise ``compiles · C + Σ padded
samples`` with ``C`` = :data:`COMPILE_COST_SAMPLES` (on a 2-core CPU one compile costs
about as long as filtering that many samples).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from acs_jax.cli.common import (add_input_options, check_max_gap, gap_segments, input_files, load_input, note,
                                 refuse_output_over_input)
from acs_jax.cli.estimate import add_backend_option, filter_source
from acs_jax.cli.main import CLIError
from acs_jax.recording import RecordingError

COMPILE_COST_SAMPLES = 200_000  # as acs_jax.batch.data (not imported here: a C run needs no JAX)
_SUFFIXES = (".hdf5", ".h5", ".mat", ".csv", ".npz", ".mcap")
_METRICS = ("total", "heading", "inclination")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "evaluate",
        help="RMSE against each recording's reference orientation (BROAD metric)",
        description="Filter each recording and print total/heading/inclination RMSE (degrees, BROAD metric, over "
        "each recording's evaluation mask) against its reference orientation, and the mean over recordings.",
    )
    p.add_argument("inputs", metavar="INPUT", nargs="+",
                   help="recordings with a reference orientation, or directories (their .hdf5/.h5/.mat/.csv/.npz/.mcap files)")
    add_input_options(p)
    p.add_argument("--batch", type=int, default=8, metavar="N",
                   help="recordings filtered together (vmap); larger is faster per recording, uses more memory; default 8")
    p.add_argument("--json", metavar="OUT", default=None, help="also write the results as JSON (atomically)")
    add_backend_option(p)
    p.set_defaults(func=main)


def expand_inputs(items, with_origin: bool = False) -> list:
    """Files as given; directories replaced by their recording files (sorted). With
    ``with_origin``: ``(path, from_directory)`` pairs (files found in a directory that are
    not recordings are skipped with a warning, files named explicitly are errors)."""
    out: list = []
    for it in items:
        p = Path(it)
        if p.is_dir():
            found = sorted(f for f in p.iterdir() if f.is_file() and f.suffix.lower() in _SUFFIXES)
            if not found:
                raise CLIError(f"{p}: directory holds no recordings ({', '.join(_SUFFIXES)})")
            out += [(f, True) for f in found]
        elif not p.exists():
            raise CLIError(f"{p}: no such file")
        else:
            out.append((p, False))
    return out if with_origin else [p for p, _ in out]


def prepare_reference(r, p):
    """The recording with its reference in ENU, rows that are not unit quaternions masked out
    (:func:`acs_jax.io.validate.clean_reference`, with a warning counting them); a
    :class:`CLIError` if none is left to evaluate."""
    from acs_jax.io.validate import QUAT_NORM_TOL, clean_reference

    if not r.has_ref:
        raise CLIError(f"{p}: no reference orientation to evaluate against (needs quat_ref / qw,qx,qy,qz columns)")
    r, bad = clean_reference(r)
    if bad:
        note(f"warning: {p}: {bad} of {r.n} reference rows are not unit quaternions (|‖q‖ − 1| > {QUAT_NORM_TOL:g}, "
             "e.g. all zero): not reference, left out of the metric")
    if r.frame != "enu":
        from acs_jax.rotation import ned_to_enu

        r = r.replace(quat_ref=np.asarray(ned_to_enu(np.asarray(r.quat_ref, np.float32)), np.float64), frame="enu")
    if not np.any(evaluated(r)):
        raise CLIError(f"{p}: no valid reference samples inside the evaluation mask (all missing, non-finite or "
                       "not unit quaternions)")
    return r


def evaluated(r) -> np.ndarray:
    """The samples the metric is computed over: inside the mask, with a finite reference."""
    return r.mask() & np.all(np.isfinite(r.quat_ref), axis=1)


def _result(r, q, mode_mag: bool) -> dict:
    from acs_jax.api import broad_rmse_np

    m = broad_rmse_np(q, r.quat_ref, r.mask())
    return {"name": r.name, "source": r.source, "n": r.n, "n_eval": int(np.sum(evaluated(r))),
            "mode": "9D" if mode_mag else "6D", **m}


def evaluate_recordings(recs, src, calib=None, use_mag: bool = True, batch: int = 8, progress=None,
                        backend: str = "auto") -> list[dict]:
    """BROAD metric of each recording (dicts with name, n, mode, total, heading, inclination).

    ``src``: an :class:`acs_jax.api.FilterSource` (or a ``FilterParams``, then ``calib``
    applies). ``backend`` ``c``: one recording at a time through the C filter; ``jax``:
    padded batches (:func:`acs_jax.filter.run_batch`)."""
    from acs_jax.api import FilterSource, SourceError, choose_backend, filter_quaternions

    if not isinstance(src, FilterSource):
        src = FilterSource(src, None, calib)
    results: list[dict | None] = [None] * len(recs)
    try:
        if choose_backend(backend) == "c":
            for k, r in enumerate(recs):
                q, used, b = filter_quaternions(src, r.gyr, r.acc, r.mag, r.temp, r.dt, use_mag=use_mag,
                                                backend=backend, notes=note)
                results[k] = _result(r, q, used)
                if progress is not None:
                    progress.update(1)
            return results
        loaded = {m: src.for_mode(m).load() for m in (True, False)}  # 6-axis defaults: configs/default_6d.toml
    except SourceError as e:
        raise CLIError(f"--{e.option} {e.path}: {e.reason}") from None
    import jax
    import jax.numpy as jnp

    from acs_jax.api import enable_jax_cache
    from acs_jax.filter import Quaternions, run_batch, stack_inputs

    enable_jax_cache()
    from acs_jax.batch.data import buckets

    for L, idx in buckets(recs, COMPILE_COST_SAMPLES):
        for mode_mag in (True, False):
            sel = [k for k in idx if (use_mag and recs[k].has_mag) == mode_mag]
            params, cfg, calib = loaded[mode_mag]
            c = cfg.replace(use_mag=bool(cfg.use_mag and mode_mag))
            for s in range(0, len(sel), batch):
                part = sel[s:s + batch]
                group = [recs[k] for k in part]
                nb = min(batch, len(sel))  # fixed batch size per bucket: one compile
                x = stack_inputs(group, dtype=c.jnp_dtype, length=L)
                if len(group) < nb:  # pad the batch with invalid copies
                    extra = nb - len(group)
                    x = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], extra, axis=0)]), x)
                    x = type(x)(x.gyr, x.acc, x.mag, x.temp, x.dt, x.valid.at[len(group):].set(False))
                q = np.asarray(run_batch(params, c, x, calib, reducer=Quaternions()))
                for j, k in enumerate(part):
                    results[k] = _result(recs[k], q[j, :recs[k].n], c.use_mag)
                if progress is not None:
                    progress.update(len(part))
    return results


def format_table(results: list[dict], mean: dict) -> str:
    w = max([len(r["name"]) for r in results] + [10])
    lines = [f"{'recording':<{w}}  mode  samples  total_deg  heading_deg  inclination_deg"]
    for r in results:
        lines.append(f"{r['name']:<{w}}  {r['mode']:<4}  {r.get('n_eval', r['n']):>7d}  {r['total']:9.3f}  {r['heading']:11.3f}  "
                     f"{r['inclination']:15.3f}")
    lines.append(f"{'mean (' + str(len(results)) + ')':<{w}}  {'':<4}  {'':>7}  {mean['total']:9.3f}  {mean['heading']:11.3f}  "
                 f"{mean['inclination']:15.3f}")
    return "\n".join(lines)


def main(args) -> int:
    from tqdm import tqdm

    from acs_jax.atomic import atomic_write

    if args.batch < 1:
        raise CLIError(f"--batch {args.batch}: must be at least 1")
    if args.json is not None:
        if Path(args.json).is_dir():
            raise CLIError(f"--json {args.json}: is a directory; name a file (e.g. {Path(args.json) / 'results.json'})")
        refuse_output_over_input(args.json, input_files(args), "--json")
    src = filter_source(args)
    check_max_gap(args)
    if args.backend != "jax":  # export + compile (first run) beside the loading, in a helper process
        from acs_jax.api import start_c_build

        start_c_build(src, not args.no_mag)
    paths = expand_inputs(args.inputs, with_origin=True)
    recs = []
    for p, from_dir in tqdm(paths, desc="loading", unit="file", file=sys.stderr, disable=len(paths) < 2):
        try:
            r = load_input(p, args)
            gap_segments(r, args)  # refuses time-stamp gaps (estimate --on-gap split restarts the filter)
            r = prepare_reference(r, p)
        except (CLIError, RecordingError) as e:
            if not from_dir:
                raise
            note(f"warning: skipping {p}: {e}")
            continue
        recs.append(r)
    if not recs:
        raise CLIError(f"no recordings with a reference to evaluate in {', '.join(map(str, args.inputs))}")
    use_mag = not args.no_mag
    no_mag = [r.name for r in recs if not r.has_mag]
    if use_mag and no_mag:
        note(f"no magnetometer in {', '.join(no_mag)}: those run 6-axis (judge them on inclination)")
    with tqdm(total=len(recs), desc="filtering", unit="rec", file=sys.stderr) as bar:
        results = evaluate_recordings(recs, src, None, use_mag, args.batch, bar, backend=args.backend)
    mean = {k: float(np.mean([r[k] for r in results])) for k in _METRICS}
    print(format_table(results, mean))
    if args.json:
        doc = {"params": args.params, "calib": args.calib, "no_mag": args.no_mag, "recordings": results, "mean": mean}
        with atomic_write(args.json) as f:
            json.dump(doc, f, indent=2)
    return 0
