"""``acs-jax report``: run the filter over recordings and write figures + ``index.md``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from acs_jax.recording import Recording, RecordingError

__all__ = ["register", "load_input", "estimate"]


def load_input(path: str | Path, fmt: str | None = None, **kw) -> Recording:
    """Load one INPUT: through :mod:`acs_jax.io.registry` when available, else by suffix."""
    try:
        from acs_jax.io.registry import load_recording
    except ModuleNotFoundError as e:
        if e.name != "acs_jax.io.registry":
            raise
    else:
        return load_recording(path, format=fmt, **kw)
    p = Path(path)
    kind = fmt or ("mcap" if p.is_dir() or p.suffix.lower() == ".mcap" else
                   "npz" if p.suffix.lower() == ".npz" else
                   "broad" if p.suffix.lower() in (".hdf5", ".h5", ".mat") else None)
    if kind == "mcap":
        from acs_jax.io.mcap_io import load_mcap

        return load_mcap(p, **kw)
    if kind == "npz":
        from acs_jax.io.npz import load_npz

        return load_npz(p)
    if kind == "broad":
        from acs_jax.io.broad import load_broad

        return load_broad(p)
    raise RecordingError(f"{p}: unknown recording format (use --format broad|npz|mcap)")


def estimate(rec: Recording, params=None, use_mag: bool = True, backend: str = "auto"):
    """Body→ENU quaternions (N, 4, float64) of the filter over ``rec`` through the fast
    single-lane path (:func:`acs_jax.api.filter_quaternions`: the C filter, or
    :func:`acs_jax.filter.run` in fixed chunks, one compile for every length).

    ``params``: an :class:`acs_jax.api.FilterSource`, a ``FilterParams``, a TOML path or None."""
    import numpy as np

    from acs_jax.api import FilterSource, filter_quaternions

    src = params if isinstance(params, FilterSource) else FilterSource(params)
    q, _, _ = filter_quaternions(src, rec.gyr, rec.acc, rec.mag, rec.temp, rec.dt, use_mag=use_mag, backend=backend)
    return np.asarray(q, np.float64)


def _main(args) -> int:
    from tqdm import tqdm

    from acs_jax.api import FilterSource, SourceError, _index_entry
    from acs_jax.cli.main import CLIError
    from acs_jax.report import load_peers, make_report

    from acs_jax.cli.common import input_files, refuse_output_over_input

    refuse_output_over_input(args.out, input_files(args))
    if Path(args.out).exists() and not Path(args.out).is_dir():
        raise CLIError(f"--out {args.out}: is a file; the report needs a directory")
    try:
        params = FilterSource(args.params)
        if args.params is not None and _index_entry(params.c_key(not args.no_mag)) is None:
            params.load()  # a bad --params file fails before any recording is read (an indexed one was read before)
        peers = load_peers(args.peers) if args.peers else None
    except SourceError as e:
        raise CLIError(f"--{e.option} {e.path}: {e.reason}") from None
    except ValueError as e:
        raise CLIError(str(e)) from None
    kw = {}
    if args.imu_topic is not None:
        kw["imu_topic"] = args.imu_topic
    if args.mag_topic is not None:
        kw["mag_topic"] = args.mag_topic
    if args.time_base != "auto":
        kw["time_base"] = args.time_base
    recs, ests, mags = [], [], []
    for path in tqdm(args.inputs, desc="report", unit="rec", file=sys.stderr, disable=len(args.inputs) < 2):
        rec = load_input(path, args.format, **kw)
        use_mag = rec.has_mag and not args.no_mag
        recs.append(rec)
        ests.append(estimate(rec, params, use_mag, args.backend))
        mags.append(use_mag)
    index = make_report(recs, ests, args.out, peers=peers, title=args.title, used_mag=mags)
    print(f"report: {index}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="figures (attitude, error, peers) and an index.md summary for recordings",
        description="Run the attitude filter over each INPUT and write PNG figures (attitude vs time against the "
        "reference, BROAD-metric error vs time, RMSE bars against peers) and DIR/index.md with the RMSE table.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("inputs", nargs="+", metavar="INPUT", help="recordings: BROAD .hdf5/.mat, .npz, .mcap or ROS 2 bag directories, …")
    p.add_argument("--format", default=None, help="input format when the suffix does not tell (e.g. broad, npz, mcap)")
    p.add_argument("--params", default=None, metavar="FILE", help="filter parameters TOML ([filter] table); defaults if omitted")
    p.add_argument("--no-mag", action="store_true", help="ignore the magnetometer (6D estimate, judged on inclination)")
    p.add_argument("--peers", default=None, metavar="PEERS.json",
                   help="other methods' RMSE: {recording: {peer_name: {total, heading, inclination}}} in degrees")
    p.add_argument("--imu-topic", default=None, help="MCAP input: the IMU topic (default: the only one)")
    p.add_argument("--mag-topic", default=None, help="MCAP input: the magnetometer topic (default: the one in the IMU's frame; '' for none)")
    from acs_jax.cli.common import add_time_base_option

    add_time_base_option(p, " (a re-timed recording's report shows its period, samples lost and receive delays)")
    p.add_argument("--title", default="acs_jax attitude report", help="title of index.md")
    p.add_argument("--backend", choices=("auto", "c", "jax"), default="auto",
                   help="filter implementation: c (compiled C filter), jax, auto (c when a C compiler is found)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created; files inside are replaced)")
    p.set_defaults(func=_main)
