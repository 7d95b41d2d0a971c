"""The 6-axis defaults, ``configs/default_6d.toml``: what the file holds, and that every entry
point run without ``--params`` takes it when the magnetometer is off (``--no-mag``, a
recording without one, a config with ``use_mag = false``), while a given file is always
used as it is."""

from __future__ import annotations

import hashlib
import shutil

import numpy as np
import pytest

import acs_jax
from acs_jax.cli.main import main as cli_main
from acs_jax.config import CONFIG_DIR, default_params_file
from acs_jax.filter import FilterConfig, FilterParams
from acs_jax.filter.files import load_filter, load_filter_config
from acs_jax.io import load_recording
from conftest import FIXTURES
from firmware_helpers import angle_deg as _angle_deg

D9, D6 = CONFIG_DIR / "default.toml", CONFIG_DIR / "default_6d.toml"
FIX = FIXTURES / "broad_02_excerpt.csv"  # 2000 samples of BROAD trial 2 (286 Hz, 7 s)
needs_cc = pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")


@pytest.fixture(scope="module")
def rec():
    return load_recording(FIX)


def test_the_6d_file_is_the_9d_defaults_with_butterworth_damping_and_a_wider_bias_prior():
    p9, c9 = load_filter(D9)
    p6, c6 = load_filter(D6)
    v9, v6 = p9.values(), p6.values()
    assert {k for k in v9 if v9[k] != v6[k]} == {"acc_lp_earth_damping", "init_bias_std"}
    assert v6["init_bias_std"] == pytest.approx(0.05) and v9["init_bias_std"] == pytest.approx(0.01)
    # the maximally flat 2nd-order low-pass: damping 1/sqrt(2), so |H| <= 1 at every frequency
    zeta = v6["acc_lp_earth_damping"]
    assert abs(zeta - 1.0 / np.sqrt(2.0)) < 1e-3
    w = np.logspace(-2, 2, 2001)  # frequency over the cut-off
    mag = lambda z: 1.0 / np.abs(1.0 - w ** 2 + 2j * z * w)  # noqa: E731
    assert mag(zeta).max() <= 1.0 + 1e-6 and mag(v9["acc_lp_earth_damping"]).max() > 1.1  # 0.4 has a peak
    assert c6 == c9.replace(use_mag=False)
    # the loaders' defaults of each mode
    assert default_params_file(True) == D9 and default_params_file(False) == D6
    assert load_filter(None)[0].values() == FilterParams.default().values() == v9
    assert load_filter(None, use_mag=False)[0].values() == v6
    assert load_filter_config(None, use_mag=False) == c6 and load_filter_config(None) == FilterConfig.shipped()
    assert load_filter(D9, use_mag=False)[0].values() == v9  # a given file is used as it is


@pytest.mark.parametrize("backend", ["jax", pytest.param("c", marks=needs_cc)])
def test_api_without_magnetometer_takes_the_6d_defaults(rec, backend):
    kw = dict(t=rec.t, backend=backend)
    default = acs_jax.estimate(rec.gyr, rec.acc, None, **kw)
    file6 = acs_jax.estimate(rec.gyr, rec.acc, None, params=D6, **kw)
    file9 = acs_jax.estimate(rec.gyr, rec.acc, None, params=D9, **kw)
    assert not default.used_mag and default.backend == backend
    np.testing.assert_array_equal(default.quat, file6.quat)
    assert _angle_deg(default.quat, file9.quat).max() > 1e-3  # the damping changes the answer
    # a config that turns the magnetometer off, with a magnetometer given: 6-axis defaults too
    off = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, config=FilterConfig.shipped().replace(use_mag=False), **kw)
    assert not off.used_mag
    np.testing.assert_array_equal(off.quat, file6.quat)
    # with the magnetometer: the 9-axis defaults, as before
    nine = acs_jax.estimate(rec.gyr, rec.acc, rec.mag, **kw)
    np.testing.assert_array_equal(nine.quat, acs_jax.estimate(rec.gyr, rec.acc, rec.mag, params=D9, **kw).quat)


def test_estimate_and_evaluate_cli_no_mag(tmp_path):
    outs = {}
    for tag, extra in (("default", []), ("file6", ["--params", str(D6)]), ("file9", ["--params", str(D9)])):
        out = tmp_path / f"{tag}.csv"
        assert cli_main(["estimate", str(FIX), "--no-mag", "--backend", "jax", "--out", str(out)]
                        + extra) == 0
        outs[tag] = out.read_bytes()
    assert outs["default"] == outs["file6"] != outs["file9"]
    # evaluate's batched JAX path splits by mode and loads the defaults of each
    from acs_jax.api import FilterSource
    from acs_jax.cli.evaluate import evaluate_recordings

    recs = [load_recording(FIX), load_recording(FIX).without_mag()]
    got = evaluate_recordings(recs, FilterSource(), use_mag=True, backend="jax")
    want9 = evaluate_recordings(recs[:1], FilterSource(D9), use_mag=True, backend="jax")[0]
    want6 = evaluate_recordings(recs[1:], FilterSource(D6), use_mag=True, backend="jax")[0]
    assert [g["mode"] for g in got] == ["9D", "6D"]
    for g, w in zip(got, (want9, want6)):
        assert g["inclination"] == w["inclination"] and g["total"] == w["total"]
    old6 = evaluate_recordings(recs[1:], FilterSource(D9), use_mag=True, backend="jax")[0]
    assert got[1]["inclination"] != old6["inclination"]


def test_export_firmware_no_mag_exports_the_6d_defaults(tmp_path):
    assert cli_main(["export-firmware", "--no-mag", "--out", str(tmp_path / "fw6")]) == 0
    assert cli_main(["export-firmware", "--out", str(tmp_path / "fw9")]) == 0
    h6 = (tmp_path / "fw6" / "acs_params.h").read_text()
    h9 = (tmp_path / "fw9" / "acs_params.h").read_text()
    assert f'#define ACS_PARAMS_SHA256 "{hashlib.sha256(D6.read_bytes()).hexdigest()}"' in h6
    assert f'#define ACS_PARAMS_SHA256 "{hashlib.sha256(D9.read_bytes()).hexdigest()}"' in h9
    assert "#define ACS_DEFAULT_USE_MAG 0" in h6 and "#define ACS_DEFAULT_USE_MAG 1" in h9
    # --no-mag with a given file: that file's constants, the settings 6-axis
    assert cli_main(["export-firmware", "--no-mag", "--params", str(D9), "--out", str(tmp_path / "fw9n")]) == 0
    h9n = (tmp_path / "fw9n" / "acs_params.h").read_text()
    assert "#define ACS_DEFAULT_USE_MAG 0" in h9n
    consts = lambda h: [ln for ln in h.splitlines() if ln.startswith("#define ACS_") and "0x" in ln]  # noqa: E731
    assert consts(h9n) == consts(h9) != consts(h6)


def test_tune_without_a_start_file_starts_from_the_mode_defaults(tmp_path):
    from acs_jax.tune import runner
    from acs_jax.tune.config import load_tune_config

    base = ("[data]\nrecordings = [\"x.npz\"]\nloader = \"npz\"\n[tune]\nfree = [\"acc_noise\"]\nuse_mag = {}\n"
            "[loss]\nw_inclination = 1.0\n")
    for use_mag, want in ((False, D6), (True, D9)):
        f = tmp_path / f"t{int(use_mag)}.toml"
        f.write_text(base.format(str(use_mag).lower()))
        cfg = load_tune_config(f)
        assert cfg.init_file is None
        assert runner.initial_params(cfg).values() == load_filter(want)[0].values()
        assert runner.filter_config(cfg) == load_filter(want)[1].replace(use_mag=use_mag)


@needs_cc
def test_c_filter_of_the_6d_defaults_equals_jax(rec):
    """The exported C of the 6-axis defaults (built from the precomputed constants) is the JAX
    filter, as the 9-axis firmware is (tolerance of the firmware equivalence tests)."""
    c = acs_jax.estimate(rec.gyr, rec.acc, None, t=rec.t, backend="c")
    j = acs_jax.estimate(rec.gyr, rec.acc, None, t=rec.t, backend="jax")
    assert c.backend == "c" and j.backend == "jax" and not c.used_mag
    assert _angle_deg(c.quat, j.quat).max() < 1e-3
