"""Calibration files, gradients through the corrections, and the refusal messages for bad sessions."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _calib_sim import G, axis_rotations, random_truth, session

from acs_jax.calibration import (Calibration, CalibrationError, correct, correct_acc, load_calibration, multipose,
                                 save_calibration)
from acs_jax.calibration.static import coverage
from acs_jax.config import read_toml, write_toml


def _random_calib(rng, dtype=jnp.float64):
    c = Calibration.identity(dtype)
    r = lambda *s: jnp.asarray(rng.standard_normal(s), dtype)  # noqa: E731
    return dataclasses.replace(c, acc_M=jnp.eye(3, dtype=dtype) + 0.05 * r(3, 3), acc_b=0.1 * r(3),
                               gyr_M=jnp.eye(3, dtype=dtype) + 0.05 * r(3, 3), gyr_b=0.01 * r(3),
                               mag_M=jnp.eye(3, dtype=dtype) + 0.05 * r(3, 3), mag_b=r(3),
                               acc_temp_bias=1e-3 * r(3, 2), acc_temp_scale=1e-4 * r(3, 2),
                               gyr_temp_bias=1e-4 * r(3, 2), gyr_temp_scale=1e-4 * r(3, 2))


def test_toml_roundtrip_keeps_and_ignores_other_tables(tmp_path):
    rng = np.random.default_rng(0)
    with jax.enable_x64(True):
        c = _random_calib(rng)
        p = tmp_path / "calib.toml"
        write_toml(p, {"filter": {"acc_noise": 0.05}})
        save_calibration(p, c, {"note": {"text": "hello"}})
        d = read_toml(p)
        assert d["filter"] == {"acc_noise": 0.05}            # kept
        c2 = load_calibration(p, jnp.float64)                 # [filter] and the report are ignored
        for f in ("acc_M", "acc_b", "gyr_M", "mag_b", "temp_ref", "acc_temp_scale"):
            np.testing.assert_array_equal(np.asarray(getattr(c2, f)), np.asarray(getattr(c, f)))
    bad = tmp_path / "bad.toml"
    write_toml(bad, {"calibration": {"acc_b": [1.0, 2.0]}})
    with pytest.raises(ValueError, match="acc_b has 2 values"):
        load_calibration(bad)


def test_grad_through_corrections_matches_finite_differences():
    rng = np.random.default_rng(1)
    with jax.enable_x64(True):
        c = _random_calib(rng)
        x = jnp.asarray(rng.standard_normal((5, 3)) * 5)
        T = jnp.asarray(25 + 10 * rng.standard_normal(5))

        def loss(cal):
            g, a, m = correct(cal, x * 0.1, x, x * 40, T)
            return jnp.sum(jnp.sin(a)) + jnp.sum(g**2) + jnp.sum(jnp.cos(m / 40))

        gr = jax.jit(jax.grad(loss))(c)
        loss = jax.jit(loss)
        flat, unravel = jax.flatten_util.ravel_pytree(c)
        gflat, _ = jax.flatten_util.ravel_pytree(gr)
        for _ in range(4):
            v = jnp.asarray(rng.standard_normal(flat.shape))
            h = 1e-7
            fd = (loss(unravel(flat + h * v)) - loss(unravel(flat - h * v))) / (2 * h)
            np.testing.assert_allclose(float(gflat @ v), float(fd), rtol=1e-6, atol=1e-8)


@pytest.fixture(scope="module")
def truth():
    return random_truth(np.random.default_rng(11))


def test_refuses_single_pose(truth):
    rng = np.random.default_rng(2)
    rec = session(rng, truth, n_poses=1, static_s=30.0)
    with pytest.raises(CalibrationError, match=r"at most 1 static pose.*orientations"):
        multipose(rec, g=G, with_gyro=False)


def test_refuses_poses_around_one_axis(truth):
    rng = np.random.default_rng(3)
    rec = session(rng, truth, rotations=axis_rotations(0, 12), static_s=3.0)
    rep = coverage([rec.acc[i * 500 + 100: i * 500 + 250].mean(0) for i in range(12)])
    assert rep["min_eigenvalue"] < 0.01 and abs(rep["weak_axis"][0]) > 0.9
    with pytest.raises(CalibrationError, match=r"too clustered.*sensor's x axis"):
        multipose(rec, g=G, window=1.0, with_gyro=False, ks=(4,))


def test_refuses_nan_rows(truth):
    rng = np.random.default_rng(4)
    rec = session(rng, truth, n_poses=10)
    acc = rec.acc.copy()
    acc[123] = np.nan
    with pytest.raises(CalibrationError, match="NaN"):
        multipose(rec.replace(acc=acc), g=G)


def test_cli_refusal_is_one_line(tmp_path, capsys, truth):
    from acs_jax.cli.main import main
    from acs_jax.io.npz import save_npz

    rng = np.random.default_rng(5)
    rec = session(rng, truth, n_poses=1, static_s=20.0)
    save_npz(rec, tmp_path / "one.npz")
    rc = main(["calibrate", "multipose", str(tmp_path / "one.npz"), "--dtype", "float32", "--out", str(tmp_path / "c.toml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "orientations" in err[0]
    assert not (tmp_path / "c.toml").exists()


# ----------------------------------------------------------------------------------------------- D8, D17 (issue 16)
def _write_calib(path, **fields):
    write_toml(path, {"calibration": {k: np.asarray(v, float) for k, v in fields.items()}})
    return path


MIRRORED = np.diag([1.0, 1.0, -1.0]) @ (np.eye(3) + 0.01)          # one axis flipped: det < 0
NEAR_SINGULAR = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.999, 0.02]])   # z axis ~ y axis


def test_matrix_check_reports_det_condition_and_identity_distance(tmp_path):
    from acs_jax.calibration.io import check_matrices, read_calibration

    M = np.array([[1.02, 0.01, -0.02], [0.0, 0.98, 0.015], [0.0, 0.0, 1.01]])
    p = _write_calib(tmp_path / "ok.toml", acc_M=M)
    calib, check = read_calibration(p)
    assert check["acc_M"]["det"] == pytest.approx(np.linalg.det(M))
    assert check["acc_M"]["cond"] == pytest.approx(np.linalg.cond(M))
    assert check["acc_M"]["identity_deviation"] == pytest.approx(0.02)
    assert check["gyr_M"] == {"det": 1.0, "cond": 1.0, "identity_deviation": 0.0} and check["notes"] == []
    # a calibration for raw counts is far from the identity: accepted, with a note
    far = check_matrices(dataclasses.replace(Calibration.identity(), gyr_M=jnp.eye(3) * 6258.0))
    assert far["gyr_M"]["cond"] == pytest.approx(1.0) and "far from the identity" in far["notes"][0]


@pytest.mark.parametrize("name, M, what", [("acc_M", MIRRORED, "mirrored"), ("gyr_M", NEAR_SINGULAR, "near-singular"),
                                           ("mag_M", -np.eye(3), "mirrored")])
def test_mirrored_and_near_singular_matrices_are_refused_unless_forced(tmp_path, name, M, what):
    p = _write_calib(tmp_path / "bad.toml", **{name: M})
    with pytest.raises(CalibrationError, match=rf"^{p}: \[calibration\] {name} is {what}.*--force-calib") as e:
        load_calibration(p)
    assert "\n" not in str(e.value)
    c = load_calibration(p, jnp.float32, force=True)
    np.testing.assert_allclose(np.asarray(getattr(c, name)), M, rtol=1e-6)


@pytest.mark.parametrize("M", [np.diag([1.0, 1.0, 0.0]), np.ones((3, 3)), np.full((3, 3), np.nan)])
def test_singular_matrix_is_refused_on_load_even_when_forced(tmp_path, M):
    p = _write_calib(tmp_path / "sing.toml", acc_M=M)
    for force in (False, True):
        with pytest.raises(CalibrationError, match=rf"^{p}: \[calibration\] acc_M (is singular|has NaN)"):
            load_calibration(p, force=force)


def test_cli_refuses_a_bad_calibration_before_the_run(tmp_path, capsys):
    from acs_jax.cli.main import main
    from conftest import FIXTURES

    fix = FIXTURES / "broad_02_excerpt.csv"
    mir = _write_calib(tmp_path / "mirrored.toml", acc_M=MIRRORED)
    sing = _write_calib(tmp_path / "singular.toml", gyr_M=np.diag([1.0, 0.0, 1.0]))
    for p, extra, what in ((mir, [], "acc_M is mirrored"), (sing, ["--force-calib"], "gyr_M is singular")):
        rc = main(["estimate", str(fix), "--calib", str(p), "--out", str(tmp_path / "o.csv")] + extra)
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and str(p) in err[0] and what in err[0], err
        assert not (tmp_path / "o.csv").exists()
    from acs_jax.cli.common import load_calib

    c = load_calib(str(mir), force=True)                          # forced: used, with a note
    assert np.asarray(c.acc_M)[2, 2] < 0 and "forced: acc_M is mirrored" in capsys.readouterr().err


def test_loading_and_applying_a_valid_calibration_warns_nothing(tmp_path, recwarn):
    """D17: no JAX 'float64 not available' UserWarning when x64 is off (the default of every CLI run)."""
    import warnings

    rng = np.random.default_rng(3)
    with jax.enable_x64(True):
        c = _random_calib(rng)
        save_calibration(tmp_path / "c.toml", c)
    warnings.simplefilter("always")
    assert not jax.config.jax_enable_x64
    from acs_jax.cli.common import load_calib

    for cal in (load_calib(str(tmp_path / "c.toml")), load_calibration(tmp_path / "c.toml", jnp.float64),
                Calibration.identity(jnp.float64), c.astype(jnp.float64)):
        x = jnp.ones((4, 3), jnp.float32)
        g, a, m = correct(cal, x, x, x, jnp.full(4, 30.0, jnp.float32))
        assert a.dtype == jnp.float32 and np.all(np.isfinite(np.asarray(a)))
    assert [str(w.message) for w in recwarn.list] == []


def test_calibration_does_not_import_the_simulator():
    """acs_jax.calibration sits below acs_jax.sim (issue 14): importing it must not pull the simulator in."""
    import subprocess
    import sys

    code = ("import sys, acs_jax.calibration, acs_jax.calibration.io; "
            "print(sorted(m for m in sys.modules if m.startswith(('acs_jax.sim', 'acs_jax.filter', 'acs_jax.io', "
            "'acs_jax.cli', 'acs_jax.batch', 'acs_jax.tune'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"


@pytest.mark.slow
def test_estimate_with_a_valid_calib_prints_no_warning(tmp_path, capsys, recwarn):
    """D17 end to end: `acs-jax estimate --calib valid.toml` (x64 off, as every CLI run) warns nothing."""
    import warnings

    from acs_jax.cli.main import main
    from conftest import FIXTURES

    warnings.simplefilter("always")
    p = _write_calib(tmp_path / "valid.toml", acc_M=np.eye(3) * 1.01, gyr_b=[0.01, 0.0, -0.01])
    assert main(["estimate", str(FIXTURES / "broad_02_excerpt.csv"), "--calib", str(p), "--backend", "jax",
                 "--out", str(tmp_path / "o.csv")]) == 0
    err = capsys.readouterr().err
    assert "Warning" not in err and [str(w.message) for w in recwarn.list] == []
