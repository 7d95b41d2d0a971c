"""``acs-jax demo --quick`` end to end (in-process, so the JAX compiles are shared), and the
plain skip of steps whose capability is missing from the build.

The numbers are checked against independent facts: the simulator's true sensor errors (the
calibration), the untuned filter on the same walks (tuning must not make the training loss
worse), the JAX filter (the C firmware must agree to 0.01°), and the figures and files a user
is told about must exist.
"""

from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest

from acs_jax import demo
from acs_jax.cli.main import main


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "out"
    rc = main(["demo", "--quick", "--out", str(out), "--no-progress"])
    return rc, out, json.loads((out / "summary.json").read_text())


def test_demo_outputs_exist(quick_run):
    rc, out, s = quick_run
    assert rc == 0
    assert set(s["steps"]) == {"simulate", "calibrate", "tune", "evaluate", "export", "report"}
    for k, p in s["outputs"].items():
        assert p.startswith("/"), k  # absolute paths
        assert (out / p).exists(), (k, p)
    index = (out / "report" / "index.md").read_text()
    pngs = sorted(p.name for p in (out / "report").glob("*.png"))
    assert pngs and all(name in index for name in pngs)
    assert any(p.suffix == ".mcap" for p in (out / "report").iterdir())
    assert (out / "calib.toml").exists()
    for st in s["steps"].values():
        assert st["wall_s"] >= 0 and st["cpu_s"] >= 0


def test_demo_calibration_close_to_truth(quick_run):
    _, out, s = quick_run
    rows = {r["param"]: r for r in s["steps"]["calibrate"]["table"]}
    for ax in "xyz":
        assert abs(rows[f"acc bias {ax} [m/s²]"]["fitted"] - rows[f"acc bias {ax} [m/s²]"]["true"]) < 0.03
        assert abs(rows[f"gyr bias {ax} [°/s]"]["fitted"] - rows[f"gyr bias {ax} [°/s]"]["true"]) < 0.2
        assert abs(rows[f"acc scale {ax} [-]"]["fitted"] - rows[f"acc scale {ax} [-]"]["true"]) < 5e-3
    from acs_jax.calibration.io import load_calibration

    c = load_calibration(out / "calib.toml")
    assert np.allclose(np.asarray(c.acc_b), [rows[f"acc bias {ax} [m/s²]"]["fitted"] for ax in "xyz"], atol=1e-5)


def test_demo_numbers_sane(quick_run):
    _, out, s = quick_run
    table = s["steps"]["evaluate"]["table"]
    for split in ("train", "eval"):
        for method, rows in table[split].items():
            for name, r in rows.items():
                assert all(np.isfinite(r[k]) and 0 <= r[k] < 90 for k in ("total", "heading", "inclination")), (method, name)
    d = table["train"]["default"]["mean"]["total"]
    assert d < 30.0  # the default filter tracks a walking robot (degrees)
    tune = s["steps"]["tune"]
    if tune["available"]:
        assert (out / "tuned.toml").exists()
        assert table["train"]["tuned"]["mean"]["total"] <= d + 0.05
        # the kept step is the evaluated step (step 0, the defaults, included) with the lowest
        # RMSE on the validation walks, which the fit never descended on
        hist = tune["history"]
        assert hist[0]["step"] == 0 and len(hist) >= 2 and tune["val_recordings"]
        assert not set(tune["val_recordings"]) & set(tune["train_recordings"])
        best = min(hist, key=lambda h: h["val_total_rmse_deg"])
        assert tune["best_step"] == best["step"]
        assert tune["val_total_rmse_deg_after"] <= tune["val_total_rmse_deg_before"] + 1e-9
    else:
        assert "not available" in tune["reason"] and "tuned" not in table["train"]
    ex = s["steps"]["export"]
    if ex["available"]:
        assert ex["max_angle_deg"] < 0.01 and ex["agree"]
    else:
        assert "not available" in ex["reason"] or "not found" in ex["reason"]


def test_missing_capabilities_are_reported_not_raised(monkeypatch, tmp_path):
    """Without acs_jax.tune / acs_jax.export / gcc the steps raise Unavailable (run_demo then
    says so and goes on); other import errors still propagate."""
    monkeypatch.setitem(sys.modules, "acs_jax.tune", None)
    monkeypatch.setitem(sys.modules, "acs_jax.tune.madgwick", None)
    monkeypatch.setitem(sys.modules, "acs_jax.export", None)
    with pytest.raises(demo.Unavailable, match="tuning not available"):
        demo.tune([], None, demo.SIZES["quick"], tmp_path)
    with pytest.raises(demo.Unavailable, match="firmware export not available"):
        demo.export(None, None, None, tmp_path, None)
    monkeypatch.delitem(sys.modules, "acs_jax.export")
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    if shutil.which("no-such-compiler-xyz") is None:
        try:
            import acs_jax.export.host  # noqa: F401
        except ModuleNotFoundError:
            pass
        else:
            with pytest.raises(demo.Unavailable, match="not found"):
                demo.export(None, None, None, tmp_path, None)
    with pytest.raises(demo.Unavailable, match="not available"):
        demo._optional("acs_jax.no_such_module", "a capability")
    # a module that is there but whose own dependency is missing is a real error, not a skip
    (tmp_path / "demo_badpkg").mkdir()
    (tmp_path / "demo_badpkg" / "__init__.py").write_text("import no_such_dependency_xyz\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="no_such_dependency_xyz"):
        demo._optional("demo_badpkg", "x")


def test_quat_angle_matches_analytic():
    th = np.array([0.0, 1e-7, 1e-3, 0.5, 3.0])
    q = np.stack([np.cos(th / 2), np.sin(th / 2), 0 * th, 0 * th], -1)
    ident = np.tile([1.0, 0, 0, 0], (th.size, 1))
    assert np.allclose(demo.quat_angle(q, ident), th, rtol=1e-9, atol=1e-15)
    assert np.allclose(demo.quat_angle(-q, ident), th, rtol=1e-9, atol=1e-15)  # q and −q are one rotation


def test_report_says_when_tuning_does_not_carry_over():
    """The evaluate step explains a tuned set that is worse on the held-out walks (and a peer
    ahead of the defaults), and says nothing when the held-out walks agree."""
    from acs_jax.demo import _generalisation_notes

    def rows(*totals):
        d = {f"w{i}": {"total": t} for i, t in enumerate(totals)}
        d["mean"] = {"total": sum(totals) / len(totals)}
        return d

    bad = {"train": {"default": rows(1.6, 1.5), "tuned": rows(1.5, 1.5), "madgwick": rows(1.4, 1.5)},
           "eval": {"default": rows(1.3), "tuned": rows(1.4), "madgwick": rows(2.0)}}
    text = " ".join(_generalisation_notes(bad))
    assert "worse on the held-out walks (1.400° against 1.300°)" in text and "2 training walks" in text
    assert "On the training walks Madgwick is ahead" in text and "held-out walks Madgwick" not in text
    good = {"train": {"default": rows(1.6), "tuned": rows(1.5), "madgwick": rows(1.9)},
            "eval": {"default": rows(1.3), "tuned": rows(1.2), "madgwick": rows(2.0)}}
    assert _generalisation_notes(good) == []


def test_split_walks_keeps_a_validation_walk_and_a_fit_walk():
    """Every third training walk validates (at least one), the rest are fitted (at least one),
    and no walk is in both."""
    walks = [object() for _ in range(7)]
    fit, val = demo.split_walks(walks)
    assert val == [walks[2], walks[5]] and fit == [w for i, w in enumerate(walks) if i not in (2, 5)]
    fit, val = demo.split_walks(walks[:2])
    assert fit == [walks[0]] and val == [walks[1]]
    fit, val = demo.split_walks(walks[:1])
    assert fit == [walks[0]] and val == []
