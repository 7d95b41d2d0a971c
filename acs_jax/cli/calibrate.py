"""``acs-jax calibrate``: fit sensor calibrations from recorded sessions and apply them.

Subcommands: ``accel``, ``gyro``, ``mag``, ``temperature``, ``ferraris``, ``multipose``, ``apply``.
Every fit writes the ``[calibration]`` table (plus a ``[calibration_report]``) to ``--out``;
``--base`` starts from an existing calibration file so sensors can be calibrated one by one.
"""

from __future__ import annotations

import argparse
import json
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np

from acs_jax.cli.main import CLIError

def _cli(fn):
    """Turn calibration refusals and bad calibration files into one-line CLI errors."""
    import functools

    @functools.wraps(fn)
    def run(args):
        from acs_jax.calibration.errors import CalibrationError

        try:
            return fn(args)
        except CalibrationError as e:
            raise CLIError(str(e)) from None
        except ValueError as e:
            if str(e).startswith(str(getattr(args, "base", None) or getattr(args, "calib", None) or "\0")):
                raise CLIError(str(e)) from None
            raise

    return run


G_HELP = "local gravity magnitude in m/s^2 (default 9.81; the imu_tk session used 9.81744)"


def _scale(s):
    if s is None or s == "auto":
        return s
    try:
        return float(Fraction(s)) if "/" in s else float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number or fraction: {s!r}") from None


def _common(p, gravity=True):
    p.add_argument("--format", default="auto", help="input format: auto (default), imucal, imu_tk, broad, npz, or any "
                   "format of acs_jax.io.registry when present")
    p.add_argument("--rate", type=float, default=None, help="sample rate in Hz for inputs without time stamps "
                   "(imucal CSV: default 102.4)")
    p.add_argument("--acc-scale", type=_scale, default=None, help="raw-count inputs (imu_tk): m/s^2 per count, a number "
                   "or fraction like 9.81744/3700, or 'auto' (isotropic, from the median gravity norm); default nominal")
    p.add_argument("--gyr-scale", type=_scale, default=None, help="raw-count inputs (imu_tk): rad/s per count, e.g. "
                   "1/6258 (default); 'auto' keeps the default and lets the fit find the scale")
    if gravity:
        p.add_argument("--gravity", type=float, default=None, help=G_HELP + " (imu_tk input: 9.81744)")
    p.add_argument("--base", default=None, help="existing calibration TOML to start from (fields not fitted are kept)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="precision of the fit (default float64)")
    p.add_argument("--plot", default=None, metavar="DIR", help="write before/after figures (PNG) into DIR")
    p.add_argument("--out", required=True, help="calibration TOML to write")


def _static_opts(p, min_pose=True):
    if min_pose:
        p.add_argument("--min-pose-s", type=float, default=1.5, metavar="S",
                       help="shortest static pose to accept, in s (default 1.5); the detector window is a third of it")
        p.add_argument("--poses", type=int, default=None, metavar="N",
                       help="number of poses recorded: warn when another number is found")
    p.add_argument("--window", type=float, default=None, help="static-detector window in s (default: from "
                   "--min-pose-s, or a third of --min-duration)")
    p.add_argument("--init", type=float, default=None, help=argparse.SUPPRESS)   # pre-issue-16 option, ignored


def _init_note(args):
    if getattr(args, "init", None) is not None:
        print("note: --init is ignored: the detector's noise level is now estimated from the whole session",
              file=sys.stderr)


def register(subparsers):
    p = subparsers.add_parser("calibrate", help="fit accelerometer/gyro/magnetometer/temperature calibrations",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="what", metavar="WHAT", required=True)

    a = sub.add_parser("accel", help="accelerometer: six-position (with --sections) or multi-pose gravity-norm fit")
    a.add_argument("input")
    a.add_argument("--sections", default=None, help="JSON {name: {start, end}} of the six faces (x_p, x_a, …); "
                   "without it, static poses are detected and the multi-pose fit is used")
    a.add_argument("--six-method", choices=("axes", "lsq"), default="axes", help="six-position solution: 'axes' (closed "
                   "form, bias from the on-axis components; default) or 'lsq' (least squares of all components)")
    _static_opts(a)
    _common(a)
    a.set_defaults(func=_cli(_accel))

    g = sub.add_parser("gyro", help="gyro: rate table (--rates), full turns (--sections with x_rot..), or multi-pose")
    g.add_argument("input")
    g.add_argument("--sections", default=None, help="JSON sections: faces x_p..z_a (static, for the bias) and turns "
                   "x_rot, y_rot, z_rot (full turns)")
    g.add_argument("--rates", default=None, help="JSON {name: {start, end, rate_dps: [wx, wy, wz]}}: rate-table sections "
                   "at known true rates (deg/s)")
    g.add_argument("--turn-angle", type=float, default=360.0, help="angle of each full turn in deg (default 360)")
    _static_opts(g)
    _common(g)
    g.set_defaults(func=_cli(_gyro))

    m = sub.add_parser("mag", help="magnetometer hard/soft iron by a positive-definite ellipsoid fit")
    m.add_argument("input")
    m.add_argument("--field-norm", type=float, default=None, help="local field magnitude in µT (e.g. from WMM); "
                   "default: the mean radius of the data")
    m.add_argument("--dip", action="store_true", help="also report the dip angle against the (calibrated) accelerometer")
    _common(m, gravity=False)
    m.set_defaults(func=_cli(_mag))

    t = sub.add_parser("temperature", help="bias(T)/scale(T) polynomials from a static temperature sweep")
    t.add_argument("input")
    t.add_argument("--degree", type=int, default=2, help="polynomial degree (default 2)")
    t.add_argument("--temp-ref", type=float, default=None, help="reference temperature in °C (default: sweep mean)")
    t.add_argument("--min-duration", type=float, default=5.0, help="shortest static segment in s (default 5)")
    _static_opts(t, min_pose=False)
    _common(t, gravity=False)
    t.set_defaults(func=_cli(_temperature))

    f = sub.add_parser("ferraris", help="imucal's Ferraris session: six faces + three full turns")
    f.add_argument("input")
    f.add_argument("--sections", required=True, help="imucal section list JSON")
    f.add_argument("--turn-angle", type=float, default=360.0, help="angle of each turn in deg (default 360)")
    f.add_argument("--six-method", choices=("axes", "lsq"), default="axes", help="six-position solution (see accel)")
    _common(f)
    f.set_defaults(func=_cli(_ferraris))

    mp = sub.add_parser("multipose", help="accelerometer and gyro together from one multi-pose session (imu_tk style)")
    mp.add_argument("input")
    _static_opts(mp)
    _common(mp)
    mp.set_defaults(func=_cli(_multipose))

    ap = sub.add_parser("apply", help="write the recording corrected by a calibration")
    ap.add_argument("input")
    ap.add_argument("--calib", required=True, help="calibration TOML")
    ap.add_argument("--format", default="auto", help="input format (as for the fits)")
    ap.add_argument("--rate", type=float, default=None, help="sample rate (Hz) for inputs without time stamps")
    ap.add_argument("--acc-scale", type=_scale, default=None, help="as for the fits (raw-count inputs)")
    ap.add_argument("--gyr-scale", type=_scale, default=None, help="as for the fits (raw-count inputs)")
    ap.add_argument("--out", required=True, help="output CSV (imucal layout for imucal input, else t,gyr,acc,mag,temp in SI)")
    ap.set_defaults(func=_cli(_apply))


# ----------------------------------------------------------------------------------------------- inputs
def _detect_format(path: Path, fmt: str) -> str:
    if fmt != "auto":
        return fmt
    if path.is_dir() or "xsens_" in path.name:
        return "imu_tk"
    if path.suffix == ".csv":
        head = path.open().readline()
        if "gyr_x" in head and ("n_samples" in head or "samples" in head):
            return "imucal"
    if path.suffix in (".hdf5", ".h5") or (path.suffix == ".mat" and path.open("rb").read(6) == b"MATLAB"):
        return "broad"
    if path.suffix == ".npz":
        return "npz"
    return "registry"


def load_input(args):
    """The input recording; raw-count formats converted with the nominal (or given) scales."""
    path = Path(args.input)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    fmt = _detect_format(path, args.format)
    if fmt == "imucal":
        from acs_jax.io.imucal import IMUCAL_RATE, load_imucal

        return load_imucal(path, rate=args.rate or IMUCAL_RATE)
    if fmt == "imu_tk":
        from acs_jax.io import imu_tk

        gs = args.gyr_scale if isinstance(args.gyr_scale, float) else imu_tk.NOMINAL_GYR_SCALE
        acs = args.acc_scale if isinstance(args.acc_scale, float) else imu_tk.NOMINAL_ACC_SCALE
        rec = imu_tk.load_imu_tk(path, acc_scale=acs, gyr_scale=gs)
        if args.acc_scale == "auto":
            n = np.median(np.linalg.norm(rec.extras["acc_counts"] - imu_tk.COUNT_OFFSET, axis=1))
            rec = imu_tk.load_imu_tk(path, acc_scale=imu_tk.GRAVITY / n, gyr_scale=gs)
        return rec
    if fmt == "broad":
        from acs_jax.io.broad import load_broad

        return load_broad(path)
    if fmt == "npz":
        from acs_jax.io.npz import load_npz

        return load_npz(path)
    try:
        from acs_jax.io.registry import load_recording
    except ModuleNotFoundError:
        raise CLIError(f"{path}: unknown input format {fmt!r} (known here: imucal, imu_tk, broad, npz)") from None
    return load_recording(path) if fmt == "registry" else load_recording(path, format=fmt)


def _gravity(args, rec) -> float:
    if getattr(args, "gravity", None):
        return args.gravity
    from acs_jax.io.imu_tk import GRAVITY

    return GRAVITY if rec.extras.get("format") == "imu_tk" else 9.81


def _base(args, dtype):
    from acs_jax.calibration import Calibration, load_calibration

    return load_calibration(args.base, dtype) if args.base else Calibration.identity(dtype)


def _dtype(args):
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    return jnp.float64 if args.dtype == "float64" else jnp.float32


def _sections(path, n):
    from acs_jax.io.imucal import load_sections

    s = load_sections(path)
    return s


def _merge(base, result, fields):
    import dataclasses

    return dataclasses.replace(base, **{f: getattr(result.calibration, f).astype(base.acc_M.dtype) for f in fields})


def _finish(args, calib, results, report_extra=None, lines=()):
    from acs_jax.calibration import save_calibration
    from acs_jax.calibration.io import check_matrices

    # the fitted matrices get the checks every loaded file gets (a warning here: the fit is what the session gave)
    for n in check_matrices(calib, str(args.out), force=True)["notes"]:
        if n.startswith("forced: "):
            print(f"warning: {n[len('forced: '):]}; loading {args.out} will need --force-calib", file=sys.stderr)
    rep = list(results)
    if report_extra:
        rep.append(report_extra)
    save_calibration(args.out, calib, rep)
    for r in results:
        print(f"{r.kind}: residual RMS {float(r.rms):.4g}, condition {float(r.cond):.3g}", file=sys.stderr)
        if r.warning:
            print(f"warning: {r.warning}", file=sys.stderr)
    for line in lines:
        print(line, file=sys.stderr)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


# ----------------------------------------------------------------------------------------------- commands
def _accel(args):
    from acs_jax.calibration import multipose_acc, six_position
    from acs_jax.calibration.session import FACES
    from acs_jax.calibration.static import pose_report, report_lines, sweep

    dt = _dtype(args)
    rec = load_input(args)
    g = _gravity(args, rec)
    base = _base(args, dt)
    if args.sections:
        s = _sections(args.sections, rec.n)
        names = [k for k in s if k in FACES] or list(s)
        from acs_jax.calibration.session import face_means

        means, sem = face_means(rec.acc, [s[k] for k in names])
        res = six_position(means, names, g=g, base=base, dtype=dt, source=str(args.input), method=args.six_method, sem=sem)
        rep = {"gravity_norm_rms": float(res.extra["gravity_norm_rms"])}
    else:
        _init_note(args)
        sw = sweep(rec.acc, rec.gyr, rec.sample_rate,
                   lambda p: multipose_acc(p.acc_mean, g=g, base=base, dtype=dt, source=str(args.input), sem=p.acc_sem),
                   min_pose_s=args.min_pose_s, window=args.window, source=str(args.input))
        res, means = sw.fit, sw.poses.acc_mean
        rep = pose_report(sw.detection, means, (res,), args.poses)
        rep["gravity_norm_rms"] = float(res.extra["gravity_norm_rms"])
    calib = _merge(base, res, ("acc_M", "acc_b"))
    if args.plot:
        from acs_jax.calibration.plots import plot_gravity_norms

        plot_gravity_norms(args.plot, means, calib, g)
    lines = report_lines(rep) if "n_poses" in rep else []
    lines.append(f"gravity-norm RMS over {len(means)} poses: {rep['gravity_norm_rms']:.4g} m/s^2")
    return _finish(args, calib, [res], {"poses": _toml_report(rep)} if "n_poses" in rep else
                   {"poses": {"gravity_norm_rms": rep["gravity_norm_rms"]}}, lines)


def _gyro(args):
    import jax.numpy as jnp

    from acs_jax.calibration import full_turns, rate_table
    from acs_jax.calibration.session import FACES, TURNS, multipose
    from acs_jax.calibration.static import report_lines

    dt = _dtype(args)
    rec = load_input(args)
    base = _base(args, dt)
    if args.rates:
        d = json.loads(Path(args.rates).read_text())
        means = np.array([rec.gyr[v["start"]:v["end"]].mean(0) for v in d.values()])
        rates = np.radians(np.array([v["rate_dps"] for v in d.values()], float))
        res = rate_table(rates, means, base=base, dtype=dt)
    elif args.sections:
        s = _sections(args.sections, rec.n)
        missing = [k for k in TURNS if k not in s]
        if missing:
            raise CLIError(f"{args.sections}: lacks turn section(s) {', '.join(missing)}")
        static = [s[k] for k in FACES if k in s]
        if not static:
            raise CLIError(f"{args.sections}: no static section (x_p … z_a) to take the gyro bias from")
        res = full_turns(rec.gyr, rec.t, [s[k] for k in TURNS], static, angle_deg=args.turn_angle, base=base, dtype=dt)
    else:
        g = _gravity(args, rec)
        _init_note(args)
        acc, res, rep = multipose(rec, g=g, min_pose_s=args.min_pose_s, window=args.window, dtype=dt,
                                  expected=args.poses)
        for line in report_lines(rep):
            print(line, file=sys.stderr)
        print("note: the gravity directions come from an accelerometer fit on the same poses (written too only by "
              "'calibrate multipose')", file=sys.stderr)
    calib = _merge(base, res, ("gyr_M", "gyr_b"))
    return _finish(args, calib, [res])


def _mag(args):
    from acs_jax.calibration import dip_angle, ellipsoid_fit

    dt = _dtype(args)
    rec = load_input(args)
    if rec.mag is None:
        raise CLIError(f"{args.input}: recording has no magnetometer")
    base = _base(args, dt)
    res = ellipsoid_fit(rec.mag, field_norm=args.field_norm, base=base, dtype=dt, source=str(args.input))
    calib = _merge(base, res, ("mag_M", "mag_b"))
    lines = [f"field-norm residual RMS {float(res.rms):.4g} (before {float(res.extra['rms_before']):.4g}), "
             f"|h| = {float(res.extra['field_norm']):.4g}"]
    extra = {}
    if args.dip:
        mean, sd = dip_angle(calib, rec.mag, rec.acc)
        lines.append(f"dip angle {mean:.2f} ± {sd:.2f} deg")
        extra = {"dip": {"mean_deg": mean, "std_deg": sd}}
    if args.plot:
        from acs_jax.calibration.plots import plot_ellipsoid

        plot_ellipsoid(args.plot, rec.mag, calib)
    return _finish(args, calib, [res], extra or None, lines)


def _temperature(args):
    import dataclasses

    from acs_jax.calibration import detect_static, fit_temperature
    from acs_jax.calibration.temperature import bin_segments

    dt = _dtype(args)
    rec = load_input(args)
    if rec.temp is None:
        raise CLIError(f"{args.input}: recording has no temperature column")
    base = _base(args, dt)
    _init_note(args)
    iv = detect_static(rec.acc, rec.sample_rate, gyr=rec.gyr, window=args.window, min_pose_s=args.min_duration)
    if not iv:
        raise CLIError(f"{args.input}: no static segment of {args.min_duration} s found; hold the sensor still while the "
                       "temperature changes")
    xa, T, seg = bin_segments(rec.acc, rec.temp, iv)
    xg, _, _ = bin_segments(rec.gyr, rec.temp, iv)
    ra = fit_temperature(xa, T, seg, "acc", args.degree, args.temp_ref, base=base, dtype=dt)
    rg = fit_temperature(xg, T, seg, "gyr", args.degree, float(ra.calibration.temp_ref), fit_scale=False,
                         base=ra.calibration, dtype=dt)
    calib = dataclasses.replace(rg.calibration)
    return _finish(args, calib, [ra, rg], None, [f"{len(iv)} static segment(s), {T.min():.1f}..{T.max():.1f} °C"])


def _ferraris(args):
    from acs_jax.calibration import ferraris
    from acs_jax.calibration.session import FACES

    dt = _dtype(args)
    rec = load_input(args)
    g = _gravity(args, rec)
    s = _sections(args.sections, rec.n)
    acc, gyr = ferraris(rec, s, g=g, angle_deg=args.turn_angle, dtype=dt, method=args.six_method)
    base = _base(args, dt)
    calib = _merge(_merge(base, acc, ("acc_M", "acc_b")), gyr, ("gyr_M", "gyr_b"))
    if args.plot:
        from acs_jax.calibration.plots import plot_gravity_norms

        plot_gravity_norms(args.plot, [rec.acc[a:b].mean(0) for a, b in (s[k] for k in FACES)], calib, g)
    turns = ", ".join(f"{x:.2f}" for x in np.asarray(gyr.extra["turn_angles_deg"]))
    return _finish(args, calib, [acc, gyr], None,
                   [f"gravity-norm RMS over the six faces: {float(acc.extra['gravity_norm_rms']):.4g} m/s^2",
                    f"corrected turn angles: {turns} deg"])


def _multipose(args):
    from acs_jax.calibration.session import multipose
    from acs_jax.calibration.static import report_lines

    dt = _dtype(args)
    rec = load_input(args)
    g = _gravity(args, rec)
    base = _base(args, dt)
    _init_note(args)
    acc, gyr, rep = multipose(rec, g=g, min_pose_s=args.min_pose_s, window=args.window, dtype=dt, expected=args.poses)
    calib = _merge(_merge(base, acc, ("acc_M", "acc_b")), gyr, ("gyr_M", "gyr_b"))
    if args.plot:
        from acs_jax.calibration.plots import plot_gravity_norms
        from acs_jax.calibration.static import poses_from_intervals

        p = poses_from_intervals(rec.acc, rec.gyr, rep["intervals"])
        plot_gravity_norms(args.plot, p.acc_mean, calib, g)
    return _finish(args, calib, [acc, gyr], {"poses": _toml_report(rep)},
                   report_lines(rep) + [f"gravity-norm RMS: {float(acc.extra['gravity_norm_rms']):.4g} m/s^2 "
                                        f"(nominal {rep['baseline_gravity_norm_rms']:.4g})"])


def _toml_report(rep):
    """The pose report as TOML values: scalars and number lists, rejections counted by reason."""
    from collections import Counter

    out = {k: v for k, v in rep.items() if k not in ("intervals", "weak_axis", "eigenvalues", "rejected", "sweep",
                                                     "condition", "warnings") and v is not None}
    out["rejected"] = dict(Counter(x["reason"].split(":")[0].replace(" ", "_") for x in rep.get("rejected", [])))
    out["condition"] = dict(rep.get("condition", {}))
    out["warnings"] = list(rep.get("warnings", []))
    return out


def _apply(args):
    import jax
    import jax.numpy as jnp

    from acs_jax.calibration import correct_acc, correct_gyr, correct_mag

    from acs_jax.calibration.io import MATRICES, read_calibration

    rec = load_input(args)
    with jax.enable_x64(True):
        c, check = read_calibration(args.calib, jnp.float64)
        for name in MATRICES:
            m = check[name]
            print(f"{name}: det {m['det']:.6g}, condition number {m['cond']:.4g}, max |M - I| {m['identity_deviation']:.3g}",
                  file=sys.stderr)
        for n in check["notes"]:
            print(f"note: {n}", file=sys.stderr)
        temp = rec.temp if rec.temp is not None else c.temp_ref
        out = rec.replace(acc=np.asarray(correct_acc(c, rec.acc, temp)), gyr=np.asarray(correct_gyr(c, rec.gyr, temp)),
                          mag=None if rec.mag is None else np.asarray(correct_mag(c, rec.mag)))
    if rec.extras.get("format") == "imucal":
        from acs_jax.io.imucal import save_imucal

        save_imucal(out, args.out)
    else:
        write_csv(out, args.out)
    print(f"wrote {args.out} ({rec.n} samples)", file=sys.stderr)
    return 0


def write_csv(rec, path):
    """Default CSV layout: ``t, gyr_x..z`` (rad/s), ``acc_x..z`` (m/s²), ``mag_x..z`` (µT), ``temp`` (°C) when present."""
    from acs_jax.atomic import atomic_write

    cols, data = ["t"], [rec.t[:, None]]
    for name, a in (("gyr", rec.gyr), ("acc", rec.acc), ("mag", rec.mag)):
        if a is not None:
            cols += [f"{name}_{x}" for x in "xyz"]
            data.append(a)
    if rec.temp is not None:
        cols.append("temp")
        data.append(rec.temp[:, None])
    with atomic_write(path) as f:
        f.write(",".join(cols) + "\n")
        np.savetxt(f, np.concatenate(data, axis=1), delimiter=",", fmt="%.9g")
