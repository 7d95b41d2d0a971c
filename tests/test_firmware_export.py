"""export-firmware: header constants are the exact float32 JAX values; strict host build."""

from __future__ import annotations

import hashlib
import re
import subprocess
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from acs_jax.cli.main import main as cli_main
from acs_jax.config import CONFIG_DIR, load_filter_params
from acs_jax.export import hex_literal, parse_hex_literal
from acs_jax.export.host import STRICT_FLAGS, build_host, host_filter
from acs_jax.filter import FilterParams
from acs_jax.filter import core

DEFINE = re.compile(r"^#define (ACS_\w+) (\(?-?0x[0-9a-f.]+p[+-]\d+f\)?)$", re.M)
ARRAY = re.compile(r"^#define (ACS_\w+) \{(.*)\}$", re.M)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("fw")
    rc = cli_main(["export-firmware", "--params", str(CONFIG_DIR / "default.toml"), "--out", str(out)])
    assert rc == 0
    return out


def test_hex_literal_roundtrip_exact():
    rng = np.random.default_rng(0)
    vals = np.concatenate([rng.standard_normal(500) * 10.0 ** rng.uniform(-40, 38, 500),
                           [0.0, -0.0, 1e-45, -3.4028235e38, 1.0, 0.1]]).astype(np.float32)
    for v in vals:
        s = hex_literal(v)
        assert s.endswith("f") and "0x" in s
        back = parse_hex_literal(s)
        assert back.view(np.uint32) == v.view(np.uint32), (v, s)
    with pytest.raises(ValueError):
        hex_literal(float("nan"))


def test_header_constants_are_the_jax_float32_values(exported):
    text = (exported / "acs_params.h").read_text()
    consts = {k: parse_hex_literal(v) for k, v in DEFINE.findall(text)}
    p = load_filter_params(CONFIG_DIR / "default.toml")
    # user values: exactly what the jitted step sees (exp of the raw float32)
    vals = jax.jit(lambda q: {n: q.value(n) for n in q.raw})(p)
    for s in FilterParams.SPECS:
        assert consts[f"ACS_{s.name.upper()}"] == np.float32(vals[s.name]), s.name
    # derived constants: the step's own float32 arithmetic, under jit as in filter.run
    derived = jax.jit(lambda q: {
        "GYR_NOISE2": q.gyr_noise ** 2, "ACC_NOISE2": q.acc_noise ** 2, "MAG_NOISE2": q.mag_noise ** 2,
        "BIAS_NOISE2": q.bias_noise ** 2, "BIAS_REST_NOISE2": q.bias_rest_noise ** 2,
        "INIT_TILT_VAR": q.init_tilt_std ** 2, "INIT_YAW_VAR": q.init_yaw_std ** 2,
        "LP_ACC_W": -core._TWO_PI * q.lp_acc_hz,
        "ACC_LP_EARTH_W2": (core._TWO_PI * q.acc_lp_earth_hz) ** 2,
        "ACC_LP_EARTH_Z2": 2.0 * q.acc_lp_earth_damping * (core._TWO_PI * q.acc_lp_earth_hz),
        "ACC_LP_EARTH_HMAX": 0.25 / ((core._TWO_PI * q.acc_lp_earth_hz) * (1.0 + q.acc_lp_earth_damping)),
        "ALIGN_END_S": q.align_settle_s + q.align_avg_s})(p)
    for k, v in derived.items():
        assert consts[f"ACS_{k}"].view(np.uint32) == np.float32(v).view(np.uint32), k
    assert consts["ACS_DT_MAX"] == np.float32(core._DT_MAX)
    sha = hashlib.sha256((CONFIG_DIR / "default.toml").read_bytes()).hexdigest()
    assert f'#define ACS_PARAMS_SHA256 "{sha}"' in text
    assert "#define ACS_CALIB 0" in text


def test_decimal_comments_agree_with_literals(exported):
    text = (exported / "acs_params.h").read_text()
    pairs = re.findall(r"/\* \w+ \[[^\]]*\] = ([-0-9.e+]+)[ :(][^\n]*\n#define ACS_\w+ (\(?-?0x\S+)", text)
    assert len(pairs) > 30
    for dec, lit in pairs:
        assert np.float32(float(dec)) == parse_hex_literal(lit)


def test_host_build_is_warning_free_at_every_optimisation_level(exported):
    for opt in ("-O0", "-O2", "-O3"):
        build_host(exported, opt=opt)  # -Werror: any warning fails the build
    cc = shutil.which("gcc")
    r = subprocess.run([cc, *STRICT_FLAGS, "-O2", "-fsyntax-only", "-I", str(exported), str(exported / "acs_filter.c")],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == ""


def test_calibration_export_matches_jax(tmp_path):
    """A non-identity calibration (matrices, biases, temperature polynomials): C == JAX."""
    from acs_jax.calibration.model import Calibration

    from tests.firmware_helpers import TOL_DEG, angle_deg, jax_run, simulate

    rng = np.random.default_rng(3)
    eye = np.eye(3)
    c = Calibration(
        acc_M=jnp.asarray(eye + 0.02 * rng.standard_normal((3, 3)), jnp.float32), acc_b=jnp.asarray([0.1, -0.05, 0.2], jnp.float32),
        gyr_M=jnp.asarray(eye + 0.01 * rng.standard_normal((3, 3)), jnp.float32), gyr_b=jnp.asarray([0.01, 0.0, -0.02], jnp.float32),
        mag_M=jnp.asarray(eye + 0.05 * rng.standard_normal((3, 3)), jnp.float32), mag_b=jnp.asarray([5.0, -3.0, 2.0], jnp.float32),
        temp_ref=jnp.asarray(25.0, jnp.float32),
        acc_temp_bias=jnp.asarray(1e-3 * rng.standard_normal((3, 2)), jnp.float32),
        acc_temp_scale=jnp.asarray(1e-4 * rng.standard_normal((3, 2)), jnp.float32),
        gyr_temp_bias=jnp.asarray(1e-4 * rng.standard_normal((3, 2)), jnp.float32),
        gyr_temp_scale=jnp.asarray(1e-4 * rng.standard_normal((3, 2)), jnp.float32))
    sim = simulate(n=1500, seed=5)
    sim["temp"] = np.linspace(10.0, 40.0, 1500).astype(np.float32)
    p = FilterParams.default()
    f = host_filter(p, calib=c, workdir=tmp_path)
    assert "#define ACS_CALIB 1" in (tmp_path / "acs_params.h").read_text()
    qc, _ = f.run(sim["gyr"], sim["acc"], sim["mag"], sim["temp"], sim["dt"])
    qj = jax_run(p, **sim, calib=c)
    assert angle_deg(qc, qj).max() <= TOL_DEG


def test_export_cli_errors_are_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[filter]\nacc_noise = -1.0\n")
    assert cli_main(["export-firmware", "--params", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "acc_noise" in err and len(err.splitlines()) == 1
