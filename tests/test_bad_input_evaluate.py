"""Issue 16, ``evaluate``: invalid reference quaternions (D3), the ``samples`` column, and a
directory holding files that are not recordings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from acs_jax.cli.main import main
from acs_jax.io import load_recording, save_csv
from conftest import FIXTURES

FIX = FIXTURES / "broad_02_excerpt.csv"


@pytest.fixture(scope="module")
def rec():
    return load_recording(FIX)


def _eval(tmp_path, *inputs, extra=()):
    out = tmp_path / "res.json"
    rc = main(["evaluate", *map(str, inputs), "--json", str(out), *extra])
    return rc, (json.loads(out.read_text()) if rc == 0 else None)


def test_all_zero_reference_is_an_error_not_a_perfect_score(tmp_path, rec, capsys):
    p = tmp_path / "zero_ref.csv"
    save_csv(rec.replace(quat_ref=np.zeros_like(rec.quat_ref)), p)
    rc, _ = _eval(tmp_path, p)
    err = capsys.readouterr().err
    assert rc == 2
    lines = [ln for ln in err.splitlines() if "error" in ln]
    assert len(lines) == 1 and "no valid reference samples" in lines[0] and str(p) in lines[0]


@pytest.mark.parametrize("bad", ["zero", "scaled", "inf"])
def test_invalid_reference_rows_are_left_out(tmp_path, rec, capsys, bad):
    """Half the reference rows invalid: the score equals the one over the valid rows alone
    (same filter output, the evaluation mask cut to them), and a warning counts them."""
    q = rec.quat_ref.copy()
    rows = np.arange(0, rec.n, 2)
    q[rows] = {"zero": 0.0, "scaled": 2.0 * q[rows], "inf": np.inf}[bad]
    p_bad, p_cut = tmp_path / "bad_ref.csv", tmp_path / "cut_mask.csv"
    save_csv(rec.replace(quat_ref=q), p_bad)
    keep = np.ones(rec.n, bool)
    keep[rows] = False
    save_csv(rec.replace(eval_mask=rec.mask() & keep), p_cut)
    rc, got = _eval(tmp_path, p_bad)
    err = capsys.readouterr().err
    assert rc == 0
    if bad != "inf":  # non-finite rows were always "missing"; only non-unit ones are counted
        assert f"{rows.size} of {rec.n} reference rows are not unit quaternions" in err
    rc, want = _eval(tmp_path, p_cut)
    assert rc == 0
    r, w = got["recordings"][0], want["recordings"][0]
    for k in ("total", "heading", "inclination"):
        assert r[k] == pytest.approx(w[k], rel=1e-6), k
    assert r["total"] > 0.1  # a real error, not a perfect score from zero rows
    assert r["n_eval"] == w["n_eval"] == int(np.sum(rec.mask() & keep))


def test_samples_column_counts_evaluated_samples(tmp_path, rec, capsys):
    assert not rec.mask().all()  # the fixture has samples outside the movement phase
    rc, got = _eval(tmp_path, FIX)
    out = capsys.readouterr().out
    assert rc == 0
    n_eval = int(np.sum(rec.mask() & np.all(np.isfinite(rec.quat_ref), axis=1)))
    assert got["recordings"][0]["n_eval"] == n_eval and got["recordings"][0]["n"] == rec.n
    row = next(ln for ln in out.splitlines() if ln.startswith(rec.name))
    assert int(row.split()[2]) == n_eval


def test_directory_skips_files_that_are_not_recordings(tmp_path, rec, capsys):
    d = tmp_path / "recs"
    d.mkdir()
    save_csv(rec, d / "good.csv")
    (d / "notes.csv").write_text("some,random,table\n1,2,3\n")
    (d / "empty.npz").write_bytes(b"")
    save_csv(rec.replace(quat_ref=None), d / "no_ref.csv")
    rc, got = _eval(tmp_path, d)
    err = capsys.readouterr().err
    assert rc == 0
    assert [r["name"] for r in got["recordings"]] == ["good"]
    for name in ("notes.csv", "empty.npz", "no_ref.csv"):
        assert sum(f"warning: skipping {d / name}" in ln for ln in err.splitlines()) == 1, (name, err)
    # named explicitly, a file that is not a recording is still an error
    assert main(["evaluate", str(d / "notes.csv")]) == 2


def test_directory_with_no_usable_recording(tmp_path, capsys):
    d = tmp_path / "junk"
    d.mkdir()
    (d / "a.csv").write_text("x\n1\n")
    assert main(["evaluate", str(d)]) == 2
    assert "no recordings with a reference" in capsys.readouterr().err


def test_metric_leaves_missing_reference_out_of_inclination(rec):
    """broad_rmse with NaN reference rows equals broad_rmse over the other rows only (the
    inclination once counted a missing sample as a zero error)."""
    from acs_jax.metrics import broad_rmse

    rng = np.random.default_rng(3)
    q_est = rec.quat_ref + 0.02 * rng.standard_normal(rec.quat_ref.shape)
    q_est /= np.linalg.norm(q_est, axis=1, keepdims=True)
    q = rec.quat_ref.copy()
    gone = np.arange(0, rec.n, 3)
    q[gone] = np.nan
    keep = np.setdiff1d(np.arange(rec.n), gone)
    a = broad_rmse(q_est.astype(np.float32), q)
    b = broad_rmse(q_est[keep].astype(np.float32), rec.quat_ref[keep])
    for k in ("total", "heading", "inclination"):
        assert a[k] == pytest.approx(b[k], rel=1e-5), k
