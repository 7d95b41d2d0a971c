"""Real sessions: imucal's Ferraris session (against the imucal package) and the imu_tk multi-pose session."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from conftest import data_root, needs_data
from scipy.spatial.transform import Rotation

from acs_jax.calibration import correct_acc, correct_gyr, ferraris, multipose
from acs_jax.calibration.session import FACES, TURNS

IMUCAL = "imucal/example_ferraris_session.csv"
SECTIONS = "imucal/example_ferraris_session_list.json"
IMU_TK = "imu_tk/xsens_acc.mat"


@pytest.fixture(scope="module")
def imucal_fit():
    from acs_jax.io.imucal import load_imucal, load_sections

    rec = load_imucal(data_root() / IMUCAL, rate=102.4)
    sec = load_sections(data_root() / SECTIONS)
    with jax.enable_x64(True):
        acc, gyr = ferraris(rec, sec, g=9.81, dtype=jnp.float64)
    return rec, sec, acc, gyr


@pytest.fixture(scope="module")
def imucal_peer():
    pd = pytest.importorskip("pandas")
    imucal = pytest.importorskip("imucal")
    from imucal.ferraris_calibration import ferraris_regions_from_section_list

    d = pd.read_csv(data_root() / IMUCAL).set_index("n_samples")
    sl = pd.read_json(data_root() / SECTIONS).T
    cal = imucal.FerrarisCalibration().compute(ferraris_regions_from_section_list(d, sl), 102.4, "m/s^2", "deg/s")
    return d, sl, cal


@needs_data(IMUCAL, SECTIONS)
def test_imucal_faces_read_g_and_beat_or_match_imucal(imucal_fit, imucal_peer):
    rec, sec, acc, gyr = imucal_fit
    d, sl, cal = imucal_peer
    with jax.enable_x64(True):
        ours = np.array([np.linalg.norm(np.asarray(correct_acc(acc.calibration, rec.acc[a:b], 25.0)).mean(0))
                         for a, b in (sec[f] for f in FACES)])
    peer = []
    for f in FACES:
        s = sl.loc[f]
        part = d.iloc[s.start:s.end]
        a, _ = cal.calibrate(part[["acc_x", "acc_y", "acc_z"]].to_numpy(), part[["gyr_x", "gyr_y", "gyr_z"]].to_numpy(),
                             "m/s^2", "deg/s")
        peer.append(np.linalg.norm(a.mean(0)))
    rms_ours = np.sqrt(np.mean((ours - 9.81) ** 2))
    rms_peer = np.sqrt(np.mean((np.array(peer) - 9.81) ** 2))
    np.testing.assert_allclose(ours, 9.81, atol=0.002)
    assert rms_ours <= 0.02 and rms_ours <= rms_peer * (1 + 1e-6)
    # parameters agree with imucal (its gyro model also has a g-sensitivity term, hence the looser gyro tolerance)
    np.testing.assert_allclose(np.asarray(acc.calibration.acc_M), cal.K_a @ cal.R_a, atol=1e-9)
    np.testing.assert_allclose(np.asarray(acc.calibration.acc_b), cal.b_a, atol=0.02)
    np.testing.assert_allclose(np.asarray(gyr.calibration.gyr_M), cal.K_g @ cal.R_g, atol=2e-4)
    np.testing.assert_allclose(np.degrees(np.asarray(gyr.calibration.gyr_b)), cal.b_g, atol=1e-6)


@needs_data(IMUCAL, SECTIONS)
def test_imucal_turns_integrate_to_360(imucal_fit):
    rec, sec, acc, gyr = imucal_fit
    with jax.enable_x64(True):
        for j, k in enumerate(TURNS):
            a, b = sec[k]
            w = np.asarray(correct_gyr(gyr.calibration, rec.gyr[a:b], 25.0))
            dt = 1 / 102.4
            R = Rotation.identity()
            for wk in w:                                   # independent integration with scipy
                R = R * Rotation.from_rotvec(wk * dt)
            axis_angle = np.degrees(np.sum(w[:, j]) * dt)
            assert abs(abs(axis_angle) - 360.0) < 0.5
            assert np.degrees(R.magnitude()) < 5.0         # a full turn comes back to the start


@needs_data(IMUCAL, SECTIONS)
def test_cli_ferraris_and_apply(tmp_path, capsys):
    from acs_jax.cli.main import main
    from acs_jax.io.imucal import load_imucal

    root = data_root()
    out = tmp_path / "calib.toml"
    assert main(["calibrate", "ferraris", str(root / IMUCAL), "--sections", str(root / SECTIONS), "--rate", "102.4",
                 "--dtype", "float32", "--out", str(out), "--plot", str(tmp_path / "plots")]) == 0
    assert (tmp_path / "plots" / "gravity_norm.png").exists()
    corr = tmp_path / "corrected.csv"
    capsys.readouterr()
    assert main(["calibrate", "apply", str(root / IMUCAL), "--calib", str(out), "--out", str(corr)]) == 0
    err = capsys.readouterr().err           # the matrix check of the file (D8): det, condition, distance to identity
    assert all(f"{m}: det " in err for m in ("acc_M", "gyr_M", "mag_M")) and "condition number" in err
    assert corr.read_text().splitlines()[0] == "n_samples,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z"
    rec = load_imucal(corr)
    from acs_jax.io.imucal import load_sections

    sec = load_sections(root / SECTIONS)
    norms = [np.linalg.norm(rec.acc[a:b].mean(0)) for a, b in (sec[f] for f in FACES)]
    np.testing.assert_allclose(norms, 9.81, atol=0.003)


@pytest.mark.slow
@needs_data(IMU_TK, "imu_tk/xsens_gyro.mat")
def test_imu_tk_multipose_finds_all_38_poses_and_residual_drops_20x():
    """Defaults only (no initial static period named): the window and noise level come from the session."""
    from acs_jax.io.imu_tk import GRAVITY, load_imu_tk

    rec = load_imu_tk(data_root() / "imu_tk")
    with jax.enable_x64(True):
        acc, gyr, rep = multipose(rec, g=GRAVITY, dtype=jnp.float64, expected=38)
    rms = float(acc.extra["gravity_norm_rms"])
    assert rep["n_poses"] == 38 and rep["warnings"] == [] and rep["min_eigenvalue"] > 0.1
    # the same 38 at every threshold of the sweep: the detection does not hinge on one k
    assert {n for n, _ in rep["sweep"].values()} == {38}
    assert min(rep["durations_s"]) > 3.0 and rep["durations_s"][0] > 45.0      # the first ~50 s are static
    assert rms <= 0.002
    assert rep["baseline_gravity_norm_rms"] / rms >= 20
    assert float(gyr.rms) < 0.02 and not gyr.warning     # gravity directions after integrating the gyro, unit vectors


@needs_data(IMUCAL, SECTIONS)
def test_imucal_static_faces_are_detected_and_turns_are_not():
    """The detector on imucal's Ferraris session: each of the six hand-labelled faces lies inside one detected pose,
    and no detected pose overlaps one of the three turns."""
    from acs_jax.calibration.static import find_poses
    from acs_jax.io.imucal import load_imucal, load_sections

    rec = load_imucal(data_root() / IMUCAL, rate=102.4)
    sec = load_sections(data_root() / SECTIONS)
    for k in (2.0, 4.0, 16.0):
        det = find_poses(rec.acc, 102.4, rec.gyr, k=k)
        for f in FACES:
            a, b = sec[f]
            inside = [(s, e) for s, e in det.intervals if s <= a + 0.05 * (b - a) and e >= b - 0.05 * (b - a)]
            assert len(inside) == 1, (k, f, det.intervals)
        for t in TURNS:
            a, b = sec[t]
            assert not [(s, e) for s, e in det.intervals if s < b and e > a], (k, t)
