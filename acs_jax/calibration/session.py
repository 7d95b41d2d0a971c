"""Whole sessions: imucal's Ferraris session, and the imu_tk-style multi-pose session (acc + gyro together)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.accel import G_DEFAULT, multipose_acc, six_position
from acs_jax.calibration.errors import CalibrationError
from acs_jax.calibration.gyro import full_turns, multipose_gyr
from acs_jax.calibration.static import DEFAULT_KS, DEFAULT_MIN_POSE_S, MIN_SEPARATION_DEG, pose_report, sweep

__all__ = ["face_means", "ferraris", "multipose", "FACES", "TURNS"]

FACES = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a")
TURNS = ("x_rot", "y_rot", "z_rot")


def face_means(x, sections):
    """Means (P, 3) and their standard errors ``σ/√n`` (P, 3) over each ``(start, stop)`` section."""
    x = np.asarray(x, np.float64)
    parts = [x[a:b] for a, b in sections]
    return (np.array([p.mean(0) for p in parts]), np.array([p.std(0, ddof=1) / np.sqrt(len(p)) for p in parts]))


def ferraris(rec, sections: dict, g: float = G_DEFAULT, angle_deg: float = 360.0, dtype=jnp.float64,
             method: str = "axes"):
    """``(acc_result, gyr_result)``: six-position accelerometer + full-turn gyro from a Ferraris session.

    ``sections``: ``{name: (start, stop)}`` with the six faces and the three turns.
    """
    missing = [k for k in FACES + TURNS if k not in sections]
    if missing:
        raise CalibrationError(f"{rec.source or rec.name}: section list lacks {', '.join(missing)}; a Ferraris session "
                               "needs the six faces x_p..z_a (static) and the turns x_rot, y_rot, z_rot")
    for k in FACES + TURNS:
        a, b = sections[k]
        if not (0 <= a < b <= rec.n):
            raise CalibrationError(f"{rec.source or rec.name}: section {k} = [{a}, {b}) lies outside the {rec.n} samples")
        if not (np.all(np.isfinite(rec.acc[a:b])) and np.all(np.isfinite(rec.gyr[a:b]))):
            raise CalibrationError(f"{rec.source or rec.name}: section {k} has NaN samples; re-record or cut that section")
    means, sem = face_means(rec.acc, [sections[f] for f in FACES])
    acc = six_position(means, FACES, g=g, dtype=dtype, source=rec.source or rec.name, method=method, sem=sem)
    gyr = full_turns(rec.gyr, rec.t, [sections[k] for k in TURNS], [sections[f] for f in FACES], angle_deg=angle_deg,
                     base=acc.calibration, dtype=dtype)
    return acc, gyr


def multipose(rec, g: float = G_DEFAULT, min_pose_s: float = DEFAULT_MIN_POSE_S, window: float | None = None,
              ks=DEFAULT_KS, dtype=jnp.float64, with_gyro: bool = True, expected: int | None = None,
              min_separation_deg: float = MIN_SEPARATION_DEG):
    """``(acc_result, gyr_result | None, report)`` from one continuous recording (Tedaldi et al. 2014).

    Static poses are detected with a window and noise level taken from the session
    (:mod:`acs_jax.calibration.static`): ``min_pose_s`` is the shortest pose to accept,
    ``window`` (s) overrides the detector window, ``expected`` the number of poses recorded
    (a warning when another number is found). ``report`` is :func:`~acs_jax.calibration.static.pose_report`
    (poses, durations, rejected candidates and why, coverage, condition numbers, warnings)
    plus ``baseline_gravity_norm_rms`` (the poses' gravity-norm RMS before calibration).
    """
    src = rec.source or rec.name
    bad = ~(np.all(np.isfinite(rec.acc), 1) & np.all(np.isfinite(rec.gyr), 1))
    if bad.any():
        raise CalibrationError(f"{src}: {int(bad.sum())} row(s) with NaN/inf samples (first at row {int(np.argmax(bad))}); "
                               "remove them or re-record: the static detector needs a continuous recording")
    rate = rec.sample_rate
    sw = sweep(rec.acc, rec.gyr, rate, lambda p: multipose_acc(p.acc_mean, g=g, dtype=dtype, source=src, sem=p.acc_sem), ks=ks,
               min_pose_s=min_pose_s, window=window, min_separation_deg=min_separation_deg, source=src)
    poses, acc = sw.poses, sw.fit
    gyr = None
    if with_gyro:
        _, sem = face_means(rec.acc, poses.intervals)
        gyr = multipose_gyr(rec.gyr, rec.t, poses.intervals, acc.calibration, poses.acc_mean, base=acc.calibration,
                            dtype=dtype, acc_cov=acc.extra["param_cov"], acc_sem=sem)
    rep = pose_report(sw.detection, poses.acc_mean, (acc, gyr), expected)
    rep["baseline_gravity_norm_rms"] = float(np.sqrt(np.mean((np.linalg.norm(poses.acc_mean, axis=1) - g) ** 2)))
    rep["sweep"] = {f"{k:g}": [n, s] for k, (n, s) in sw.scores.items()}
    return acc, gyr, rep
