"""Static-pose detection that adapts to the session (issue 16): simulated sweeps over pose length, rate, noise and
pose count, the coverage report (rejections and why), and the failing case of the issue (38 poses of 2.5-3 s)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _calib_sim import G, random_truth, session
from scipy.spatial.transform import Rotation

from acs_jax.calibration import CalibrationError, multipose
from acs_jax.calibration.accel import gravity_norms
from acs_jax.calibration.model import Calibration
from acs_jax.calibration.static import find_poses, motion_ratio, report_lines, static_level, window_samples

# a typical MEMS IMU: white-noise densities (per-sample σ = density · √rate): at 100 Hz 0.013 m/s² and 8e-4 rad/s
ACC_DENSITY = 1.3e-3    # m/s² /√Hz
GYR_DENSITY = 8.0e-5    # rad/s /√Hz


def _sim(seed, n_poses, rate, static_s, noise=1.0, move_s=(1.5, 3.0), lead_s=10.0, rotations=None):
    rng = np.random.default_rng(seed)
    truth = random_truth(rng)
    rec = session(rng, truth, n_poses=n_poses, rate=rate, static_s=static_s, move_s=move_s, lead_s=lead_s,
                  acc_noise=noise * ACC_DENSITY * np.sqrt(rate), gyr_noise=noise * GYR_DENSITY * np.sqrt(rate),
                  rotations=rotations)
    return truth, rec


def assert_poses_match(found, true_iv):
    """Every true pose holds exactly one detected interval, and every detected interval lies (≥ 90 %) in one pose."""
    owner = []
    for a, b in found:
        ov = [max(0, min(b, tb) - max(a, ta)) for ta, tb in true_iv]
        j = int(np.argmax(ov))
        assert ov[j] >= 0.9 * (b - a), f"detected [{a}, {b}) is not inside a pose"
        owner.append(j)
    missing = sorted(set(range(len(true_iv))) - set(owner))
    assert not missing, f"poses not found: {missing} (durations {[(true_iv[j][1] - true_iv[j][0]) for j in missing]})"
    assert len(owner) == len(set(owner)) == len(true_iv), "a pose was found twice"


def z_all(acc, gyr, truth):
    """|estimate − truth| / σ for every fitted parameter (upper acc_M, acc_b, gyr_M, gyr_b)."""
    up = np.triu(np.ones((3, 3), bool))
    out = []
    for est, sd, tr, m in ((acc.calibration.acc_M, acc.std.acc_M, truth["acc_M"], up),
                           (acc.calibration.acc_b, acc.std.acc_b, truth["acc_b"], None),
                           (gyr.calibration.gyr_M, gyr.std.gyr_M, truth["gyr_M"], None),
                           (gyr.calibration.gyr_b, gyr.std.gyr_b, truth["gyr_b"], None)):
        est, sd = np.asarray(est, np.float64), np.asarray(sd, np.float64)
        m = np.ones(est.shape, bool) if m is None else m
        assert np.all(sd[m] > 0)
        out.append(np.abs(est - tr)[m] / sd[m])
    return np.concatenate(out)


# corners of the sweep: (pose duration range s, rate Hz, noise multiple of a typical MEMS, pose count)
CORNERS = [
    pytest.param((1.5, 1.8), 50.0, 3.0, 9, id="1.5s-50Hz-x3-9poses"),
    pytest.param((1.5, 1.8), 1000.0, 0.3, 50, id="1.5s-1000Hz-x0.3-50poses", marks=pytest.mark.slow),
    pytest.param((8.0, 10.0), 50.0, 0.3, 50, id="10s-50Hz-x0.3-50poses"),
    pytest.param((8.0, 10.0), 1000.0, 3.0, 9, id="10s-1000Hz-x3-9poses", marks=pytest.mark.slow),
    pytest.param((1.5, 2.0), 200.0, 1.0, 25, id="1.5s-200Hz-x1-25poses"),
]


@pytest.mark.parametrize("static_s, rate, noise, n_poses", CORNERS)
def test_sweep_finds_every_pose_and_fits_within_3_sigma(static_s, rate, noise, n_poses):
    truth, rec = _sim(11, n_poses, rate, static_s, noise)
    with jax.enable_x64(True):
        acc, gyr, rep = multipose(rec, g=G)                  # defaults: nothing tuned to the session
        assert_poses_match(rep["intervals"], rec.extras["true_intervals"])
        assert rep["n_poses"] == n_poses and not [w for w in rep["warnings"] if "expected" in w]
        z = z_all(acc, gyr, truth)
    assert z.max() <= 3.0, f"max z {z.max():.2f}"
    assert np.mean(z**2) > 0.1, f"standard deviations too pessimistic: mean z² {np.mean(z**2):.3f}"
    # the noise levels the detector estimated from the session are the simulated ones
    np.testing.assert_allclose(rep["acc_noise"], noise * ACC_DENSITY * np.sqrt(rate), rtol=0.15)
    np.testing.assert_allclose(rep["gyr_noise"], noise * GYR_DENSITY * np.sqrt(rate), rtol=0.15)


def test_window_comes_from_the_shortest_pose_at_any_rate():
    for rate in (50.0, 100.0, 1000.0):
        assert window_samples(rate, 1.5) == max(round(0.5 * rate), 8)
        assert window_samples(rate, 3.0) == round(1.0 * rate)
        assert window_samples(rate, 1.5, window=2.0) == round(2.0 * rate)


@pytest.mark.parametrize("static_fraction", [0.15, 0.5, 0.9])
def test_static_level_does_not_depend_on_how_much_of_the_session_is_static(static_fraction):
    """The noise level is the median static variance whether the session is mostly moving or mostly still."""
    rng = np.random.default_rng(0)
    n = 60_000
    sig = 0.02
    x = sig * rng.standard_normal((n, 3))
    moving = rng.random(n // 200) > static_fraction                   # blocks of 200 samples move
    t = np.arange(n)
    for i in np.flatnonzero(moving):
        sl = slice(200 * i, 200 * i + 200)
        x[sl] += 3.0 * np.sin(2 * np.pi * t[sl] / 150.0)[:, None]
    r, lev = motion_ratio(x + [0.0, 0.0, 9.81], None, 100.0, 50)
    assert np.sqrt(lev["acc_level"] / np.sqrt(3)) == pytest.approx(sig, rel=0.1)
    assert static_level(np.full(100, 4.0)) == pytest.approx(4.0)


def test_issue_case_short_poses_all_found_and_fit_as_good_as_the_truth():
    """The issue's session: 100 Hz, 38 poses of 2.5-3 s, gyro noise 8e-4 rad/s, accelerometer 0.013 m/s²."""
    truth, rec = _sim(16, 38, 100.0, (2.5, 3.0), 1.0, lead_s=20.0)
    with jax.enable_x64(True):
        acc, gyr, rep = multipose(rec, g=G, expected=38)
        assert_poses_match(rep["intervals"], rec.extras["true_intervals"])
        assert rep["n_poses"] == 38 and rep["warnings"] == []
        z = z_all(acc, gyr, truth)
        assert z.max() <= 3.0
        # gravity-norm spread over an independent session of the same unit: fitted vs true calibration
        rec2 = session(np.random.default_rng(1000), truth, n_poses=38, rate=100.0, static_s=(2.5, 3.0),
                       move_s=(1.5, 3.0), acc_noise=ACC_DENSITY * 10.0, gyr_noise=GYR_DENSITY * 10.0)
        means = np.array([rec2.acc[a:b].mean(0) for a, b in rec2.extras["true_intervals"]])
        tc = dataclasses.replace(Calibration.identity(jnp.float64), acc_M=jnp.asarray(truth["acc_M"]),
                                 acc_b=jnp.asarray(truth["acc_b"]))
        spread_fit = np.std(np.asarray(gravity_norms(acc.calibration, means))) / G * 1e6
        spread_true = np.std(np.asarray(gravity_norms(tc, means))) / G * 1e6
    assert spread_fit <= 1.15 * spread_true, (spread_fit, spread_true)
    lines = report_lines(rep)
    assert lines[0].startswith("static poses: 38 found") and any("durations" in x for x in lines)


def _poses_with_defects(rate=100.0):
    """12 good 4 s poses, then one still for only 1 s, one held by hand (tremor), one split by a tap."""
    rng = np.random.default_rng(5)
    truth = random_truth(rng)
    rots = list(Rotation.random(15, random_state=rng))
    rec = session(rng, truth, rotations=rots, rate=rate, static_s=4.0, move_s=2.0, acc_noise=0.013, gyr_noise=8e-4)
    iv = rec.extras["true_intervals"]
    acc, gyr = rec.acc.copy(), rec.gyr.copy()
    # pose 12: still for 1 s only, then a slow wobble for the rest of its 4 s
    a, b = iv[12]
    tt = np.arange(b - a - 100) / rate
    acc[a + 100:b] += 0.5 * np.sin(2 * np.pi * 1.3 * tt)[:, None]
    gyr[a + 100:b] += 0.2 * np.sin(2 * np.pi * 1.3 * tt)[:, None]
    # pose 13: held by hand, tremor well above the noise
    a, b = iv[13]
    acc[a:b] += 0.1 * rng.standard_normal((b - a, 3))
    gyr[a:b] += 0.005 * rng.standard_normal((b - a, 3))
    # pose 14: a tap in the middle (0.16 s, the orientation comes back)
    a, b = iv[14]
    m = (a + b) // 2
    acc[m:m + 16] += 2.0
    gyr[m:m + 8] += 0.5
    gyr[m + 8:m + 16] -= 0.5
    return rec.replace(acc=acc, gyr=gyr), iv


def test_report_says_which_candidates_were_rejected_and_why():
    rec, iv = _poses_with_defects()
    det = find_poses(rec.acc, 100.0, rec.gyr, k=4.0)
    assert_poses_match(det.intervals, iv[:12] + iv[14:])       # the good ones, and one half of the tapped pose
    by_reason = {}
    for x in det.rejected:
        by_reason.setdefault(x["reason"].split(":")[0].split(" as the")[0], []).append((x["start"] + x["stop"]) // 2)
    assert set(by_reason) == {"too short", "too much motion", "same orientation"}, det.rejected
    assert [iv[12][0] <= m < iv[12][1] for m in by_reason["too short"]] == [True]
    assert [iv[13][0] <= m < iv[13][1] for m in by_reason["too much motion"]] == [True]
    assert [iv[14][0] <= m < iv[14][1] for m in by_reason["same orientation"]] == [True]


def test_warnings_for_fewer_poses_than_expected_and_condition_reported(tmp_path, capsys):
    from acs_jax.cli.main import main
    from acs_jax.io.npz import save_npz

    truth, rec = _sim(3, 12, 100.0, (2.5, 3.0))
    with jax.enable_x64(True):
        acc, gyr, rep = multipose(rec, g=G, expected=14)
    assert any("found 12 poses, expected 14" in w for w in rep["warnings"])
    assert any("only 12 poses" in w for w in rep["warnings"])
    assert set(rep["condition"]) == {"multipose_acc", "multipose_gyr"} and all(v >= 1 for v in rep["condition"].values())
    save_npz(rec, tmp_path / "s.npz")
    assert main(["calibrate", "multipose", str(tmp_path / "s.npz"), "--poses", "14", "--gravity", str(G),
                 "--out", str(tmp_path / "c.toml")]) == 0
    err = capsys.readouterr().err
    assert "static poses: 12 found" in err and "durations (s):" in err and "condition number:" in err
    assert "warning: found 12 poses, expected 14" in err


def test_too_short_poses_are_refused_with_the_reason_and_a_hint():
    truth, rec = _sim(4, 12, 100.0, 1.0, move_s=(1.0, 1.5), lead_s=0.0)    # 1 s poses, shorter than the default 1.5 s
    with pytest.raises(CalibrationError, match=r"at most \d static pose.*too short.*--min-pose-s"):
        multipose(rec, g=G, with_gyro=False)
    with jax.enable_x64(True):
        _, _, rep = multipose(rec, g=G, min_pose_s=0.9, with_gyro=False)
    assert rep["n_poses"] == 12


@pytest.mark.slow
def test_cli_accel_gyro_and_temperature_use_the_adaptive_detector(tmp_path, capsys):
    from acs_jax.cli.main import main
    from acs_jax.config import read_toml
    from acs_jax.io.npz import save_npz

    truth, rec = _sim(8, 12, 100.0, (2.0, 2.5))
    save_npz(rec, tmp_path / "s.npz")
    assert main(["calibrate", "accel", str(tmp_path / "s.npz"), "--gravity", str(G), "--out", str(tmp_path / "a.toml"),
                 "--init", "5"]) == 0
    err = capsys.readouterr().err
    assert "static poses: 12 found" in err and "--init is ignored" in err
    rep = read_toml(tmp_path / "a.toml")["calibration_report"]["poses"]
    assert rep["n_poses"] == 12 and len(rep["durations_s"]) == 12 and rep["min_pose_s"] == 1.5
    assert main(["calibrate", "gyro", str(tmp_path / "s.npz"), "--gravity", str(G), "--min-pose-s", "1.8",
                 "--out", str(tmp_path / "g.toml")]) == 0
    assert "static poses: 12 found" in capsys.readouterr().err
    # temperature: six long poses while the unit warms up (20 Hz)
    rng = np.random.default_rng(9)
    n_t = session(rng, truth, n_poses=6, rate=20.0, static_s=40.0, move_s=2.0).n
    rec_t = session(np.random.default_rng(9), truth, n_poses=6, rate=20.0, static_s=40.0, move_s=2.0,
                    temp=np.linspace(10.0, 40.0, n_t))
    save_npz(rec_t, tmp_path / "t.npz")
    assert main(["calibrate", "temperature", str(tmp_path / "t.npz"), "--out", str(tmp_path / "t.toml")]) == 0
    assert "6 static segment(s)" in capsys.readouterr().err


def test_a_steady_turn_about_gravity_is_motion_not_a_pose():
    """A constant-rate turn about the vertical leaves the accelerometer and the gyro *variance* unchanged; the
    detector must still see the rotation (the window's mean rate against the static bias)."""
    from acs_jax.recording import Recording

    rate, n = 100.0, 300
    rng = np.random.default_rng(2)
    w = np.zeros((3 * n, 3))
    w[n:2 * n, 2] = 0.35                                       # 20 deg/s about body z (= up) for 3 s
    acc = np.tile([0.0, 0.0, G], (3 * n, 1)) + 0.013 * rng.standard_normal((3 * n, 3))
    gyr = w + [0.004, -0.002, 0.003] + 8e-4 * rng.standard_normal((3 * n, 3))
    rec = Recording(t=np.arange(3 * n) / rate, gyr=gyr, acc=acc, name="turn")
    for k in (2.0, 4.0, 16.0):
        det = find_poses(rec.acc, rate, rec.gyr, k=k)
        assert len(det.intervals) == 2, (k, det.intervals)
        assert all(b <= n + 5 or a >= 2 * n - 5 for a, b in det.intervals), (k, det.intervals)
