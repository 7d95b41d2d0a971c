"""``acs-jax firmware-run``: build an exported firmware for the host and run it over a recording."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from acs_jax.cli.main import CLIError

HELP = """Compile the C in DIR (exported by `acs-jax export-firmware`) for this machine with
gcc -std=c99 -Wall -Wextra -pedantic -Wdouble-promotion -Werror -ffp-contract=off -O2 -flto,
run it over INPUT sample by sample and write the attitude as CSV
(t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg; body->ENU), like `acs-jax estimate`."""

FORMATS = ("auto", "broad", "npz")  # built-in fallbacks (without acs_jax.io.registry)


def register(sub) -> None:
    p = sub.add_parser("firmware-run", help="run the exported C filter (host build) over a recording", description=HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", type=Path, metavar="DIR", help="exported firmware directory")
    p.add_argument("input", type=Path, metavar="INPUT", help="recording (BROAD .hdf5/.mat, .csv, .npz, .mcap: any format `acs-jax estimate` reads)")
    try:
        from acs_jax.cli.common import FORMAT_HELP
    except ImportError:
        FORMAT_HELP = f"input format (default: from the file; built in: {', '.join(FORMATS)})"
    p.add_argument("--format", metavar="FMT", default=None, help=FORMAT_HELP)
    p.add_argument("--no-mag", action="store_true", help="ignore the magnetometer (roll/pitch only; yaw from the gyro)")
    p.add_argument("--out", required=True, type=Path, help="output CSV (t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg; ENU)")
    p.set_defaults(func=run)


def write_attitude_csv(path: Path, t, q) -> None:
    """The `acs-jax estimate` CSV (its own writer when available): t, q body→ENU, roll/pitch/yaw in degrees."""
    try:
        from acs_jax.cli.estimate import attitude_table
        from acs_jax.cli.estimate import write_attitude_csv as write
    except ImportError:
        attitude_table = write = None
    if write is not None:
        write(path, attitude_table(t, q, "enu"))
        return
    from acs_jax.atomic import atomic_write
    from acs_jax.rotation import quat_to_rpy

    rpy = np.degrees(np.asarray(quat_to_rpy(np.asarray(q, np.float32)), np.float64))
    data = np.column_stack([np.asarray(t, np.float64), np.asarray(q, np.float64), rpy])
    with atomic_write(path) as f:
        f.write("t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg\n")
        np.savetxt(f, data, delimiter=",", fmt="%.9g")


def run(args) -> int:
    from tqdm import tqdm

    from acs_jax.export.host import CFilter, FirmwareBuildError, build_host
    from acs_jax.filter.inputs import to_inputs

    if args.out.suffix.lower() != ".csv":
        raise CLIError(f"--out {args.out}: must end in .csv")
    from acs_jax.cli.common import input_files, refuse_output_over_input

    refuse_output_over_input(args.out, input_files(args))
    from acs_jax.io import load_recording

    rec = load_recording(args.input, args.format)
    use_mag = (not args.no_mag) and rec.mag is not None
    try:
        lib = build_host(args.dir)
    except FirmwareBuildError as e:
        raise CLIError(str(e).replace("\n", " | ")) from None
    inp = to_inputs(rec)
    # the recording's rate for a schedule set in Hz (the header's correct_every 0): the C
    # derives N at init as FilterConfig.for_dt does, from the median time step
    dts = np.asarray(inp.dt, np.float64)
    dts = dts[np.isfinite(dts) & (dts > 0)]
    rate = 1.0 / float(np.median(dts)) if dts.size else 0.0
    f = CFilter(lib, use_mag=use_mag, sample_rate_hz=rate)
    arrays = [np.asarray(a) for a in (inp.gyr, inp.acc, inp.mag, inp.temp, inp.dt)]
    n, chunk = rec.n, 65536
    qs = []
    with tqdm(total=n, desc="firmware-run", unit="sample", disable=n < 4 * chunk) as bar:
        for s in range(0, n, chunk):
            q, _ = f.run(*(a[s:s + chunk] for a in arrays))
            qs.append(q)
            bar.update(q.shape[0])
    write_attitude_csv(args.out, rec.t, np.concatenate(qs))
    print(f"{args.out}: {n} samples, {'9' if use_mag else '6'}-axis, corrections every {f.correct_every} samples, "
          f"C build {lib}", file=sys.stderr)
    return 0
