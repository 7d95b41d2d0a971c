"""Report figures (matplotlib, Agg backend, PNG): attitude, error, and peers bar chart."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from acs_jax.atomic import atomic_path  # noqa: E402
from acs_jax.report.evaluate import Evaluation  # noqa: E402

__all__ = ["plot_attitude", "plot_error", "plot_peers", "plot_time_base", "METRICS"]

METRICS = ("total", "heading", "inclination")
_MAX_POINTS = 20000


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def _stride(n: int) -> slice:
    return slice(None, None, max(1, n // _MAX_POINTS))


def _shade_unevaluated(ax, t, mask):
    if mask.all():
        return
    m = np.concatenate([[False], ~mask, [False]]).astype(np.int8)
    d = np.flatnonzero(np.diff(m))
    for a, b in zip(d[::2], d[1::2]):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color="0.9", lw=0)


def _break_wraps(y: np.ndarray) -> np.ndarray:
    """Angles with NaN after each ±180° wrap, so the plot draws no vertical line there."""
    y = np.array(y, dtype=np.float64)
    jump = np.flatnonzero(np.abs(np.diff(y)) > 180.0)
    y[jump + 1] = np.nan
    return y


def plot_attitude(ev: Evaluation, path: Path, method: str = "acs_jax") -> Path:
    """Roll, pitch, yaw (°, ENU, z-y'-x'') vs time: estimate and reference."""
    s = _stride(ev.n)
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for k, (ax, lab) in enumerate(zip(axes, ("roll", "pitch", "yaw"))):
        _shade_unevaluated(ax, ev.t, ev.mask)
        if ev.rpy_ref is not None:
            ax.plot(ev.t[s], _break_wraps(ev.rpy_ref[s, k]), color="k", lw=1.0, label="reference")
        ax.plot(ev.t[s], _break_wraps(ev.rpy_est[s, k]), color="tab:blue", lw=0.8, label=method)
        ax.set_ylabel(f"{lab} [°]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(f"{ev.name}: attitude (earth frame ENU{'' if ev.used_mag else ', 6D: no magnetometer'})")
    fig.tight_layout()
    return _save(fig, path)


def plot_error(ev: Evaluation, path: Path) -> Path:
    """Total, heading and inclination error (°, BROAD metric) vs time; grey = not evaluated."""
    s = _stride(ev.n)
    fig, ax = plt.subplots(figsize=(10, 4))
    _shade_unevaluated(ax, ev.t, ev.mask)
    for k, (lab, c) in enumerate(zip(METRICS, ("k", "tab:orange", "tab:green"))):
        ax.plot(ev.t[s], ev.err[k, s], color=c, lw=0.8, label=f"{lab} (RMSE {ev.rmse[lab]:.2f}°)")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("error [°]")
    ax.set_title(f"{ev.name}: error against the reference (BROAD metric)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def plot_peers(table: dict[str, dict[str, dict[str, float]]], path: Path) -> Path:
    """Grouped bars: per recording (x), one bar per method, one panel per metric."""
    recs = list(table)
    methods: list[str] = []
    for r in recs:
        for m in table[r]:
            if m not in methods:
                methods.append(m)
    fig, axes = plt.subplots(len(METRICS), 1, figsize=(max(6, 1.2 * len(recs) + 3), 8), sharex=True)
    width = 0.8 / max(1, len(methods))
    x = np.arange(len(recs))
    for ax, metric in zip(axes, METRICS):
        for j, m in enumerate(methods):
            vals = [table[r].get(m, {}).get(metric, np.nan) for r in recs]
            ax.bar(x + (j - (len(methods) - 1) / 2) * width, vals, width, label=m)
        ax.set_ylabel(f"{metric} RMSE [°]")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8, ncol=min(4, len(methods)))
    axes[-1].set_xticks(x)
    axes[-1].set_xticklabels(recs, rotation=30, ha="right", fontsize=8)
    axes[0].set_title("RMSE per recording against peers (BROAD metric)")
    fig.tight_layout()
    return _save(fig, path)


def plot_time_base(t: np.ndarray, t_stamps: np.ndarray, period_s: float, lost: int, name: str, path: Path) -> Path:
    """A re-timed recording (:mod:`acs_jax.io.retime`): top, each row's receive delay (stamp −
    sample time, ms) against its sample time; bottom, the steps between sample times in
    periods (1: steady; 2, 3, …: samples lost; ¼: the least step, a backlog left bunched);
    ``lost`` the re-timing's count of lost samples (``extras["time_base"]["lost_samples"]``)."""
    t = np.asarray(t, np.float64)
    ts = np.asarray(t_stamps, np.float64)
    t0 = t - t[0]
    delay = 1e3 * ((ts - ts[0]) - t0)
    delay -= delay.min()
    steps = np.diff(t) / period_s
    s = _stride(t.size)
    fig, (a, b) = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True, height_ratios=(2, 1))
    a.plot(t0[s], delay[s], color="tab:blue", lw=0.7)
    a.set_ylabel("receive delay [ms]")
    a.grid(alpha=0.3)
    a.set_title(f"{name}: re-timed on a steady clock of {1e3 * period_s:.2f} ms ({lost} samples lost)")
    b.plot(t0[1:][s], steps[s], ".", ms=2, color="k")
    b.set_ylabel("step [periods]")
    b.set_xlabel("sample time [s]")
    b.set_ylim(0.0, max(3.5, min(float(steps.max()) + 0.5, 10.0)))
    b.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)

