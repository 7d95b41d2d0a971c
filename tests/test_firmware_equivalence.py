"""The exported C equals the JAX filter within 0.01° (max over every sample).

Shipped vectors (tests/fixtures/firmware: real recordings, JAX outputs stored) run without
the data; the live checks run JAX now, on the vectors, on simulated recordings and, when
present, on whole real recordings.
"""

from __future__ import annotations

import numpy as np
import pytest

from acs_jax.export.host import host_filter
from acs_jax.filter import FilterParams
from tests.conftest import data_root, needs_data
from tests.firmware_helpers import TOL_DEG, VECTOR_NAMES, angle_deg, jax_run, load_vector, simulate

N = 2500  # every live JAX run has this length: one compile per use_mag


@pytest.fixture(scope="module")
def params():
    return FilterParams.default()


@pytest.fixture(scope="module")
def filters(params):
    return {True: host_filter(params, use_mag=True), False: host_filter(params, use_mag=False)}


def _c(f, v):
    f.reset()
    return f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"])[0]


@pytest.mark.parametrize("name", VECTOR_NAMES)
@pytest.mark.parametrize("use_mag", [True, False])
def test_c_matches_stored_jax_outputs(filters, name, use_mag):
    v = load_vector(name)
    q_ref = v["q_mag" if use_mag else "q_nomag"]
    err = angle_deg(_c(filters[use_mag], v), q_ref)
    assert err.max() <= TOL_DEG, f"{name}: max {err.max():.2e} deg"


def test_c_matches_live_jax_on_vectors_and_simulation(params, filters, use_mag=True):
    cases = [load_vector(n) for n in VECTOR_NAMES] + [simulate(N, seed=1), simulate(N, seed=2, jitter=0.3)]
    worst = 0.0
    for v in cases:
        v = {k: v[k][:N] for k in ("gyr", "acc", "mag", "temp", "dt")}
        err = angle_deg(_c(filters[use_mag], v), jax_run(params, **v, use_mag=use_mag))
        worst = max(worst, float(err.max()))
    assert worst <= TOL_DEG, f"max {worst:.2e} deg"


def test_c_matches_jax_when_inputs_saturate_and_dt_jumps(params, filters):
    """The C's saturation shortcut (unclipped vectors are passed through after one exact
    test) and its dt-keyed coefficient cache agree with JAX's clip and per-sample
    coefficients, also for dt = 0 and dt beyond DT_MAX."""
    from acs_jax.export.constants import SATURATION as S

    v = simulate(N, seed=3, jitter=0.1)
    v["gyr"][1500] = [1.5 * S["GYR_MAX"], -0.01, 0.02]  # beyond the bounds: clipped
    v["acc"][1600] = [0.5, -3.0 * S["ACC_MAX"], 9.0]
    v["mag"][1700] = [2.0 * S["MAG_MAX"], 0.0, -40.0]
    v["acc"][1800] = [S["ACC_MAX"], 0.0, 0.0]  # exactly at the bound: kept
    v["dt"][1900:1905] = 0.0
    v["dt"][2000] = 3.0 * S["DT_MAX"]
    for use_mag in (True, False):
        err = angle_deg(_c(filters[use_mag], v), jax_run(params, **v, use_mag=use_mag))
        assert err.max() <= TOL_DEG, f"use_mag={use_mag}: max {err.max():.2e} deg"


def test_stored_vectors_are_current(params):
    """The stored JAX outputs still are what JAX computes (else regenerate the vectors)."""
    v = load_vector(VECTOR_NAMES[0])
    q = jax_run(params, **{k: v[k] for k in ("gyr", "acc", "mag", "temp", "dt")})
    assert angle_deg(q, v["q_mag"]).max() <= 1e-3, "run tests/fixtures/firmware/make_vectors.py"


REAL = ["fusion_xio/sensor_data.csv"]  # whole (13514 samples, jittery dt); BROAD: benchmarks + vectors
CHUNK = 16384


@needs_data(*REAL)
def test_c_matches_jax_on_whole_real_recordings(params, filters):
    from acs_jax.io import load_recording as load_any
    from acs_jax.filter import to_inputs

    for rel in REAL:
        rec = load_any(data_root() / rel)
        inp = to_inputs(rec)
        v = {k: np.asarray(getattr(inp, k))[:CHUNK] for k in ("gyr", "acc", "mag", "temp", "dt")}
        qj = jax_run(params, **v)
        err = angle_deg(_c(filters[True], v), qj)
        assert err.max() <= TOL_DEG, f"{rel}: max {err.max():.2e} deg"


def test_firmware_run_cli_writes_the_estimate_csv(tmp_path, params, filters):
    from acs_jax.cli.main import main as cli_main
    from acs_jax.config import CONFIG_DIR
    from acs_jax.io.npz import save_npz
    from acs_jax.recording import Recording

    v = load_vector("fusion_sensor_data")
    t = np.concatenate([[0.0], np.cumsum(v["dt"][1:].astype(np.float64))])
    rec = Recording(t=t, gyr=v["gyr"].astype(np.float64), acc=v["acc"].astype(np.float64), mag=v["mag"].astype(np.float64))
    save_npz(rec, tmp_path / "rec.npz")
    assert cli_main(["export-firmware", "--params", str(CONFIG_DIR / "default.toml"), "--out", str(tmp_path / "fw")]) == 0
    assert cli_main(["firmware-run", str(tmp_path / "fw"), str(tmp_path / "rec.npz"), "--out", str(tmp_path / "o.csv")]) == 0
    lines = (tmp_path / "o.csv").read_text().splitlines()
    assert lines[0] == "t,qw,qx,qy,qz,roll_deg,pitch_deg,yaw_deg"
    d = np.loadtxt(tmp_path / "o.csv", delimiter=",", skiprows=1)
    assert d.shape == (len(t), 8)
    # the file's own parameters and [config] (its schedule, set in Hz or in samples,
    # resolved for the recording's rate by the C as by the JAX)
    from acs_jax.filter import Inputs, run
    from acs_jax.filter.files import load_filter

    p_file, cfg_file = load_filter(CONFIG_DIR / "default.toml")
    inp = Inputs(*(np.asarray(v[k], np.float32) for k in ("gyr", "acc", "mag", "temp", "dt")), valid=np.ones(len(t), bool))
    q_ref = np.asarray(run(p_file, cfg_file, inp).q)
    assert angle_deg(d[:, 1:5], q_ref).max() <= TOL_DEG
    # roll/pitch/yaw columns are the quaternion's (rotation.quat_to_rpy)
    from acs_jax.rotation import quat_to_rpy

    rpy = np.degrees(np.asarray(quat_to_rpy(d[:, 1:5])))
    dyaw = (rpy - d[:, 5:8] + 180.0) % 360.0 - 180.0
    assert np.abs(dyaw).max() < 1e-3
