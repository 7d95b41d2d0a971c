"""``acs-jax export-firmware``: frozen parameters → C99 firmware directory."""

from __future__ import annotations

import argparse
from pathlib import Path

from acs_jax.cli.main import CLIError

HELP = """Write acs_params.h (every frozen constant as an exact float32 hex literal, with name,
unit and decimal value, the SHA-256 of the parameter file, and the file's [config] as the
defaults of the C's acs_settings) and copy the C99 filter (acs_filter, acs_inputs,
acs_propagate, acs_correct, acs_align, acs_math .h/.c, acs_state.h, acs_settings.h) into
DIR. Build it with any C99 compiler, e.g.
  gcc -std=c99 -O2 -flto -ffp-contract=off -c DIR/acs_*.c"""


def register(sub) -> None:
    p = sub.add_parser("export-firmware", help="export the frozen filter as C99 firmware", description=HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--params", type=Path, default=None,
                   help="parameter TOML with a [filter] table, e.g. a tuned file (default: configs/default.toml; "
                        "with --no-mag configs/default_6d.toml)")
    p.add_argument("--no-mag", action="store_true",
                   help="6-axis firmware: the C's settings default to use_mag = 0, and without --params the "
                        "6-axis defaults (configs/default_6d.toml) are exported")
    p.add_argument("--calib", type=Path, default=None,
                   help="TOML with a [calibration] table (default: the --params file's, if it has one; else identity)")
    p.add_argument("--rate", type=float, default=100.0,
                   help="nominal sample rate in Hz, only for the informational alignment sample counts (default 100)")
    p.add_argument("--out", required=True, type=Path, help="output directory (created if missing)")
    p.set_defaults(func=run)


def _load_calib(path: Path):
    try:
        from acs_jax.calibration.io import load_calibration
    except ModuleNotFoundError as e:
        raise CLIError(f"{path}: cannot read [calibration]: acs_jax.calibration.io is not available ({e.name})") from None
    try:
        return load_calibration(path)
    except (KeyError, ValueError) as e:
        raise CLIError(f"{path}: {e.args[0] if e.args else e}") from None


def run(args) -> int:
    from acs_jax.config import default_params_file, read_toml

    if args.params is None:
        args.params = default_params_file(not args.no_mag)
    from acs_jax.filter.files import load_filter_params
    from acs_jax.export.firmware import export_firmware

    try:
        params = load_filter_params(args.params)
        config = None
        try:
            from acs_jax.filter.files import load_filter_config
        except ImportError:
            load_filter_config = None
        if load_filter_config is not None:
            config = load_filter_config(args.params)
    except (KeyError, ValueError) as e:
        raise CLIError(str(e.args[0] if e.args else e)) from None
    if args.no_mag and config is not None:
        config = config.replace(use_mag=False)
    if not (args.rate > 0):
        raise CLIError(f"--rate must be > 0 Hz, got {args.rate}")
    calib_path = args.calib
    if calib_path is None and "calibration" in read_toml(args.params):
        calib_path = args.params
    notes, extra = [], []
    calib = None
    if calib_path is not None:
        if not calib_path.exists():
            raise FileNotFoundError(f"{calib_path}: no such file")
        calib = _load_calib(calib_path)
        notes.append(f"calibration from {calib_path}")
        if calib_path != args.params:
            extra.append(calib_path)
    written = export_firmware(params, args.out, calib, source=args.params, notes=notes, rate_hz=args.rate,
                              extra_sources=extra, config=config)
    for w in written:
        print(w)
    return 0
