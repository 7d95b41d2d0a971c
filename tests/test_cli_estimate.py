"""``acs-jax estimate`` and ``acs-jax evaluate``: the output contract, frames, atomicity, metric."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from acs_jax.cli import estimate as est_mod
from acs_jax.cli.main import main
from acs_jax.io import load_recording, save_csv
from acs_jax.recording import Recording
from conftest import FIXTURES, data_root, needs_data

HEADER = "t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg"
FIX = FIXTURES / "broad_02_excerpt.csv"
N_STATIC = 400


def _read_out(path):
    lines = path.read_text().splitlines()
    return lines[0], np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


@pytest.fixture(scope="module")
def static_north(tmp_path_factory):
    """A level sensor at rest, body x north, y east, z down (FRD): in NED its attitude is the identity.

    In ENU the body axes map x→north=(0,1,0), y→east=(1,0,0), z→down=(0,0,−1); specific force
    reads +g up, i.e. (0, 0, −g) in the body; the field (0, 20, −40) µT ENU reads (20, 0, 40).
    """
    d = tmp_path_factory.mktemp("static")
    n = N_STATIC
    t = np.arange(n) / 100.0
    rec = Recording(t=t, gyr=np.zeros((n, 3)), acc=np.tile([0.0, 0.0, -9.81], (n, 1)),
                    mag=np.tile([20.0, 0.0, 40.0], (n, 1)), name="static_north")
    p9, p6 = d / "static9.csv", d / "static6.csv"
    save_csv(rec, p9)
    save_csv(rec.without_mag(), p6)
    return rec, p9, p6


def _run(argv):
    return main([str(a) for a in argv])


def test_help_lists_every_option(capsys):
    for cmd, opts in (("estimate", ["--format", "--params", "--calib", "--no-mag", "--frame", "--imu-topic",
                                    "--mag-topic", "--out", "--backend"]),
                      ("evaluate", ["--format", "--params", "--calib", "--no-mag", "--json", "--batch", "--backend"])):
        with pytest.raises(SystemExit) as e:
            main([cmd, "--help"])
        assert e.value.code == 0
        out = capsys.readouterr().out
        for o in opts:
            assert o in out, (cmd, o)


def test_static_north_enu_vs_ned(static_north, tmp_path):
    rec, p9, _ = static_north
    o_enu, o_ned = tmp_path / "enu.csv", tmp_path / "ned.csv"
    assert _run(["estimate", p9, "--out", o_enu]) == 0
    assert _run(["estimate", p9, "--frame", "ned", "--out", o_ned]) == 0
    h, enu = _read_out(o_enu)
    h2, ned = _read_out(o_ned)
    assert h == HEADER == h2
    assert enu.shape == ned.shape == (N_STATIC, 8)
    np.testing.assert_array_equal(enu[:, 0], rec.t)
    # NED: identity attitude, all angles 0
    np.testing.assert_allclose(np.abs(ned[:, 1]), 1.0, atol=1e-5)
    np.testing.assert_allclose(ned[:, 5:8], 0.0, atol=1e-3)
    # ENU: roll 180 (z down), pitch 0, yaw 90 (x points north = ENU +y)
    np.testing.assert_allclose(np.abs(enu[:, 5]), 180.0, atol=1e-3)
    np.testing.assert_allclose(enu[:, 6], 0.0, atol=1e-3)
    np.testing.assert_allclose(enu[:, 7], 90.0, atol=1e-3)
    # row by row: q_ned = q_(ENU->NED) ⊗ q_enu with q_(ENU->NED) = 180° about (1,1,0)/√2
    c = Rotation.from_rotvec(np.pi * np.array([1.0, 1.0, 0.0]) / np.sqrt(2))
    r_enu = Rotation.from_quat(enu[:, [2, 3, 4, 1]])
    r_ned = Rotation.from_quat(ned[:, [2, 3, 4, 1]])
    assert np.max((c * r_enu * r_ned.inv()).magnitude()) < 1e-5


def test_six_axis_automatic_and_no_mag_flag(static_north, tmp_path, capsys):
    rec, p9, p6 = static_north
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert _run(["estimate", p6, "--frame", "ned", "--out", a]) == 0
    assert "no magnetometer; running 6-axis" in capsys.readouterr().err
    assert _run(["estimate", p9, "--frame", "ned", "--no-mag", "--out", b]) == 0
    _, qa = _read_out(a)
    _, qb = _read_out(b)
    np.testing.assert_array_equal(qa, qb)  # --no-mag is the same as no magnetometer
    np.testing.assert_allclose(qa[:, 5:7], 0.0, atol=1e-3)  # level: roll, pitch 0 whatever the yaw


@pytest.fixture(scope="module")
def fixture_run():
    """The filter called directly on the BROAD excerpt (the reference for the CLI tests)."""
    from acs_jax.filter import FilterConfig, FilterParams, run, to_inputs

    rec = load_recording(FIX)
    p = FilterParams.default()
    q = np.asarray(run(p, FilterConfig(), to_inputs(rec, dtype=p.dtype)).q)
    return rec, q


def test_estimate_equals_filter_run(fixture_run, tmp_path):
    """``--backend jax`` writes exactly the quaternions of ``acs_jax.filter.run`` (float32
    survives the CSV's %.9g), ``--backend c`` the C filter's, equal within float32 rounding."""
    rec, q = fixture_run
    out = tmp_path / "e.csv"
    assert _run(["estimate", FIX, "--backend", "jax", "--out", out]) == 0
    h, tab = _read_out(out)
    assert h == HEADER and tab.shape == (rec.n, 8)
    np.testing.assert_array_equal(tab[:, 0], rec.t)
    np.testing.assert_array_equal(tab[:, 1:5].astype(np.float32), q)
    if importlib.util.find_spec("ctypes") and __import__("shutil").which("gcc"):
        out_c = tmp_path / "c.csv"
        assert _run(["estimate", FIX, "--backend", "c", "--out", out_c]) == 0
        _, tab_c = _read_out(out_c)
        np.testing.assert_array_equal(tab_c[:, 0], rec.t)
        np.testing.assert_allclose(tab_c[:, 1:5], tab[:, 1:5], atol=5e-6)
        assert not np.array_equal(tab_c[:, 1:5], tab[:, 1:5])  # two implementations really ran
    # angles: intrinsic z-y'-x'' (yaw, pitch, roll) of the same quaternion, by scipy
    ypr = Rotation.from_quat(q[:, [1, 2, 3, 0]].astype(np.float64)).as_euler("ZYX", degrees=True)
    np.testing.assert_allclose(tab[:, 5], ypr[:, 2], atol=2e-3)
    np.testing.assert_allclose(tab[:, 6], ypr[:, 1], atol=2e-3)
    np.testing.assert_allclose(tab[:, 7], ypr[:, 0], atol=2e-3)


def test_failed_run_leaves_no_output(fixture_run, tmp_path, monkeypatch):
    # bad input: nothing written, an existing OUT untouched
    lines = FIX.read_text().splitlines()[:300]
    f = lines[100].split(",")
    f[1] = "nan"
    lines[100] = ",".join(f)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.csv"
    assert _run(["estimate", bad, "--out", out]) == 2
    assert not out.exists()
    out.write_text("previous\n")
    assert _run(["estimate", bad, "--out", out]) == 2
    assert out.read_text() == "previous\n"
    # failure half-way through writing: no partial file, no temporary left behind
    calls = {"n": 0}
    orig_rows, orig_write = est_mod._format_rows, est_mod.write_attitude_csv

    def flaky(rows):
        calls["n"] += 1
        if calls["n"] == 3:
            raise RuntimeError("disk full")
        return orig_rows(rows)

    monkeypatch.setattr(est_mod, "_format_rows", flaky)
    monkeypatch.setattr(est_mod, "write_attitude_csv", lambda p, t: orig_write(p, t, block=100))
    out2 = tmp_path / "o2.csv"
    with pytest.raises(RuntimeError, match="disk full"):
        main(["estimate", str(FIX), "--out", str(out2)])
    assert calls["n"] == 3 and not out2.exists()
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.csv", "o.csv"]


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert _run(["estimate", FIX, "--out", tmp_path / "o.txt"]) == 2
    assert "must end in .csv or .mcap" in capsys.readouterr().err
    assert _run(["estimate", tmp_path / "missing.csv", "--out", tmp_path / "o.csv"]) == 2
    assert "no such file" in capsys.readouterr().err
    bad_params = tmp_path / "p.toml"
    bad_params.write_text("[filter]\nnot_a_param = 1.0\n")
    assert _run(["estimate", FIX, "--params", bad_params, "--out", tmp_path / "o.csv"]) == 2
    assert "not_a_param" in capsys.readouterr().err
    if importlib.util.find_spec("acs_jax.calibration.io") is None:
        assert _run(["estimate", FIX, "--calib", bad_params, "--out", tmp_path / "o.csv"]) == 2
        assert "not supported in this build" in capsys.readouterr().err
    if importlib.util.find_spec("acs_jax.io.mcap_io") is None:
        assert _run(["estimate", FIX, "--out", tmp_path / "o.mcap"]) == 2
        assert "MCAP support is not installed in this build" in capsys.readouterr().err
    assert not (tmp_path / "o.csv").exists()
    assert _run(["evaluate", tmp_path / "nothing_here"]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "empty_dir").mkdir()
    assert _run(["evaluate", tmp_path / "empty_dir"]) == 2
    assert "directory holds no recordings" in capsys.readouterr().err


@needs_data("fusion_xio/sensor_data.csv")
def test_estimate_real_fusion(tmp_path):
    src = data_root() / "fusion_xio/sensor_data.csv"
    out = tmp_path / "fusion_att.csv"
    assert _run(["estimate", src, "--out", out]) == 0
    h, tab = _read_out(out)
    rec = load_recording(src)
    assert h == HEADER and tab.shape == (13514, 8)
    np.testing.assert_array_equal(tab[:, 0], rec.t)
    assert np.isfinite(tab).all()
    np.testing.assert_allclose(np.linalg.norm(tab[:, 1:5], axis=1), 1.0, atol=1e-5)


# ------------------------------------------------------------------- evaluate
def test_length_buckets():
    from acs_jax.batch.data import buckets
    from acs_jax.cli.evaluate import COMPILE_COST_SAMPLES

    assert buckets([2000, 1500], compile_cost=200_000) == [(2000, [0, 1])]  # one compile beats padding
    assert buckets([100, 10_000_000], compile_cost=200_000) == [(100, [0]), (10_000_000, [1])]
    lens = [46647, 61000, 50059, 57746]
    assert buckets(lens, COMPILE_COST_SAMPLES) == [(61000, [0, 1, 2, 3])]  # the BROAD trials: one shape


def test_evaluate_cli_matches_direct_metric(fixture_run, tmp_path, capsys):
    """Two recordings padded into one batch: each metric equals the filter run alone on it."""
    from acs_jax.filter import FilterConfig, FilterParams, run, to_inputs
    from acs_jax.metrics import broad_rmse

    rec, q = fixture_run
    short = rec.slice(0, 1500).replace(name="short")
    ps = tmp_path / "short.csv"
    save_csv(short, ps)
    js = tmp_path / "ev.json"
    assert _run(["evaluate", FIX, ps, "--json", js, "--backend", "jax"]) == 0
    out = capsys.readouterr().out
    assert "broad_02_excerpt" in out and "short" in out and "mean (2)" in out
    doc = json.loads(js.read_text())
    p = FilterParams.default()
    q_short = np.asarray(run(p, FilterConfig(), to_inputs(short)).q)
    for r, (rr, qq) in zip(doc["recordings"], ((rec, q), (short, q_short))):
        ref = broad_rmse(qq, rr.quat_ref, rr.eval_mask)
        for k in ("total", "heading", "inclination"):
            assert r[k] == pytest.approx(ref[k], abs=1e-3), (r["name"], k)
        assert r["mode"] == "9D"
    for k in ("total", "heading", "inclination"):
        assert doc["mean"][k] == pytest.approx(np.mean([r[k] for r in doc["recordings"]]))
    # the fixture starts at rest and then moves: the metric is over the movement mask only
    all_samples = broad_rmse(q, rec.quat_ref)["total"]
    assert all_samples != pytest.approx(doc["recordings"][0]["total"], abs=1e-4)


def test_expand_inputs_directory(tmp_path):
    from acs_jax.cli.evaluate import expand_inputs

    for name in ("b.hdf5", "a.csv", "notes.txt", "c.mat"):
        (tmp_path / name).write_text("x")
    assert [p.name for p in expand_inputs([tmp_path])] == ["a.csv", "b.hdf5", "c.mat"]


def test_evaluate_without_reference_errors(tmp_path, capsys):
    js = tmp_path / "ev.json"
    assert _run(["evaluate", FIXTURES / "fusion_sensor_data_excerpt.csv", "--json", js]) == 2
    err = capsys.readouterr().err
    assert "no reference orientation" in err and "fusion_sensor_data_excerpt.csv" in err
    assert not js.exists()


def test_csv_rows_round_trip():
    """The block writer's text reads back as the same float32 (angles, quaternions) and the
    same float64 (t), against Python's own float parsing."""
    rng = np.random.default_rng(3)
    n = 3000
    t = np.concatenate([np.arange(n // 2) / 286.0, 1000.0 + np.cumsum(rng.uniform(1e-3, 1e-2, n - n // 2))])
    q = rng.standard_normal((n, 4)).astype(np.float32)
    q[::7, 1] *= np.float32(1e-6)  # small components keep their 9 significant digits
    a = rng.uniform(-180, 180, (n, 3)).astype(np.float32)
    rows = np.concatenate([t[:, None], q.astype(np.float64), a.astype(np.float64)], axis=1)
    text = est_mod._format_rows(rows[:1500]) + est_mod._format_rows(rows[1500:])
    from acs_jax.io.fastcsv import format_rows_py

    # the compiled formatter (where there is a compiler) and Python's % give the same text
    assert text == format_rows_py(rows)
    ref = "".join(",".join([("%.15g" % r[0]) if float("%.15g" % r[0]) == r[0] else "%.17g" % r[0]]
                           + ["%.9g" % x for x in r[1:]]) + "\n" for r in rows)
    assert text == ref
    back = np.array([[float(v) for v in line.split(",")] for line in text.splitlines()])
    np.testing.assert_array_equal(back[:, 0], t)
    np.testing.assert_array_equal(back[:, 1:5].astype(np.float32), q)
    np.testing.assert_array_equal(back[:, 5:].astype(np.float32), a)
    assert text.splitlines()[1].startswith("0.00349650349650")  # t = 1/286 s: 17 digits where needed
    assert est_mod._format_rows(np.array([[0.25] + [0.5] * 7])) == "0.25" + ",0.5" * 7 + "\n"  # short where they read back
