"""``acs-jax estimate``: run the attitude filter over one recording and write the attitude.

Output CSV (one row per input sample, header exactly)::

    t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg

``t`` the input's time stamps (s); ``q`` body→earth in the chosen frame (ENU by default,
comparable with BROAD's ``opt_quat``; NED as ``q_ned = q_(ENU→NED) ⊗ q_enu``); roll, pitch,
yaw the z-y'-x'' angles of that frame (:func:`acs_jax.io.quat_np.to_rpy`), in degrees.
Numbers are written with ``%.9g`` (9 significant digits: every float32 result reads back
exactly), ``t`` with ``%.15g`` where that reads back as the same float64, else ``%.17g``
(:mod:`acs_jax.io.fastcsv`: about 6x faster than Python's formatting).
An output ending in ``.mcap`` is written by :mod:`acs_jax.io.mcap_io` instead. Outputs
are written atomically: on any error no (partial) file is left.

The filter runs through the fast single-lane path (:mod:`acs_jax.api`): ``--backend c``
the compiled C filter (a warm run with the same files does not import JAX), ``jax``
:func:`acs_jax.filter.run` in fixed chunks with JAX's persistent compilation cache,
``auto`` (default) C when a compiler is found.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acs_jax.cli.common import (add_gap_option, add_input_options, check_max_gap, gap_segments, input_files,
                                 load_calib, load_input, note, refuse_output_over_input)
from acs_jax.cli.main import CLIError

HEADER = "t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg"
BACKENDS = ("auto", "c", "jax")


def add_backend_option(p) -> None:
    p.add_argument("--backend", choices=BACKENDS, default="auto",
                   help="filter implementation: c (the exported C filter, compiled once and cached), jax "
                        "(acs_jax.filter.run, compiled once per chunk size and cached), auto: c when a C compiler "
                        "is found, else jax (default auto)")


def filter_source(args):
    """The :class:`acs_jax.api.FilterSource` of ``--params`` / ``--calib`` (files read lazily:
    a warm C run needs only their bytes)."""
    from acs_jax.api import FilterSource

    calib = load_calib(args.calib, getattr(args, "force_calib", False)) if getattr(args, "calib", None) else None
    return FilterSource(getattr(args, "params", None), None, calib)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "estimate",
        help="run the attitude filter over a recording and write the attitude",
        description="Run the attitude filter over one recording and write one row per input sample: "
        f"{HEADER} (quaternion body->earth in the chosen frame, angles in degrees).",
    )
    p.add_argument("input", metavar="INPUT", help="recording file (.hdf5/.mat BROAD, .csv, .npz, .mcap)")
    add_input_options(p)
    add_gap_option(p)
    p.add_argument("--frame", choices=("enu", "ned"), default="enu",
                   help="earth frame of the output quaternion and angles (ENU: yaw counter-clockwise from east; "
                        "NED: yaw clockwise from north); default enu")
    p.add_argument("--out", metavar="OUT", required=True,
                   help="output file: .csv (header above) or .mcap (the input log plus an attitude topic)")
    add_backend_option(p)
    for key, unit in (("gyr", "rad/s"), ("acc", "m/s^2"), ("mag", "uT")):
        p.add_argument(f"--{key}-range", type=float, default=None, metavar=unit.upper().replace("/", "_").replace("^", ""),
                       help=f"the {key} sensor's measurement range per axis ({unit}): readings at it are clipped, "
                            "flagged in a 'clipped' output column and distrusted by the filter (default: the "
                            "file's [config], else detected from the recording: a full-scale value repeated)")
    p.set_defaults(func=main)


def sensor_ranges(args, rec, src):
    """``(src, clipped codes or None)``: the sensor ranges from ``--*-range``, else the
    parameter file's ``[config]``, else detected from the recording (:mod:`acs_jax.io.clipping`);
    with any, the filter runs with them in its config and each clipped sensor gets a warning."""
    from acs_jax.api import FilterSource
    from acs_jax.io.clipping import clip_codes, clip_counts, detect_ranges

    cfg = src.light_config()
    if cfg is None:
        return src, None  # the loader reports the bad file
    given = {k: getattr(args, k, None) for k in ("gyr_range", "acc_range", "mag_range")}
    ranges = {k: (given[k] if given[k] is not None else getattr(cfg, k)) for k in given}
    detected = {k: v for k, v in detect_ranges(rec).items() if ranges.get(k) is None}
    ranges.update(detected)
    ranges = {k: v for k, v in ranges.items() if v is not None}
    if not ranges:
        return src, None
    codes = clip_codes(rec, ranges)
    names = {"gyro": "gyr_range", "accelerometer": "acc_range", "magnetometer": "mag_range"}
    for sensor, n in clip_counts(codes).items():
        key = names[sensor]
        if n:
            how = "detected (a full-scale value repeated)" if key in detected else "given"
            note(f"warning: {rec.source or rec.name}: {sensor} clipped on {n} samples at ±{ranges[key]:g} "
                 f"({how}); the filter distrusts those readings, the 'clipped' column flags them")
    if all(getattr(cfg, k) == v for k, v in ranges.items()):
        return src, codes
    return FilterSource(src.params_spec, cfg.replace(**ranges), src.calib_spec), codes


def estimate_quat(rec, src, calib=None, use_mag: bool = True, backend: str = "auto", info: dict | None = None):
    """Body→ENU quaternions (N, 4, float32) of the filter over ``rec`` (:func:`acs_jax.api.filter_quaternions`).

    ``src``: an :class:`acs_jax.api.FilterSource`, or a ``FilterParams`` (then ``calib``
    applies). ``info`` (a dict) receives ``used_mag`` and ``backend``."""
    from acs_jax.api import FilterSource, SourceError, filter_quaternions

    if not isinstance(src, FilterSource):
        src = FilterSource(src, None, calib)
    try:
        q, used, b = filter_quaternions(src, rec.gyr, rec.acc, rec.mag, rec.temp, rec.dt, use_mag=use_mag,
                                        backend=backend, notes=note)
    except SourceError as e:
        raise CLIError(f"--{e.option} {e.path}: {e.reason}") from None
    if info is not None:
        info.update(used_mag=used, backend=b)
    return q


class AttitudeTable:
    """Rows ``t, qw, qx, qy, qz, roll_deg, pitch_deg, yaw_deg`` in ``frame``, computed block by
    block when sliced (``table[a:b]`` → (k, 8) float64), so a long recording never holds the
    whole table; ``np.asarray(table)`` gives all of it."""

    def __init__(self, t, q_enu, frame: str = "enu", clipped=None):
        self.t, self.q, self.frame = np.asarray(t, np.float64), np.asarray(q_enu), frame
        self.clipped = None if clipped is None else np.asarray(clipped)
        if self.q.shape != (self.t.shape[0], 4):
            raise ValueError(f"attitude table: {self.q.shape[0]} quaternions for {self.t.shape[0]} time stamps")

    @property
    def shape(self):
        return (self.t.shape[0], 8 if self.clipped is None else 9)

    @property
    def header(self) -> str:
        return HEADER if self.clipped is None else HEADER + ",clipped"

    def __len__(self):
        return self.t.shape[0]

    def __getitem__(self, s: slice) -> np.ndarray:
        from acs_jax.api import attitude_in_frame

        q, rpy = attitude_in_frame(self.q[s], self.frame)
        cols = [self.t[s][:, None], q.astype(np.float64), np.rad2deg(rpy.astype(np.float64))]
        if self.clipped is not None:
            cols.append(self.clipped[s].astype(np.float64)[:, None])
        return np.concatenate(cols, axis=1)

    def __array__(self, dtype=None, copy=None):
        a = self[:]
        return a if dtype is None else a.astype(dtype)


def attitude_table(t, q_enu, frame: str = "enu", clipped=None) -> AttitudeTable:
    """Rows ``t, qw, qx, qy, qz, roll_deg, pitch_deg, yaw_deg`` (N, 8) in ``frame``
    (:func:`acs_jax.io.quat_np.enu_to_ned`, :func:`acs_jax.io.quat_np.to_rpy`), as an
    :class:`AttitudeTable` (sliced block by block by the writer)."""
    return AttitudeTable(t, q_enu, frame, clipped)


def _format_rows(rows: np.ndarray) -> str:
    """CSV text of (k, 8) rows (:func:`acs_jax.io.fastcsv.format_rows`: a compiled formatter
    where a C compiler is found, else Python's ``%``, the same text): quaternion and angles
    ``%.9g`` (float32 round trip), ``t`` ``%.15g`` where that reads back, else ``%.17g``."""
    from acs_jax.io.fastcsv import format_rows

    return format_rows(rows, (0,))


def write_attitude_csv(path, table, block: int = 16384) -> None:
    """Write the table (an (N, 8) array or an :class:`AttitudeTable`) atomically, block by block."""
    from acs_jax.atomic import atomic_write

    with atomic_write(path) as f:
        f.write(getattr(table, "header", HEADER) + "\n")
        for s in range(0, table.shape[0], block):
            f.write(_format_rows(np.asarray(table[s:s + block], np.float64)))


def main(args) -> int:
    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".mcap"):
        raise CLIError(f"--out {out}: must end in .csv or .mcap")
    if out.exists() and out.is_dir():
        raise CLIError(f"--out {out}: is a directory")
    refuse_output_over_input(out, input_files(args))
    mcap_io = None
    if out.suffix.lower() == ".mcap":  # fail before the work, not after
        from acs_jax.io.registry import mcap_module

        mcap_io = mcap_module(f"--out {out}")
    check_max_gap(args)
    src = filter_source(args)
    if args.backend != "jax":  # export + compile (first run) beside the loading, in a helper process
        from acs_jax.api import start_c_build

        start_c_build(src, not args.no_mag)
    rec = load_input(args.input, args)
    use_mag = not args.no_mag
    if use_mag and not rec.has_mag:
        note(f"{rec.source or rec.name}: no magnetometer; running 6-axis (roll/pitch absolute, yaw from the gyro)")
        use_mag = False
    src, clipped = sensor_ranges(args, rec, src)
    pieces = gap_segments(rec, args)  # [rec], or the pieces between time-stamp gaps (--on-gap split)
    info: dict = {}
    q = np.concatenate([estimate_quat(r, src, None, use_mag, args.backend, info) for r in pieces])
    use_mag = info.get("used_mag", use_mag)
    if not np.all(np.isfinite(q)):
        raise CLIError(f"{rec.source or rec.name}: the filter produced non-finite attitudes (check --params/--calib)")
    if "t_stamps" in rec.extras:  # re-timed for the filter (--time-base): the rows keep the input's stamps
        rec = rec.replace(t=np.asarray(rec.extras["t_stamps"], np.float64))
    if mcap_io is not None:
        mcap_io.write_estimate_mcap(args.input, out, rec, q, args.frame)
    else:
        write_attitude_csv(out, attitude_table(rec.t, q, args.frame, clipped))
    note(f"{out}: {rec.n} samples, frame {args.frame.upper()}, {'9' if use_mag else '6'}-axis")
    return 0
