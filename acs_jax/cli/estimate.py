"""``acs-jax estimate``: run the attitude filter over one recording and write the attitude.

Output CSV (one row per input sample, header exactly)::

    t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg

``t`` the input's time stamps (s); ``q`` body→earth in the chosen frame (ENU by default,
comparable with BROAD's ``opt_quat``; NED as ``q_ned = q_(ENU→NED) ⊗ q_enu``); roll, pitch,
yaw the z-y'-x'' angles of that frame (:func:`acs_jax.rotation.quat_to_rpy`), in degrees.
An output ending in ``.mcap`` is written by :mod:`acs_jax.io.mcap_io` instead. Outputs
are written atomically: on any error no (partial) file is left.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from acs_jax.cli.common import (add_gap_option, add_input_options, check_max_gap, gap_segments, input_files,
                                 load_calib, load_input, load_params, note, refuse_output_over_input)
from acs_jax.cli.main import CLIError

HEADER = "t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg"
CHUNKED_ABOVE = 1 << 20  # samples; longer recordings run chunk by chunk (bounded memory)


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
    p.set_defaults(func=main)


def estimate_quat(rec, params, calib=None, use_mag: bool = True) -> np.ndarray:
    """Body→ENU quaternions (N, 4) of the filter over ``rec`` (:func:`acs_jax.filter.run`;
    :func:`acs_jax.filter.run_chunked` above ``CHUNKED_ABOVE`` samples)."""
    from acs_jax.filter import run, run_chunked, to_inputs

    x = to_inputs(rec, dtype=params.dtype)
    if rec.n > CHUNKED_ABOVE:
        return np.asarray(run_chunked(params, x, calib, use_mag=use_mag))
    # jax.jit caches per calling form (keywords, explicit defaults): use the plainest one that
    # says what is meant, so a caller's own run(params, inputs) shares the compiled filter
    if calib is None:
        out = run(params, x) if use_mag else run(params, x, use_mag=False)
    else:
        out = run(params, x, calib, use_mag=use_mag)
    return np.asarray(out.q)


def _attitude(q_enu, ned: bool):
    import jax.numpy as jnp

    from acs_jax.rotation import enu_to_ned, quat_to_rpy

    q = enu_to_ned(q_enu) if ned else q_enu
    return q, jnp.rad2deg(quat_to_rpy(q))


_attitude_jit = None


def attitude_table(t, q_enu, frame: str = "enu") -> np.ndarray:
    """Rows ``t, qw, qx, qy, qz, roll_deg, pitch_deg, yaw_deg`` (N, 8) in ``frame``
    (:func:`acs_jax.rotation.enu_to_ned`, :func:`acs_jax.rotation.quat_to_rpy`)."""
    global _attitude_jit
    import jax

    if _attitude_jit is None:  # one compiled kernel instead of ~40 eagerly compiled ops
        _attitude_jit = jax.jit(_attitude, static_argnums=1)
    q, rpy = _attitude_jit(np.asarray(q_enu), frame == "ned")
    return np.concatenate([np.asarray(t, np.float64)[:, None], np.asarray(q, np.float64),
                           np.asarray(rpy, np.float64)], axis=1)


def _format_rows(rows: np.ndarray) -> str:
    return "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)


def write_attitude_csv(path, table: np.ndarray, block: int = 8192) -> None:
    """Write the table atomically (full precision: Python's shortest round-trip repr)."""
    from acs_jax.atomic import atomic_write

    with atomic_write(path) as f:
        f.write(HEADER + "\n")
        for s in range(0, table.shape[0], block):
            f.write(_format_rows(table[s:s + block]))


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
    params = load_params(args.params)
    calib = load_calib(args.calib)
    rec = load_input(args.input, args)
    use_mag = not args.no_mag
    if use_mag and not rec.has_mag:
        note(f"{rec.source or rec.name}: no magnetometer; running 6-axis (roll/pitch absolute, yaw from the gyro)")
        use_mag = False
    pieces = gap_segments(rec, args)  # [rec], or the pieces between time-stamp gaps (--on-gap split)
    q = np.concatenate([estimate_quat(r, params, calib, use_mag) for r in pieces])
    if not np.all(np.isfinite(q)):
        raise CLIError(f"{rec.source or rec.name}: the filter produced non-finite attitudes (check --params/--calib)")
    if mcap_io is not None:
        mcap_io.write_estimate_mcap(args.input, out, rec, q, args.frame)
    else:
        write_attitude_csv(out, attitude_table(rec.t, q, args.frame))
    note(f"{out}: {rec.n} samples, frame {args.frame.upper()}, {'9' if use_mag else '6'}-axis")
    return 0
