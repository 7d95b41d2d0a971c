"""D9: clipped sensors are found, flagged and distrusted.

Independent checks: the detected range is the clip level the test applied; the flags count
the samples the test clipped; on a real BROAD trial whose gyro is clipped at ±0.3 rad/s the
filter told the range recovers most of the accuracy it loses when unaware (reference: the
optical ground truth)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from acs_jax.io import load_recording
from acs_jax.io.clipping import clip_codes, detect_range, detect_ranges

FIX = Path(__file__).parent / "fixtures" / "broad_02_excerpt.hdf5"
ROOT = Path(__file__).resolve().parents[1]


def test_detect_range_finds_the_clip_level_and_nothing_in_raw_data():
    rec = load_recording(FIX)
    assert detect_ranges(rec) == {}  # a real signal does not repeat its extreme
    g = np.clip(rec.gyr, -0.3, 0.3)
    assert detect_range(g) == pytest.approx(0.3)
    assert detect_range(np.zeros((10, 3))) is None
    codes = clip_codes(dataclasses.replace(rec, gyr=g), {"gyr_range": 0.3})
    assert int((codes & 1).sum()) == int(np.any(np.abs(rec.gyr) >= 0.3 * 0.999, axis=1).sum())


def test_estimate_flags_clipped_samples(tmp_path):
    from acs_jax.io.npz import save_npz

    rec = load_recording(FIX)
    clipped = dataclasses.replace(rec, gyr=np.clip(rec.gyr, -0.3, 0.3), acc=np.clip(rec.acc, -9.0, 9.0))
    save_npz(clipped, tmp_path / "c.npz")
    out = tmp_path / "o.csv"
    r = subprocess.run([sys.executable, "-m", "acs_jax", "estimate", str(tmp_path / "c.npz"), "--out", str(out),
                        "--backend", "jax"], capture_output=True, text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT),
                                                                                           "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert "gyro clipped" in r.stderr and "accelerometer clipped" in r.stderr
    a = np.genfromtxt(out, delimiter=",", names=True)
    assert a.dtype.names[-1] == "clipped"
    want = clip_codes(clipped, {"gyr_range": 0.3, "acc_range": 9.0})
    np.testing.assert_array_equal(a["clipped"].astype(int), want.astype(int))
    # a clean recording keeps the documented header
    save_npz(rec, tmp_path / "clean.npz")
    r = subprocess.run([sys.executable, "-m", "acs_jax", "estimate", str(tmp_path / "clean.npz"), "--out",
                        str(tmp_path / "k.csv"), "--backend", "jax"], capture_output=True, text=True, cwd=ROOT,
                       env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "k.csv").read_text().splitlines()[0] == "t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg"


def test_filter_told_the_range_recovers_on_real_data(data_dir):
    from acs_jax.filter import FilterConfig, FilterParams, Quaternions, run, to_inputs
    from acs_jax.metrics import broad_rmse

    f = data_dir / "broad" / "02_undisturbed_slow_rotation_B.hdf5"
    if not f.exists():
        pytest.skip(f"{f} not present")
    rec = load_recording(f)
    r2 = dataclasses.replace(rec, gyr=np.clip(rec.gyr, -0.3, 0.3))
    p = FilterParams.default()

    def err(cfg):
        q = np.asarray(run(p, cfg, to_inputs(r2), reducer=Quaternions(), chunk=16384))
        return broad_rmse(q, rec.quat_ref, rec.eval_mask)

    unaware, aware = err(FilterConfig()), err(FilterConfig(gyr_range=0.3))
    assert unaware["inclination"] > 30.0  # what the issue measured: the attitude is lost
    assert aware["inclination"] < 0.2 * unaware["inclination"]
    assert aware["total"] < 0.3 * unaware["total"]
    # and with no clipping the range changes nothing
    q0 = np.asarray(run(p, FilterConfig(), to_inputs(rec), reducer=Quaternions(), chunk=16384))
    q1 = np.asarray(run(p, FilterConfig(gyr_range=1e3, acc_range=1e3, mag_range=1e4), to_inputs(rec),
                        reducer=Quaternions(), chunk=16384))
    # (equal to float32 rounding: the ranged step is a different XLA graph, fused differently, and
    # its rounding differences accumulate over the 53 k samples: 3.9e-7 measured, i.e. 4e-5 deg;
    # a range that acted would move the attitude by orders of magnitude more)
    np.testing.assert_allclose(q0, q1, rtol=0, atol=1e-6)
