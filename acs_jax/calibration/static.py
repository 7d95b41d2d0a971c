"""Static-pose detection that adapts to the session, its coverage report, and the threshold sweep.

**Statistic.** Over a centred window of ``W`` seconds, the variance magnitude of a sensor is
``ς(t) = ‖(var x, var y, var z)‖`` (Tedaldi, Pretto, Menegatti, ICRA 2014, §IV-A). Each
sensor's ``ς`` is divided by its *static level* ``ς₀``, and the motion ratio is the larger of
the accelerometer's and the gyro's: ``r(t) = max(ς_a/ς₀_a, (ς_g + e_g)/ς₀_g)``. A steady
rotation has no gyro variance, so the gyro term adds ``e_g = max(‖ω̄ − b‖ − RATE_FLOOR, 0)²``,
the window's mean rate ``ω̄`` away from the static bias ``b`` (median gyro where the
accelerometer is still), less ``RATE_FLOOR`` = 0.5 °/s so that bias drift is not taken for
motion (gyro in rad/s, as a :class:`~acs_jax.recording.Recording` holds it). A sample is
static where ``r(t) < k``.

**Window from the shortest pose.** ``W = min_pose_s / 3`` (``WINDOW_FRACTION``), so a pose of
``min_pose_s`` still has ``2/3`` of its samples at the centre of an all-static window; a
window always holds at least ``MIN_WINDOW_SAMPLES`` samples, so it works at any rate. A
static run of ``L`` samples spans ``L + n_W − 1`` samples of stillness (its windows'
union): that is the pose's *duration*, and runs whose duration is below
``0.9 · min_pose_s`` are rejected as too short.

**Noise level from the session itself.** ``ς₀`` starts at the 5th percentile of ``ς`` over
the whole recording; twice, it is replaced by the median of ``ς`` over the samples below
``3 ς₀`` (the static population). It is therefore the median static variance, whatever the
noise, the rate, the window or the share of time spent moving (as long as at least ~5 %
of the session is static), and no initial static period is needed. ``ς₀`` is never below
the variance of the readings' quantisation step (``q²/12`` per axis).

**Runs.** Static runs separated by at most one window of samples whose ratio stays below
``3 k`` (noise, not motion) are joined. Two consecutive poses whose gravity directions and
the (bias-free, uncalibrated) gyro rotation between them are both within
``min_separation_deg`` are one pose split by a bump: the shorter is rejected.

**Rejections** are reported from the *candidate* regions, the runs of ``r < 100 k`` lasting at
least half of ``min_pose_s``: a candidate that yields no pose is too short (still for less
than the shortest pose) or moving (still long enough, but with variance above ``k`` times
the static level, e.g. held by hand).

**Sweep** (:func:`sweep`): for each ``k`` of ``ks`` the accelerometer fit is run on the poses
found. Tedaldi keep the ``k`` with the smallest residual RMS, but the RMS of ``n`` residuals of
a ``p``-parameter fit shrinks as ``(n − p)/n`` with fewer poses, so here the score is the
unbiased ``σ̂ = √(Σ r²/(n − p))``; among the ``k`` whose ``σ̂`` is within one standard error
(``σ̂_min (1 + 1/√(2(n − p))``) of the best, the one with the most poses wins.

**Coverage.** With ``u_i`` the unit gravity direction of pose ``i``, the scatter
``S = (1/n) Σ u_i u_iᵀ`` has eigenvalues summing to 1 (1/3 each for an even spread); its
smallest eigenvalue says how much the poses tilt *every* axis (0 when all lie on one
great circle or cluster around one direction). ``max_gap`` is the largest angle from any
direction on the sphere to its nearest pose.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from acs_jax.calibration.errors import CalibrationError

__all__ = ["variance_magnitude", "moving_variance", "static_level", "motion_ratio", "window_samples", "detect_static",
           "find_poses", "Detection", "StaticPoses", "poses_from_intervals", "coverage", "require_coverage", "sweep",
           "SweepResult", "pose_report", "report_lines", "MIN_POSES", "FEW_POSES", "MIN_EIG", "DEFAULT_MIN_POSE_S",
           "WINDOW_FRACTION", "DEFAULT_KS", "MIN_SEPARATION_DEG"]

MIN_POSES = 9               # the full accelerometer model has 9 parameters
FEW_POSES = 15              # fewer than this: the fit works but is weak (warn)
MIN_EIG = 0.03              # smallest scatter eigenvalue accepted (1/3 is ideal)
DEFAULT_MIN_POSE_S = 1.5    # shortest pose accepted by default (s)
WINDOW_FRACTION = 1.0 / 3.0  # detector window as a fraction of the shortest pose
MIN_WINDOW_SAMPLES = 8      # a variance needs a few samples, whatever the rate
DEFAULT_KS = (2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0)   # thresholds, multiples of the static level
MIN_SEPARATION_DEG = 2.0    # consecutive poses closer than this (gravity and rotation) are one pose
ACCEPT_FRACTION = 0.9       # a pose must last at least this fraction of min_pose_s
RATE_FLOOR = np.radians(0.5)   # rad/s: a mean gyro rate this far from the static bias is not yet motion
_BRIDGE = 3.0               # gaps below BRIDGE·k and at most one window long are noise, not motion
_CANDIDATE = 100.0          # candidate regions: ratio below CANDIDATE·k


# ----------------------------------------------------------------------------------------------- statistic
def moving_variance(x, n: int) -> np.ndarray:
    """``ς`` per sample: norm of the per-axis variance over a centred window of ``n`` samples (float64 NumPy).

    Running sums in float64 of the globally de-meaned signal (float32 would lose the small
    static variances); detection is preprocessing, nothing to differentiate.
    """
    return _moving_moments(x, n)[1]


def _moving_moments(x, n: int):
    """``(mean (N, 3), ς (N,))`` over a centred window of ``n`` samples."""
    x = np.asarray(x, np.float64)
    mu = x.mean(0)
    x = x - mu
    n = max(int(n), 2)
    c1 = np.concatenate([np.zeros((1, 3)), np.cumsum(x, axis=0)])
    c2 = np.concatenate([np.zeros((1, 3)), np.cumsum(x * x, axis=0)])
    N = x.shape[0]
    i = np.arange(N)
    lo = np.clip(i - n // 2, 0, N)
    hi = np.clip(i - n // 2 + n, 0, N)
    cnt = np.maximum(hi - lo, 1)[:, None].astype(np.float64)
    m = (c1[hi] - c1[lo]) / cnt
    v = np.maximum((c2[hi] - c2[lo]) / cnt - m * m, 0.0)
    return m + mu, np.linalg.norm(v, axis=-1)


def variance_magnitude(acc, rate: float, window: float) -> np.ndarray:
    """``ς`` over a centred window of ``window`` seconds (see :func:`moving_variance`)."""
    return moving_variance(acc, max(int(round(window * rate)), 2))


def window_samples(rate: float, min_pose_s: float = DEFAULT_MIN_POSE_S, window: float | None = None) -> int:
    """Detector window in samples: ``window`` s if given, else ``WINDOW_FRACTION · min_pose_s``."""
    w = WINDOW_FRACTION * min_pose_s if window is None else window
    return max(int(round(w * rate)), MIN_WINDOW_SAMPLES)


def _quantum_floor(x) -> float:
    """``ς`` of pure quantisation noise (``q²/12`` per axis) when the readings sit on a grid, else 0."""
    x = np.asarray(x, np.float64)
    v = np.zeros(3)
    for j in range(3):
        u = np.unique(x[:200_000, j])
        d = np.diff(u)
        d = d[d > 1e-12 * max(np.abs(u).max(), 1.0)]
        n = min(len(x), 200_000)
        if d.size and len(u) < 0.5 * n and np.allclose(d / d.min(), np.round(d / d.min()), atol=1e-3):
            v[j] = d.min() ** 2 / 12.0
    return float(np.linalg.norm(v))


def static_level(s, floor: float = 0.0) -> float:
    """``ς₀``: the median of ``ς`` over the static population (see module docstring)."""
    s = np.asarray(s, np.float64)
    s = s[np.isfinite(s)]
    if s.size == 0:
        return max(floor, 1e-30)
    lev = float(np.percentile(s, 5))
    for _ in range(2):
        sel = s[s < 3.0 * lev]
        if sel.size:
            lev = float(np.median(sel))
    return float(max(lev, floor, 1e-30))


def motion_ratio(acc, gyr, rate: float, n_window: int) -> tuple[np.ndarray, dict]:
    """``(r, info)``: the motion ratio per sample and ``info = {acc_level, gyr_level}`` (``ς₀`` of each sensor)."""
    sa = moving_variance(acc, n_window)
    la = static_level(sa, _quantum_floor(acc))
    r = sa / la
    info = {"acc_level": la, "gyr_level": None}
    if gyr is not None:
        mg, sg = _moving_moments(gyr, n_window)
        lg = static_level(sg, _quantum_floor(gyr))
        # a steady rotation has no gyro variance: add the squared mean rate above the static bias, less
        # RATE_FLOOR (bias drift is not motion; slower turns move a pose by < 0.25 deg per window)
        still = sa / la < 3.0
        b = np.median(np.asarray(gyr, np.float64)[still] if still.sum() > n_window else gyr, axis=0)
        e = np.maximum(np.linalg.norm(mg - b, axis=1) - RATE_FLOOR, 0.0) ** 2
        r = np.maximum(r, (sg + e) / lg)
        info["gyr_level"] = lg
    return r, info


def _runs(mask: np.ndarray, min_len: int = 1) -> list[tuple[int, int]]:
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int(s), int(e)) for s, e in zip(starts, ends) if e - s >= min_len]


def _bridge(runs, r, k, n_window):
    """Join runs separated by at most ``n_window`` samples whose ratio stays below ``_BRIDGE · k``."""
    out = []
    for a, b in runs:
        if out and a - out[-1][1] <= n_window and np.max(r[out[-1][1]:a]) < _BRIDGE * k:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


# ----------------------------------------------------------------------------------------------- detection
@dataclass
class Detection:
    """Poses found in one recording at one threshold, and the candidates rejected (with the reason)."""

    intervals: list            # accepted poses [(start, stop)], sample indices, stop exclusive, time order
    rejected: list             # [{"start", "stop", "duration_s", "reason"}]
    k: float
    rate: float
    n_window: int
    min_pose_s: float
    levels: dict = field(default_factory=dict)

    @property
    def window_s(self) -> float:
        return self.n_window / self.rate

    def durations(self) -> np.ndarray:
        """Duration of stillness of each pose (s): its static run plus one window."""
        return np.array([(b - a + self.n_window - 1) / self.rate for a, b in self.intervals])


def _angle_deg(u, v) -> float:
    u, v = np.asarray(u, float), np.asarray(v, float)
    c = u @ v / (np.linalg.norm(u) * np.linalg.norm(v))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _separate(acc, gyr, rate, runs, min_sep):
    """Drop the shorter of two consecutive poses with the same orientation; ``(kept, rejected)``."""
    if len(runs) < 2 or min_sep <= 0:
        return runs, []
    acc = np.asarray(acc, np.float64)
    means = [acc[a:b].mean(0) for a, b in runs]
    bias = None
    if gyr is not None:
        gyr = np.asarray(gyr, np.float64)
        bias = np.median(np.concatenate([gyr[a:b] for a, b in runs]), axis=0)
    keep = [0]
    rejected = []
    for i in range(1, len(runs)):
        j = keep[-1]
        ang = _angle_deg(means[j], means[i])
        rot = 0.0
        if bias is not None:
            rot = float(np.degrees(np.linalg.norm((gyr[runs[j][1]:runs[i][0]] - bias).sum(0) / rate)))
        if ang < min_sep and rot < min_sep:
            (a0, b0), (a1, b1) = runs[j], runs[i]
            loser, winner = (i, j) if b1 - a1 <= b0 - a0 else (j, i)
            rejected.append({"start": runs[loser][0], "stop": runs[loser][1],
                             "reason": f"same orientation as the pose at {runs[winner][0] / rate:.1f} s "
                                       f"({ang:.2f} deg apart, {rot:.2f} deg rotation between them)"})
            if loser == j:
                keep[-1] = i
        else:
            keep.append(i)
    return [runs[i] for i in keep], rejected


def _detect(acc, gyr, rate, r, n_window, k, min_pose_s, min_sep, levels) -> Detection:
    min_len = max(int(np.ceil(ACCEPT_FRACTION * min_pose_s * rate)) - (n_window - 1), 1)
    runs = _bridge(_runs(r < k), r, k, n_window)
    poses = [(a, b) for a, b in runs if b - a >= min_len]
    poses, rejected = _separate(acc, gyr, rate, poses, min_sep)
    # candidates: nearly still regions; report those that gave no pose
    min_cand = max(int(round(0.5 * min_pose_s * rate)) - (n_window - 1), 1)
    cands = _runs(r < _CANDIDATE * k, min_cand)
    starts = np.array([a for a, _ in poses] + [a for a in (x["start"] for x in rejected)], dtype=np.int64)
    for a, b in cands:
        if starts.size and np.any((starts >= a) & (starts < b)):
            continue
        dur = (b - a + n_window - 1) / rate
        if dur < ACCEPT_FRACTION * min_pose_s:
            why = f"too short: still for {dur:.2f} s, shorter than the shortest pose ({min_pose_s:g} s, --min-pose-s)"
        else:
            med = float(np.median(r[a:b]))
            why = (f"too much motion: still for {dur:.2f} s, but its variance is {med:.1f}x the session's static "
                   f"noise level (limit {k:g}x)")
        rejected.append({"start": a, "stop": b, "reason": why})
    for x in rejected:
        x["duration_s"] = (x["stop"] - x["start"] + n_window - 1) / rate
    rejected.sort(key=lambda x: x["start"])
    return Detection(poses, rejected, float(k), float(rate), int(n_window), float(min_pose_s), dict(levels))


def _check_finite(acc, gyr=None):
    if not np.all(np.isfinite(acc)) or (gyr is not None and not np.all(np.isfinite(gyr))):
        raise CalibrationError("recording has NaN/inf samples: remove or re-record those rows before calibrating")


def find_poses(acc, rate: float, gyr=None, k: float = 4.0, min_pose_s: float = DEFAULT_MIN_POSE_S,
               window: float | None = None, min_separation_deg: float = MIN_SEPARATION_DEG) -> Detection:
    """Static poses at one threshold ``k`` (multiple of the session's static level); see module docstring."""
    acc = np.asarray(acc, np.float64)
    gyr = None if gyr is None else np.asarray(gyr, np.float64)
    _check_finite(acc, gyr)
    nw = window_samples(rate, min_pose_s, window)
    r, levels = motion_ratio(acc, gyr, rate, nw)
    return _detect(acc, gyr, rate, r, nw, k, min_pose_s, min_separation_deg, levels)


def detect_static(acc, rate: float, gyr=None, k: float = 4.0, min_pose_s: float = DEFAULT_MIN_POSE_S,
                  window: float | None = None, min_duration: float | None = None) -> list[tuple[int, int]]:
    """Static intervals ``[(start, stop), …]`` (sample indices, ``stop`` exclusive).

    ``min_duration`` (s), when given, is the shortest pose (an alias of ``min_pose_s``).
    """
    mp = min_pose_s if min_duration is None else min_duration
    return find_poses(acc, rate, gyr, k=k, min_pose_s=mp, window=window, min_separation_deg=0.0).intervals


@dataclass(frozen=True)
class StaticPoses:
    """Static intervals of a recording with their means (reading units) and sample counts."""

    intervals: list[tuple[int, int]]
    acc_mean: np.ndarray   # (P, 3)
    gyr_mean: np.ndarray   # (P, 3)
    counts: np.ndarray     # (P,)
    acc_sem: np.ndarray | None = None   # (P, 3) standard errors of acc_mean (σ/√n per axis)

    @property
    def n(self) -> int:
        return len(self.intervals)


def poses_from_intervals(acc, gyr, intervals, trim: float = 0.0, rate: float = 1.0) -> StaticPoses:
    """Means of ``acc``/``gyr`` over each interval, dropping ``trim`` s at both ends."""
    acc, gyr = np.asarray(acc, np.float64), np.asarray(gyr, np.float64)
    t = int(round(trim * rate))
    iv = [(a + t, b - t) if b - a > 2 * t + 1 else (a, b) for a, b in intervals]
    am = np.array([acc[a:b].mean(0) for a, b in iv]).reshape(-1, 3)
    gm = np.array([gyr[a:b].mean(0) for a, b in iv]).reshape(-1, 3)
    sem = np.array([acc[a:b].std(0, ddof=1) / np.sqrt(b - a) if b - a > 1 else np.full(3, np.nan)
                    for a, b in iv]).reshape(-1, 3)
    return StaticPoses(list(iv), am, gm, np.array([b - a for a, b in iv]), sem)


# ----------------------------------------------------------------------------------------------- coverage
def _fibonacci_sphere(n: int = 2000) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5**0.5) * i
    return np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], -1)


def coverage(acc_means) -> dict:
    """``{n_poses, eigenvalues, min_eigenvalue, weak_axis, max_gap_deg}`` of the pose directions."""
    a = np.asarray(acc_means, np.float64).reshape(-1, 3)
    n = a.shape[0]
    if n == 0:
        return {"n_poses": 0, "eigenvalues": [0.0, 0.0, 0.0], "min_eigenvalue": 0.0, "weak_axis": [0.0, 0.0, 1.0],
                "max_gap_deg": 180.0}
    u = a / np.linalg.norm(a, axis=1, keepdims=True)
    S = u.T @ u / n
    w, V = np.linalg.eigh(S)
    grid = _fibonacci_sphere()
    gap = np.degrees(np.arccos(np.clip((grid @ u.T).max(1), -1, 1))).max()
    return {"n_poses": n, "eigenvalues": w.tolist(), "min_eigenvalue": float(w[0]), "weak_axis": V[:, 0].tolist(),
            "max_gap_deg": float(gap)}


def _axis_words(v) -> str:
    v = np.asarray(v)
    j = int(np.argmax(np.abs(v)))
    return f"the sensor's {'xyz'[j]} axis (direction [{v[0]:+.2f} {v[1]:+.2f} {v[2]:+.2f}])"


def require_coverage(acc_means, source: str = "session", min_poses: int = MIN_POSES, min_eig: float = MIN_EIG) -> dict:
    """The :func:`coverage` report, or :class:`CalibrationError` saying what to record."""
    rep = coverage(acc_means)
    n = rep["n_poses"]
    if n < min_poses:
        raise CalibrationError(
            f"{source}: found {n} static pose(s), need at least {min_poses}: record {min_poses} or more (20-40 is better) "
            "different orientations, each held still for 2-5 s, turning the sensor between them so that every axis "
            "points up and down at some point")
    if rep["min_eigenvalue"] < min_eig:
        raise CalibrationError(
            f"{source}: the {n} poses are too clustered (smallest scatter eigenvalue {rep['min_eigenvalue']:.3f} "
            f"< {min_eig}; largest gap {rep['max_gap_deg']:.0f} deg): gravity barely ever lay along "
            f"{_axis_words(rep['weak_axis'])}; add poses with that axis pointing up and down, and tilted in between")
    return rep


# ----------------------------------------------------------------------------------------------- sweep
@dataclass(frozen=True)
class SweepResult:
    """What :func:`sweep` chose: the threshold, the poses, the fit on them, and the detection (with rejections)."""

    k: float
    poses: StaticPoses
    fit: object
    detection: Detection
    scores: dict            # {k: (n_poses, sigma_hat or None)}

    def __iter__(self):     # (k, poses, fit), as before
        return iter((self.k, self.poses, self.fit))


def _reason_summary(rejected) -> str:
    from collections import Counter

    c = Counter(x["reason"].split(":")[0] for x in rejected)
    return ", ".join(f"{n} {why}" for why, n in c.most_common())


def _sigma_hat(res, p: int = 9) -> float:
    r = np.asarray(res.residuals, np.float64)
    return float(np.sqrt(np.sum(r**2) / max(r.size - p, 1)))


def sweep(acc, gyr, rate: float, fit, ks=DEFAULT_KS, min_pose_s: float = DEFAULT_MIN_POSE_S,
          window: float | None = None, min_poses: int = MIN_POSES, min_separation_deg: float = MIN_SEPARATION_DEG,
          source: str = "session", n_params: int = 9) -> SweepResult:
    """Threshold sweep: the ``k`` of ``ks`` whose poses give the best accelerometer fit (module docstring).

    ``fit`` maps :class:`StaticPoses` to a result with ``residuals``; thresholds giving fewer
    than ``min_poses`` poses are skipped. Raises :class:`CalibrationError` if none works; the
    message says how many poses were found and why candidates were rejected.
    """
    acc = np.asarray(acc, np.float64)
    gyr = None if gyr is None else np.asarray(gyr, np.float64)
    _check_finite(acc, gyr)
    nw = window_samples(rate, min_pose_s, window)
    r, levels = motion_ratio(acc, gyr, rate, nw)
    from tqdm import tqdm

    tried = []
    scores = {}
    refusal = None
    most = None
    for k in tqdm(ks, desc="static-threshold sweep", file=sys.stderr, leave=False, disable=not sys.stderr.isatty()):
        det = _detect(acc, gyr, rate, r, nw, k, min_pose_s, min_separation_deg, levels)
        if most is None or len(det.intervals) > len(most.intervals):
            most = det
        scores[float(k)] = (len(det.intervals), None)
        if len(det.intervals) < min_poses:
            continue
        poses = poses_from_intervals(acc, acc if gyr is None else gyr, det.intervals)
        try:
            res = fit(poses)
        except CalibrationError as e:
            refusal = e
            continue
        s = _sigma_hat(res, n_params)
        scores[float(k)] = (len(det.intervals), s)
        if np.isfinite(s):
            tried.append((s, k, poses, res, det))
    if not tried:
        if refusal is not None:
            raise refusal
        n = 0 if most is None else len(most.intervals)
        why = "" if most is None or not most.rejected else f"; rejected {_reason_summary(most.rejected)}"
        raise CalibrationError(
            f"{source}: found at most {n} static pose(s) of at least {min_pose_s:g} s (need {min_poses}{why}): record "
            f"{min_poses} or more (20-40 is better) orientations, each held still, every axis up and down, or lower "
            "--min-pose-s if the poses are shorter")
    best = min(t[0] for t in tried)
    n_best = min(tried, key=lambda t: t[0])[3].residuals.size
    tol = best * (1.0 + 1.0 / np.sqrt(2.0 * max(n_best - n_params, 1)))
    ok = [t for t in tried if t[0] <= tol]
    s, k, poses, res, det = max(ok, key=lambda t: (t[2].n, -t[0]))
    return SweepResult(float(k), poses, res, det, scores)


# ----------------------------------------------------------------------------------------------- report
def pose_report(det: Detection, acc_means, fits=(), expected: int | None = None) -> dict:
    """The coverage report: poses found, durations, rejected candidates (why), coverage, condition, warnings."""
    rep = coverage(acc_means)
    rate = det.rate
    dur = det.durations()
    lv = det.levels
    rep.update({
        "min_pose_s": det.min_pose_s, "window_s": det.window_s, "threshold_multiple": det.k,
        "acc_noise": float(np.sqrt(lv["acc_level"] / np.sqrt(3.0))) if lv.get("acc_level") else None,
        "gyr_noise": float(np.sqrt(lv["gyr_level"] / np.sqrt(3.0))) if lv.get("gyr_level") else None,
        "intervals": [[int(a), int(b)] for a, b in det.intervals],
        "durations_s": [float(d) for d in dur],
        "rejected": [{"t0_s": x["start"] / rate, "t1_s": x["stop"] / rate, "duration_s": float(x["duration_s"]),
                      "reason": x["reason"]} for x in det.rejected],
    })
    warns = []
    n = len(det.intervals)
    if expected is not None and n != expected:
        warns.append(f"found {n} poses, expected {expected}")
    if n < MIN_POSES:
        warns.append(f"only {n} poses: the accelerometer model needs at least {MIN_POSES}")
    elif n < FEW_POSES:
        warns.append(f"only {n} poses: the fit is weakly determined; record 20-40")
    short = [x for x in det.rejected if x["reason"].startswith("too short")]
    if short and len(short) >= max(2, n // 4):
        d = np.median([x["duration_s"] for x in short])
        warns.append(f"{len(short)} still periods were shorter than --min-pose-s {det.min_pose_s:g} s "
                     f"(median {d:.2f} s); if those are poses, lower --min-pose-s")
    cond = {}
    for f in fits:
        if f is None:
            continue
        cond[f.kind] = float(f.cond)
        if f.warning:
            warns.append(f.warning)
    rep["condition"] = cond
    rep["warnings"] = warns
    return rep


def report_lines(rep: dict, max_rejected: int = 20) -> list[str]:
    """The coverage report as printable lines."""
    d = np.asarray(rep.get("durations_s", []), float)
    units = "m/s^2, rad/s" if rep.get("gyr_noise") is not None else "m/s^2"
    noise = f"{rep['acc_noise']:.3g}" + (f", {rep['gyr_noise']:.3g}" if rep.get("gyr_noise") is not None else "")
    out = [f"static poses: {rep['n_poses']} found (window {rep['window_s']:.2f} s, threshold "
           f"{rep['threshold_multiple']:g}x the session's static noise {noise} {units}; shortest pose accepted "
           f"{rep['min_pose_s']:g} s)"]
    if d.size:
        out.append(f"  durations (s): min {d.min():.2f}, median {np.median(d):.2f}, max {d.max():.2f}: "
                   + " ".join(f"{x:.1f}" for x in d))
    rej = rep.get("rejected", [])
    if rej:
        out.append(f"  rejected {len(rej)} candidate(s):")
        for x in rej[:max_rejected]:
            out.append(f"    {x['t0_s']:.1f}-{x['t1_s']:.1f} s: {x['reason']}")
        if len(rej) > max_rejected:
            out.append(f"    ... and {len(rej) - max_rejected} more")
    out.append(f"  coverage: min scatter eigenvalue {rep['min_eigenvalue']:.3f}, largest gap {rep['max_gap_deg']:.0f} deg")
    if rep.get("condition"):
        out.append("  condition number: " + ", ".join(f"{k} {v:.3g}" for k, v in rep["condition"].items()))
    for w in rep.get("warnings", []):
        out.append(f"warning: {w}")
    return out
