"""``make_report``: figures and an ``index.md`` summary for a set of recordings and estimates."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from acs_jax.atomic import atomic_write
from acs_jax.recording import Recording
from acs_jax.report.evaluate import Evaluation, evaluate
from acs_jax.report.figures import METRICS, plot_attitude, plot_error, plot_peers, plot_time_base

__all__ = ["make_report", "load_peers"]


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "recording"


def load_peers(path: str | Path) -> dict[str, dict[str, dict[str, float]]]:
    """Read PEERS.json ``{recording: {peer: {total, heading, inclination}}}`` (degrees)."""
    path = Path(path)
    try:
        d = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: invalid JSON ({e})") from None
    if not isinstance(d, dict):
        raise ValueError(f"{path}: expected {{recording: {{peer: {{total, heading, inclination}}}}}}")
    out = {}
    for rec, peers in d.items():
        if not isinstance(peers, dict):
            raise ValueError(f"{path}: entry {rec!r} must map peer names to metric tables")
        out[rec] = {}
        for peer, vals in peers.items():
            if not isinstance(vals, dict) or not any(k in vals for k in METRICS):
                raise ValueError(f"{path}: {rec!r}/{peer!r} must give some of {', '.join(METRICS)} (degrees)")
            out[rec][peer] = {k: float(vals[k]) for k in METRICS if k in vals and vals[k] is not None}
    return out


def _fmt(v) -> str:
    return "–" if v is None or not np.isfinite(v) else f"{v:.3f}"


def make_report(recordings: Sequence[Recording], estimates: Sequence | Mapping, out_dir: str | Path,
                peers: Mapping | str | Path | None = None, title: str = "acs_jax attitude report",
                method: str = "acs_jax", used_mag: Sequence[bool] | bool | None = None) -> Path:
    """Write PNG figures and ``out_dir/index.md`` (plus ``results.json``); return the index path.

    ``estimates``: one (N, 4) body→ENU quaternion array per recording (a sequence in the
    same order, or a mapping by recording name). ``peers``: a PEERS.json path or its dict
    ``{recording: {peer: {total, heading, inclination}}}``; adds a bar chart and table.
    Every number in the tables is the BROAD metric of that recording (:func:`acs_jax.api.broad_rmse_np`).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    recordings = list(recordings)
    if isinstance(estimates, Mapping):
        estimates = [estimates[r.name] for r in recordings]
    estimates = list(estimates)
    if len(estimates) != len(recordings):
        raise ValueError(f"{len(recordings)} recordings but {len(estimates)} estimates")
    if isinstance(peers, (str, Path)):
        peers = load_peers(peers)
    if used_mag is None or isinstance(used_mag, bool):
        used_mag = [r.has_mag if used_mag is None else used_mag for r in recordings]

    evs: list[Evaluation] = []
    figs: list[dict[str, str]] = []
    used: set[str] = set()
    for rec, q, um in zip(recordings, estimates, used_mag):
        ev = evaluate(rec, q, um)
        evs.append(ev)
        slug = _slug(rec.name)
        while slug in used:
            slug += "_"
        used.add(slug)
        f = {"attitude": plot_attitude(ev, out_dir / f"{slug}_attitude.png", method).name}
        if ev.rmse is not None:
            f["error"] = plot_error(ev, out_dir / f"{slug}_error.png").name
        tb = rec.extras.get("time_base")
        if tb and rec.extras.get("t_stamps") is not None and len(rec.extras["t_stamps"]) == rec.n:
            f["time_base"] = plot_time_base(rec.t, rec.extras["t_stamps"], tb["period_s"], tb.get("lost_samples", 0),
                                            ev.name, out_dir / f"{slug}_time_base.png").name
        figs.append(f)

    peer_table = None
    if peers:
        peer_table = {}
        for ev in evs:
            row = dict(peers.get(ev.name, {}))
            if ev.rmse is not None:
                row = {method: ev.rmse, **row}
            if row:
                peer_table[ev.name] = row
        peer_png = plot_peers(peer_table, out_dir / "peers.png").name if peer_table else None

    lines = [f"# {title}", "", f"Attitude estimated by **{method}**, judged with the BROAD metric "
             "(Laidig et al., Data 2021): error quaternion `q_est ⊗ q_ref⁻¹` in the earth frame (ENU), "
             "RMSE over each recording's evaluation samples, in degrees.", "",
             "## RMSE", "", "| recording | samples | duration [s] | magnetometer | total [°] | heading [°] | inclination [°] |",
             "|---|---:|---:|---|---:|---:|---:|"]
    scored = [ev for ev in evs if ev.rmse is not None]
    for ev in evs:
        r = ev.rmse or {}
        lines.append(f"| {ev.name} | {ev.n} | {ev.duration:.1f} | {'yes' if ev.used_mag else 'no (6D)'} | "
                     + " | ".join(_fmt(r.get(k)) for k in METRICS) + " |")
    if len(scored) > 1:
        mean = {k: float(np.mean([ev.rmse[k] for ev in scored])) for k in METRICS}
        lines.append(f"| **mean of {len(scored)}** | | | | " + " | ".join(_fmt(mean[k]) for k in METRICS) + " |")
    if len(scored) < len(evs):
        lines += ["", "–: no reference orientation (or no evaluated sample with one) in that recording."]
    lines += ["", "6D estimates (no magnetometer) are judged on inclination; their heading drifts freely."]
    if peer_table:
        lines += ["", "## Against peers", "", f"![RMSE per recording against peers]({peer_png})", "",
                  "| recording | method | total [°] | heading [°] | inclination [°] |", "|---|---|---:|---:|---:|"]
        for name, row in peer_table.items():
            for m, vals in row.items():
                lines.append(f"| {name} | {m} | " + " | ".join(_fmt(vals.get(k)) for k in METRICS) + " |")
    retimed = [(rec, f) for rec, f in zip(recordings, figs) if "time_base" in f]
    if retimed:
        lines += ["", "## Time base", "",
                  "Time stamps that arrived in bursts (receive times of a buffering link) were re-timed on a steady "
                  "sample clock before the filter (`acs_jax.io.retime`; `--time-base stamps` keeps them):", "",
                  "| recording | period [ms] | rate [Hz] | samples lost | receive delay mean / max [ms] |",
                  "|---|---:|---:|---:|---:|"]
        for rec, _ in retimed:
            tb = rec.extras["time_base"]
            lost = tb.get("lost_samples")
            lost_s = "–" if lost is None else f"{lost} ({100 * tb.get('lost_fraction', 0.0):.1f} %)"
            lines.append(f"| {rec.name} | {1e3 * tb['period_s']:.3f} | {1.0 / tb['period_s']:.2f} | {lost_s} | "
                         f"{1e3 * tb['delay_mean_s']:.0f} / {1e3 * tb['delay_max_s']:.0f} |")
    lines += ["", "## Figures", ""]
    for ev, f in zip(evs, figs):
        lines += [f"### {ev.name}", ""]
        lines.append(f"![{ev.name}: attitude]({f['attitude']})")
        if "error" in f:
            lines += ["", f"![{ev.name}: error]({f['error']})"]
        if "time_base" in f:
            lines += ["", f"![{ev.name}: time base]({f['time_base']})"]
        lines.append("")
    results = {"method": method, "recordings": [{"name": ev.name, "samples": ev.n, "duration_s": ev.duration, "magnetometer": ev.used_mag,
                                                  "rmse_deg": ev.rmse, "figures": f} for ev, f in zip(evs, figs)]}
    if peer_table:
        results["peers"] = peer_table
    with atomic_write(out_dir / "results.json") as f:
        json.dump(results, f, indent=2)
    index = out_dir / "index.md"
    with atomic_write(index) as f:
        f.write("\n".join(lines) + "\n")
    return index
