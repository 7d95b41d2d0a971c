"""``acs-jax demo``: the whole story on simulated data (no downloads), see :mod:`acs_jax.demo`."""

from __future__ import annotations

import argparse
import sys

__all__ = ["register"]


def _main(args) -> int:
    from tqdm import tqdm

    from acs_jax.cli.main import CLIError
    from acs_jax.demo import run_demo

    if args.seed < 0:
        raise CLIError(f"--seed must be ≥ 0, got {args.seed}")

    def echo(line: str) -> None:
        tqdm.write(line, file=sys.stdout)
        sys.stdout.flush()

    def progress(**kw):
        return tqdm(file=sys.stderr, disable=args.no_progress, **kw)

    run_demo(args.out, quick=args.quick, seed=args.seed, echo=echo, progress=progress)
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "demo",
        help="the whole story on simulated data: simulate, calibrate, tune, evaluate, export, report",
        description="On simulated data only (no downloads): a MuJoCo-MJX hexapod walks with one simulated unit of "
        "the paper's IMU; the unit is calibrated from simulated six-position and rate-table sessions; the filter "
        "is tuned by gradient descent on two thirds of the training walks, keeping the step (the defaults included) that is "
        "best on the other third; default, tuned and Madgwick are scored with the BROAD "
        "metric on fresh walks; the C firmware is exported, built and checked against JAX; a report with figures "
        "and a Foxglove MCAP is written. Steps whose capability is missing from this build are skipped with a "
        "message. About 1.5 minutes and 130 CPU-seconds on a 2-core CPU (--quick: about 1 minute).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", default="acs_jax_demo", metavar="DIR",
                   help="output folder: calib.toml, tuned.toml, firmware/, report/ (index.md, PNGs, MCAP), summary.json")
    p.add_argument("--quick", action="store_true",
                   help="smallest sizes (2+1 walks of 8 s, 10 tuning steps, instead of 6+2 walks of 20 s and 40 "
                   "steps): for CI and a first look")
    p.add_argument("--seed", type=int, default=0, help="seed of the robots, the IMU unit and its noise")
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    p.set_defaults(func=_main)
