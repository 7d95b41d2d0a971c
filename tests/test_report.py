"""Reports: figures exist and are PNGs, and the numbers in index.md / results.json are
the BROAD metric of the estimates (analytic cases, and acs_jax.metrics.broad_rmse)."""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from acs_jax.metrics import broad_rmse
from tests.mcap_helpers import synthetic

FIXTURE = Path(__file__).parent / "fixtures" / "imu_small.mcap"


def _earth_rotated(q_wxyz, rotvec):
    """``exp(rotvec) ⊗ q``: the estimate off by a fixed earth-frame rotation."""
    r = Rotation.from_rotvec(rotvec) * Rotation.from_quat(q_wxyz[:, [1, 2, 3, 0]])
    x = r.as_quat()
    return np.concatenate([x[:, 3:], x[:, :3]], axis=1)


def _rows(index: Path) -> dict[str, list[str]]:
    rows = {}
    for line in index.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 7 and cells[1].isdigit():
            rows[cells[0]] = cells
    return rows


def _is_png(p: Path) -> bool:
    return p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and plt.imread(p).ndim == 3


def test_make_report_analytic(tmp_path):
    from acs_jax.report import make_report

    a, b = synthetic(400, seed=1, name="heading_off"), synthetic(300, seed=2, name="tilt_off")
    ea = _earth_rotated(a.quat_ref, [0, 0, np.deg2rad(3.0)])   # heading error 3°, no inclination error
    eb = _earth_rotated(b.quat_ref, [np.deg2rad(2.0), 0, 0])   # inclination error 2°, no heading error
    c = synthetic(100, seed=3, name="no_ref").replace(quat_ref=None)
    peers = {"heading_off": {"madgwick": {"total": 4.0, "heading": 3.5, "inclination": 1.0}}}
    index = make_report([a, b, c], [ea, eb, a.quat_ref[:100]], tmp_path / "rep",
                        peers=peers, title="T")
    d = index.parent
    rows = _rows(index)
    assert float(rows["heading_off"][4]) == pytest.approx(3.0, abs=1e-3) and float(rows["heading_off"][5]) == pytest.approx(3.0, abs=1e-3)
    assert float(rows["heading_off"][6]) == pytest.approx(0.0, abs=1e-3)
    assert float(rows["tilt_off"][6]) == pytest.approx(2.0, abs=1e-3) and float(rows["tilt_off"][5]) == pytest.approx(0.0, abs=1e-3)
    assert rows["no_ref"][4:] == ["–", "–", "–"]
    res = json.loads((d / "results.json").read_text())["recordings"]
    for rec, est, r in zip([a, b], [ea, eb], res):
        assert r["rmse_deg"] == pytest.approx(broad_rmse(est, rec.quat_ref, rec.eval_mask), abs=1e-4)  # float64 vs float32
    for png in ["heading_off_attitude.png", "heading_off_error.png", "tilt_off_attitude.png", "tilt_off_error.png",
                "no_ref_attitude.png", "peers.png"]:
        assert _is_png(d / png), png
        assert f"({png})" in index.read_text()
    assert not (d / "no_ref_error.png").exists()
    text = index.read_text()
    assert text.startswith("# T") and "| heading_off | madgwick | 4.000 | 3.500 | 1.000 |" in text
    assert "**mean of 2**" in text


def test_cli_report_on_mcap(tmp_path):
    from acs_jax.cli.main import main
    from acs_jax.cli.report import load_input
    from acs_jax.filter.files import load_filter
    from acs_jax.filter import run, to_inputs

    peers = tmp_path / "peers.json"
    peers.write_text(json.dumps({"imu_small": {"peer": {"total": 1.0, "heading": 0.5, "inclination": 0.8}}}))
    out = tmp_path / "rep"
    assert main(["report", str(FIXTURE), "--peers", str(peers), "--out", str(out), "--backend", "jax"]) == 0
    rec = load_input(FIXTURE)
    p, cfg = load_filter(None)  # the shipped defaults: the schedule in Hz, resolved by run for the recording
    q = np.asarray(run(p, cfg, to_inputs(rec)).q, np.float64)
    want = broad_rmse(q, rec.quat_ref, rec.eval_mask)  # the JAX metric, float32
    row = _rows(out / "index.md")["imu_small"]
    assert [float(x) for x in row[4:]] == pytest.approx([want[k] for k in ("total", "heading", "inclination")], abs=1.5e-3)
    got = json.loads((out / "results.json").read_text())["recordings"][0]["rmse_deg"]
    assert got == pytest.approx(want, abs=1e-4)
    assert _is_png(out / "imu_small_attitude.png") and _is_png(out / "imu_small_error.png") and _is_png(out / "peers.png")


def test_bad_peers_file(tmp_path):
    from acs_jax.cli.main import main

    bad = tmp_path / "p.json"
    bad.write_text("{not json")
    assert main(["report", str(FIXTURE), "--peers", str(bad), "--out", str(tmp_path / "r")]) == 2
    bad.write_text(json.dumps({"x": {"peer": {"speed": 1}}}))
    assert main(["report", str(FIXTURE), "--peers", str(bad), "--out", str(tmp_path / "r")]) == 2
    assert not (tmp_path / "r").exists()


def test_report_bundle_for_demo(tmp_path):
    from acs_jax.io.mcap_io import load_mcap
    from acs_jax.report import report_bundle

    rec = synthetic(150, seed=9, name="walk 1")
    est = _earth_rotated(rec.quat_ref, [0, np.deg2rad(1.0), 0])
    out = report_bundle([rec], [est], tmp_path / "demo")
    assert out["report"].exists() and out["mcap"].name == "walk_1.mcap"
    back = load_mcap(out["mcap"])
    assert np.array_equal(back.gyr, rec.gyr) and np.array_equal(back.quat_ref, rec.quat_ref)
    assert float(_rows(out["report"])["walk 1"][6]) == pytest.approx(1.0, abs=1e-3)


def test_numpy_metric_and_frames_against_jax_and_scipy():
    """The NumPy twins used by the reports and the fast path: the BROAD metric against
    acs_jax.metrics (float32 JAX), NED<->ENU and roll/pitch/yaw against scipy."""
    from acs_jax.api import broad_rmse_np
    from acs_jax.io.quat_np import enu_to_ned as _enu_to_ned, ned_to_enu as _ned_to_enu, to_rpy as _to_rpy

    rng = np.random.default_rng(5)
    ref = Rotation.random(500, random_state=1)
    est = Rotation.from_rotvec(rng.normal(0, 0.05, (500, 3))) * ref
    qr, qe = ref.as_quat()[:, [3, 0, 1, 2]], est.as_quat()[:, [3, 0, 1, 2]]
    mask = rng.uniform(size=500) > 0.3
    want = broad_rmse(qe, qr, mask)
    got = broad_rmse_np(qe, qr, mask)
    assert got == pytest.approx(want, abs=2e-4)
    assert got["total"] > 1.0  # not a trivial zero
    c = Rotation.from_rotvec(np.pi * np.array([1.0, 1.0, 0.0]) / np.sqrt(2))  # ENU -> NED
    ned = _enu_to_ned(qr)
    np.testing.assert_allclose(np.abs(np.sum(ned * (c * ref).as_quat()[:, [3, 0, 1, 2]], axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(_ned_to_enu(ned), qr, atol=1e-12)
    ypr = ref.as_euler("ZYX")
    np.testing.assert_allclose(_to_rpy(qr), ypr[:, ::-1], atol=1e-9)


def test_report_shows_the_time_base_of_a_retimed_recording(tmp_path):
    # a 100 Hz stream with 5 % of its samples lost and stalls delivered in bursts: the report
    # gives the steady clock's period and the lost samples (the synthetic truth), and a figure
    from acs_jax.io.retime import retime
    from acs_jax.report import make_report
    from acs_jax.recording import Recording

    rng = np.random.default_rng(5)
    n, T = 4000, 0.01
    tau = np.cumsum(np.where(rng.random(n) < 0.05, 2 * T, T))
    t = tau + rng.exponential(0.004, n)
    for s0 in (500, 2000, 3200):
        t[s0:s0 + 40] = tau[s0 + 40] + np.arange(40) * 0.0025
    t = np.maximum.accumulate(t) + np.arange(n) * 1e-7
    true_lost = int(round((tau[-1] - tau[0]) / T)) - (n - 1)
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    rec = retime(Recording(t=t, gyr=np.zeros((n, 3)), acc=acc, name="bursty"))
    plain = synthetic(300, seed=2, name="steady")
    index = make_report([rec, plain], [np.tile([1.0, 0, 0, 0], (n, 1)), plain.quat_ref], tmp_path / "rep")
    text = index.read_text()
    assert "## Time base" in text and "(bursty_time_base.png)" in text and _is_png(index.parent / "bursty_time_base.png")
    row = next(line for line in text.splitlines() if line.startswith("| bursty |") and "%" in line)
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert float(cells[1]) == pytest.approx(10.0, rel=2e-3)
    assert abs(int(cells[3].split()[0]) - true_lost) <= 0.03 * true_lost
    assert not (index.parent / "steady_time_base.png").exists()  # a recording on its own clock: no figure
