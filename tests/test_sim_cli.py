"""``acs-jax simulate`` and ``acs-jax reproduce-paper`` end to end, at small sizes."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from acs_jax.cli.main import main
from acs_jax.config import CONFIG_DIR
from acs_jax.io.npz import load_npz
from acs_jax.sim.scenarios import list_scenarios

MINE = ("acs_jax.sim.rigs", "acs_jax.sim.experiments", "acs_jax.sim.disturbances", "acs_jax.sim.hand_motion")


@pytest.fixture(scope="module")
def small_preset(tmp_path_factory):
    """The NESL-ARS preset at 25 Hz out / 50 Hz simulated, to keep the runs tiny."""
    text = (CONFIG_DIR / "sensors" / "nesl_ars.toml").read_text()
    text = text.replace("rate_hz = 50.0", "rate_hz = 25.0").replace("oversample = 10", "oversample = 2")
    p = tmp_path_factory.mktemp("preset") / "small.toml"
    p.write_text(text)
    return str(p)


def test_list_names_every_scenario(capsys):
    assert main(["simulate", "--list"]) == 0
    out = capsys.readouterr().out
    for s in list_scenarios():
        assert s.name in out
    for name in ("static", "six_position", "rate_table", "temperature_sweep", "multipose", "paper_static",
                 "paper_roll_step", "paper_pitch_steps", "paper_centripetal", "paper_yaw",
                 # the generalisation benchmark's simulated scenarios
                 "dipoles_passing", "ferrous_surroundings", "field_step", "magnet_attached", "hand_clean", "hand_ferrous"):
        assert name in out


@pytest.mark.parametrize("name", [s.name for s in list_scenarios() if s.make.__module__ in MINE])
def test_every_scenario_runs_from_cli(name, small_preset, tmp_path):
    out = tmp_path / f"{name}.npz"
    assert main(["simulate", name, "--sensor", small_preset, "--seconds", "5", "--seed", "1", "--out", str(out)]) == 0
    rec = load_npz(out)
    assert rec.sample_rate == pytest.approx(25.0, rel=1e-6)
    assert rec.has_ref and rec.has_mag and rec.temp is not None
    assert np.all(np.isfinite(rec.gyr)) and np.all(np.isfinite(rec.acc))
    np.testing.assert_allclose(np.linalg.norm(rec.quat_ref, axis=1), 1.0, atol=1e-9)
    assert rec.extras["err_acc_M"].shape == (3, 3) and rec.extras["sensor"] == "nesl_ars"
    for _, a, b in rec.extras["sections"]:
        assert 0 <= a <= b <= rec.n


def test_benchmark_scenario_from_cli_is_the_benchmarks_trial(tmp_path):
    """``acs-jax simulate hand_ferrous --sensor bmi088 --rate 107`` gives the motion and field of the
    benchmark's trial of that seed (acs_jax.sim.hand_motion.hand_ideal), on a steady 107 Hz clock."""
    from acs_jax.sim.hand_motion import hand_ideal

    out = tmp_path / "hf.npz"
    assert main(["simulate", "hand_ferrous", "--sensor", "bmi088", "--rate", "107", "--seconds", "8", "--seed", "2",
                 "--out", str(out)]) == 0
    rec = load_npz(out)
    np.testing.assert_allclose(np.diff(rec.t), 1 / 107.0, rtol=1e-9)
    ideal = hand_ideal("hand_ferrous", 8.0, 2, sim_hz=535.0)  # the CLI simulates at rate × the preset's oversample (5)
    np.testing.assert_allclose(rec.quat_ref, ideal.quat[::5][: rec.n], atol=1e-12)
    assert np.abs(rec.gyr).max() > 3.0  # it moves fast


def test_same_seed_same_output_and_units(small_preset, tmp_path):
    args = ["simulate", "paper_roll_step", "--sensor", small_preset, "--seconds", "14"]
    main(args + ["--seed", "3", "--out", str(tmp_path / "a.npz")])
    main(args + ["--seed", "3", "--out", str(tmp_path / "b.npz")])
    main(args + ["--seed", "4", "--out", str(tmp_path / "c.npz")])
    a, b, c = (load_npz(tmp_path / f"{k}.npz") for k in "abc")
    np.testing.assert_array_equal(a.gyr, b.gyr)
    np.testing.assert_array_equal(a.extras["err_gyr_b"], b.extras["err_gyr_b"])
    assert not np.array_equal(a.gyr, c.gyr)
    # a population: unit 0 is the single-unit run of the same seed, unit 1 another unit
    assert main(args + ["--seed", "3", "--units", "2", "--out", str(tmp_path / "p.npz"),
                        "--calib-out", str(tmp_path / "cal.toml")]) == 0
    u0, u1 = load_npz(tmp_path / "p_unit0.npz"), load_npz(tmp_path / "p_unit1.npz")
    np.testing.assert_array_equal(u0.acc, a.acc)
    assert not np.allclose(u0.extras["err_acc_b"], u1.extras["err_acc_b"])
    cal = tomllib.loads((tmp_path / "cal_unit1.toml").read_text())["calibration"]
    np.testing.assert_allclose(cal["acc_M"], u1.extras["err_acc_M"], rtol=1e-6)


def test_cli_errors_are_one_line(small_preset, tmp_path, capsys):
    assert main(["simulate", "no_such_scenario", "--out", str(tmp_path / "x.npz")]) == 2
    assert main(["simulate", "static", "--opt", "bogus=1", "--out", str(tmp_path / "x.npz")]) == 2
    assert main(["simulate", "static", "--sensor", "no_such_preset", "--out", str(tmp_path / "x.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("acs-jax simulate: error:") for e in err)


def test_paper_filter_config_loads():
    """configs/paper_nesl.toml is a complete [filter] table that differs from the defaults."""
    from acs_jax.filter.files import load_filter_params
    from acs_jax.sim.paper import PAPER_PARAMS

    p, d = load_filter_params(PAPER_PARAMS).values(), load_filter_params(CONFIG_DIR / "default.toml").values()
    assert set(p) == set(d) and p != d
    assert tomllib.loads(PAPER_PARAMS.read_text())["filter"].keys() == p.keys()


def test_reproduce_paper_quick_writes_summary(tmp_path):
    out = tmp_path / "paper"
    assert main(["reproduce-paper", "--quick", "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    keys = ("static_rollpitch_drift_deg", "roll_step_error_deg", "pitch_step_error_deg", "centripetal_max_error_deg",
            "yaw_plus90_error_deg", "yaw_minus90_error_deg")
    for k in keys:
        assert np.isfinite(s[k]) and 0.0 <= s[k] < 10.0, k
    # sanity of the simulation + filter chain: truth-corrected tracking within a few degrees
    assert s["roll_step_error_deg"] < 3.0 and s["yaw_plus90_error_deg"] < 3.0
    # the paper's calibration procedures were used and fitted the unit (residuals vs its true errors)
    c = s["calibration"]
    assert c["method"].startswith("paper's procedures")
    assert c["acc_b_max_abs_error_mg"] < 5.0 and c["gyr_b_max_abs_error_dps"] < 0.5
    assert c["acc_M_max_abs_error"] < 0.02 and c["mag_b_xy_max_abs_error_uT"] < 3.0
    # with the shipped filter constants for the paper's unit
    assert s["filter_params"].endswith("paper_nesl.toml")
    md = (out / "summary.md").read_text()
    assert all(k in md for k in keys) and "| experiment |" in md and "paper's procedures" in md
    for f in s["figures"]:
        assert (out / f).stat().st_size > 10_000


def test_compass_2axis_recovers_offset_and_soft_iron():
    """Analytic ellipse m = M h + c (M symmetric, det 1, c = (3, −7) µT) plus noise: the fit finds M and c."""
    from acs_jax.sim.calibration_procedures import compass_2axis

    th = np.linspace(0.0, 4 * np.pi, 800)
    rng = np.random.default_rng(0)
    M = np.array([[1.06, 0.03], [0.03, 0.95]])
    M /= np.sqrt(np.linalg.det(M))
    h = 30.0 * np.column_stack([np.cos(th), np.sin(th)])
    xy = h @ M.T + [3.0, -7.0] + 0.2 * rng.standard_normal((800, 2))
    off, M_fit = compass_2axis(xy)
    np.testing.assert_allclose(off, [3.0, -7.0], atol=0.05)
    np.testing.assert_allclose(M_fit, M, atol=2e-3)
