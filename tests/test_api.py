"""``acs_jax.estimate`` (the Python API) and the fast single-lane path: C == JAX, the
library index (a warm C run imports no JAX), chunked JAX == one scan, loader-style errors."""

from __future__ import annotations

import shutil
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import acs_jax
from acs_jax.io import load_recording
from acs_jax.recording import RecordingError
from conftest import FIXTURES, data_root, needs_data

FIX = FIXTURES / "broad_02_excerpt.csv"
needs_cc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
TOL_DEG = 1e-3  # C == JAX, as the firmware equivalence tests


def _angle_deg(qa, qb):
    """Rotation angle (deg) between two quaternion series, float64 (scipy)."""
    ra = Rotation.from_quat(np.asarray(qa, np.float64)[:, [1, 2, 3, 0]])
    rb = Rotation.from_quat(np.asarray(qb, np.float64)[:, [1, 2, 3, 0]])
    return np.rad2deg((ra * rb.inv()).magnitude())


@pytest.fixture(scope="module")
def rec():
    return load_recording(FIX)


@pytest.fixture(scope="module")
def jax_est(rec):
    return acs_jax.estimate(rec.gyr, rec.acc, rec.mag, t=rec.t, backend="jax")


def test_jax_backend_equals_filter_run(rec, jax_est):
    """The chunked, padded fast path (several chunks with the state carried) is the one scan."""
    from acs_jax.api import _run_jax, FilterSource
    from acs_jax.filter import FilterConfig, FilterParams, run, to_inputs

    p = FilterParams.default()
    q_ref = np.asarray(run(p, FilterConfig(), to_inputs(rec)).q)
    assert jax_est.backend == "jax" and jax_est.used_mag and jax_est.quat.shape == (rec.n, 4)
    np.testing.assert_array_equal(jax_est.quat, q_ref)
    q_small, _ = _run_jax(FilterSource(), rec.gyr, rec.acc, rec.mag, None, rec.dt, True, chunk=512)  # 4 chunks
    np.testing.assert_allclose(q_small, q_ref, atol=2e-6)
    # roll/pitch/yaw of the same quaternions (scipy, intrinsic z-y'-x'')
    ypr = Rotation.from_quat(jax_est.quat.astype(np.float64)[:, [1, 2, 3, 0]]).as_euler("ZYX", degrees=True)
    np.testing.assert_allclose(jax_est.rpy_deg, ypr[:, ::-1], atol=1e-3)
    assert jax_est["quat"] is jax_est.quat and set(jax_est.keys()) >= {"quat", "rpy", "rpy_deg"}


@needs_cc
def test_c_equals_jax_on_excerpt(rec, jax_est):
    res = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, t=rec.t, backend="c")
    assert res.backend == "c" and res.quat.dtype == np.float32
    d = _angle_deg(res.quat, jax_est.quat)
    assert d.max() < TOL_DEG, d.max()
    assert not np.array_equal(res.quat, jax_est.quat)  # really two implementations


@needs_cc
@needs_data("broad/02_undisturbed_slow_rotation_B.hdf5")
def test_c_equals_jax_on_a_broad_trial():
    r = load_recording(data_root() / "broad/02_undisturbed_slow_rotation_B.hdf5")
    c = acs_jax.estimate(r.gyr, r.acc, r.mag, t=r.t, backend="c")
    j = acs_jax.estimate(r.gyr, r.acc, r.mag, t=r.t, backend="jax")
    d = _angle_deg(c.quat, j.quat)
    assert r.n > 40_000 and d.max() < TOL_DEG, d.max()


@needs_cc
def test_config_reaches_the_c(rec, tmp_path):
    """A params file's [config] (correct_every = 1) and use_mag = False change both backends alike."""
    f = tmp_path / "p.toml"
    f.write_text("[filter]\nacc_noise = 1e-4\n\n[config]\ncorrect_every = 1\n")
    kw = dict(t=rec.t, params=str(f))
    c = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, backend="c", **kw)
    j = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, backend="jax", **kw)
    assert _angle_deg(c.quat, j.quat).max() < TOL_DEG
    base = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, t=rec.t, backend="c")
    assert _angle_deg(c.quat, base.quat).max() > 10 * TOL_DEG  # the file did change the filter
    c6 = acs_jax.estimate(rec.gyr, rec.acc, None, backend="c", **kw)
    j6 = acs_jax.estimate(rec.gyr, rec.acc, None, backend="jax", **kw)
    assert not c6.used_mag and not j6.used_mag
    assert _angle_deg(c6.quat, j6.quat).max() < TOL_DEG


@needs_cc
def test_c_runs_without_jax_and_matches_the_host_binding(rec, tmp_path):
    """Cold: the header is exported and the library compiled in a helper process, indexed by
    the files' bytes; warm: ctypes only. Neither imports JAX into the calling process, and
    both give, bit for bit, what the host binding (CFilter.run in this process) gives."""
    import os

    from acs_jax.export.host import host_filter
    from acs_jax.filter import FilterConfig, FilterParams

    env_cache = tmp_path / "cache"
    np.savez(tmp_path / "x.npz", gyr=rec.gyr, acc=rec.acc, mag=rec.mag, t=rec.t)
    code = ("import sys, numpy as np, acs_jax; d = np.load(sys.argv[1]); "
            "r = acs_jax.estimate(d['gyr'], d['acc'], d['mag'], t=d['t'], backend='c'); "
            "np.save(sys.argv[2], r.quat); print('jax' in sys.modules)")
    env = {**os.environ, "ACS_JAX_CACHE": str(env_cache)}
    out = []
    for k in range(2):
        p = subprocess.run([sys.executable, "-c", code, str(tmp_path / "x.npz"), str(tmp_path / f"q{k}.npy")],
                           capture_output=True, text=True, env=env, timeout=600)
        assert p.returncode == 0, p.stderr
        out.append(p.stdout.strip())
    assert out == ["False", "False"]
    assert len(list((env_cache / "fast").glob("*.json"))) == 1
    q0, q1 = np.load(tmp_path / "q0.npy"), np.load(tmp_path / "q1.npy")
    np.testing.assert_array_equal(q0, q1)
    f = host_filter(FilterParams.default(), config=FilterConfig())
    q_host, _ = f.run(rec.gyr, rec.acc, rec.mag, None, rec.dt)
    np.testing.assert_array_equal(q0, q_host)


def test_ned_frame_and_timing_forms(rec, jax_est):
    ned = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, rate_hz=1.0 / float(np.median(np.diff(rec.t))), frame="ned",
                           backend="jax")
    assert ned.frame == "ned"
    c = Rotation.from_rotvec(np.pi * np.array([1.0, 1.0, 0.0]) / np.sqrt(2))  # ENU -> NED
    r_enu = Rotation.from_quat(jax_est.quat.astype(np.float64)[:, [1, 2, 3, 0]])
    r_ned = Rotation.from_quat(ned.quat.astype(np.float64)[:, [1, 2, 3, 0]])
    # a uniform clock instead of the file's stamps: the same attitude within the jitter's effect
    assert np.rad2deg(((c * r_enu) * r_ned.inv()).magnitude()).max() < 0.05


def test_errors_name_the_array_and_row(rec):
    g = rec.gyr.copy()
    g[17, 1] = np.nan
    with pytest.raises(RecordingError, match=r"^acs_jax.estimate: NaN in column gyr_y at row 17$"):
        acs_jax.estimate(g, rec.acc, rec.mag, t=rec.t)
    m = rec.mag.copy()
    m[5, 0] = np.inf
    with pytest.raises(RecordingError, match=r"Inf in column mag_x at row 5"):
        acs_jax.estimate(rec.gyr, rec.acc, m, t=rec.t)
    with pytest.raises(ValueError, match="exactly one of rate_hz"):
        acs_jax.estimate(rec.gyr, rec.acc)
    with pytest.raises(ValueError, match="exactly one of rate_hz"):
        acs_jax.estimate(rec.gyr, rec.acc, rate_hz=100.0, t=rec.t)
    with pytest.raises(ValueError, match=r"acc: shape \(10, 3\)"):
        acs_jax.estimate(rec.gyr, rec.acc[:10], rate_hz=100.0)
    t = rec.t.copy()
    t[30] = t[29]
    with pytest.raises(RecordingError, match="duplicate timestamps"):
        acs_jax.estimate(rec.gyr, rec.acc, t=t)
    with pytest.raises(ValueError, match="backend"):
        acs_jax.estimate(rec.gyr, rec.acc, rate_hz=100.0, backend="fortran")


def test_import_stays_light():
    p = subprocess.run([sys.executable, "-c", "import sys, acs_jax; acs_jax.estimate; print('jax' in sys.modules)"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "False", p.stderr


def test_schedule_in_hz_resolved_for_the_rate(rec, tmp_path):
    """``[config] correction_hz`` (no correct_every) is resolved from the recording's median
    step, as FilterConfig.for_dt does: at 286 Hz, 143 Hz means every 2nd sample, on both
    backends; the C index key then depends on the rate (none before it is known)."""
    from acs_jax.api import FilterSource

    hz, n2 = tmp_path / "hz.toml", tmp_path / "n2.toml"
    hz.write_text("[filter]\n\n[config]\ncorrection_hz = 143.0\n")
    n2.write_text("[filter]\n\n[config]\ncorrect_every = 2\n")
    src = FilterSource(str(hz))
    assert src.schedule_samples(None) == (True, None) and src.c_key(True) is None
    assert src.schedule_samples(1 / 286.0) == (True, 2) and src.schedule_samples(1 / 100.0) == (True, 1)
    assert src.c_key(True, 1 / 286.0) != src.c_key(True, 1 / 572.0)
    backends = ["jax"] + (["c"] if shutil.which("gcc") else [])
    for b in backends:
        a = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, t=rec.t, params=str(hz), backend=b).quat
        c = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, t=rec.t, params=str(n2), backend=b).quat
        np.testing.assert_array_equal(a, c)
