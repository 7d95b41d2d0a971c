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
from acs_jax.config import CONFIG_DIR
from acs_jax.filter.files import load_filter_params
from acs_jax.export import hex_literal, parse_hex_literal
from acs_jax.export.constants import _K
from acs_jax.export.firmware import C_SOURCES, C_UNITS, FIRMWARE_SRC, render_params_header, resolve_config
from acs_jax.export.host import STRICT_FLAGS, StateStruct, build_host, host_filter
from acs_jax.filter import FilterParams
from acs_jax.filter.config import FilterConfig

TWO_PI = _K["TWO_PI"]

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
    vals = jax.jit(lambda q: {n: q.value(n) for n in type(q).names()})(p)
    for s in FilterParams.SPECS:
        assert consts[f"ACS_{s.name.upper()}"] == np.float32(vals[s.name]), s.name
    # derived constants: the step's own float32 arithmetic, under jit as in filter.run
    derived = jax.jit(lambda q: (lambda q: {
        "GYR_NOISE2": q.gyr_noise ** 2, "ACC_NOISE2": q.acc_noise ** 2, "MAG_NOISE2": q.mag_noise ** 2,
        "BIAS_NOISE2": q.bias_noise ** 2, "BIAS_REST_NOISE2": q.bias_rest_noise ** 2,
        "INIT_TILT_VAR": q.init_tilt_std ** 2, "INIT_YAW_VAR": q.init_yaw_std ** 2,
        "LP_ACC_W": -TWO_PI * q.lp_acc_hz,
        "ACC_LP_EARTH_W2": (TWO_PI * q.acc_lp_earth_hz) ** 2,
        "ACC_LP_EARTH_Z2": 2.0 * q.acc_lp_earth_damping * (TWO_PI * q.acc_lp_earth_hz),
        "ACC_LP_EARTH_HMAX": 0.25 / ((TWO_PI * q.acc_lp_earth_hz) * (1.0 + q.acc_lp_earth_damping)),
        "ALIGN_END_S": q.align_settle_s + q.align_avg_s})(q.unwrap() if hasattr(q, "unwrap") else q))(p)
    for k, v in derived.items():
        assert consts[f"ACS_{k}"].view(np.uint32) == np.float32(v).view(np.uint32), k
    assert consts["ACS_DT_MAX"] == np.float32(_K["DT_MAX"])
    try:  # the clipping constants are the JAX step's (issue 16, D9)
        from acs_jax.filter.ops import CLIP_FRACTION
        from acs_jax.filter.step import GYR_CLIP_STD
    except ImportError:
        pass
    else:
        assert consts["ACS_CLIP_FRACTION"] == np.float32(CLIP_FRACTION)
        assert consts["ACS_GYR_CLIP_STD"] == np.float32(GYR_CLIP_STD)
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
    for unit in C_UNITS:
        r = subprocess.run([cc, *STRICT_FLAGS, "-O2", "-fsyntax-only", "-I", str(exported), str(exported / unit)],
                           capture_output=True, text=True)
        assert r.returncode == 0 and r.stderr == "", unit
    # every header stands alone (includes what it uses)
    for h in (n for n in C_SOURCES if n.endswith(".h")):
        r = subprocess.run([cc, *STRICT_FLAGS, "-fsyntax-only", "-I", str(exported), "-x", "c", "-"],
                           input=f'#include "{h}"\n', capture_output=True, text=True)
        assert r.returncode == 0 and r.stderr == "", (h, r.stderr)


def test_export_writes_every_source_unchanged(exported):
    for n in C_SOURCES:
        assert (exported / n).read_bytes() == (FIRMWARE_SRC / n).read_bytes(), n
    listed = {p.name for p in FIRMWARE_SRC.glob("*.c")} | {p.name for p in FIRMWARE_SRC.glob("*.h")}
    assert listed == set(C_SOURCES), f"firmware_export/ and C_SOURCES disagree: {sorted(listed ^ set(C_SOURCES))}"


def test_settings_defaults_come_from_the_config():
    p = FilterParams.default()
    text = render_params_header(p, config=FilterConfig(correct_every=3, use_mag=False))
    assert "#define ACS_DEFAULT_CORRECT_EVERY 3UL" in text and "#define ACS_DEFAULT_USE_MAG 0" in text
    assert "#define ACS_DEFAULT_GYR_RANGE 0x0p+0f" in text and "#define ACS_DEFAULT_CORRECTION_HZ 0x0p+0f" in text
    if hasattr(FilterConfig, "for_rate"):  # issue 15/16: the schedule in Hz and the sensor ranges
        text = render_params_header(p, config=FilterConfig(correct_every=None, correction_hz=25.0, gyr_range=0.5,
                                                           acc_range=12.0), rate_hz=200.0)
        consts = {k: parse_hex_literal(v) for k, v in DEFINE.findall(text)}
        assert "#define ACS_DEFAULT_CORRECT_EVERY 0UL" in text
        assert (consts["ACS_DEFAULT_CORRECTION_HZ"], consts["ACS_DEFAULT_SAMPLE_RATE_HZ"]) == (25.0, 200.0)
        assert (consts["ACS_DEFAULT_GYR_RANGE"], consts["ACS_DEFAULT_ACC_RANGE"]) == (np.float32(0.5), 12.0)
        assert consts["ACS_DEFAULT_MAG_RANGE"] == 0.0
    assert resolve_config(p, FilterConfig(correct_every=7)).correct_every == 7
    if "correct_every" not in type(p).names():  # the schedule is the config's alone
        assert resolve_config(p) == FilterConfig()
        assert "#define ACS_DEFAULT_CORRECT_EVERY 12UL" in render_params_header(p)
    # the settings reach the C: default from the header, overridden at init
    f = host_filter(p, config=FilterConfig(correct_every=5))
    assert (f.correct_every, f.use_mag) == (5, True)
    f.run(*(np.zeros((7, 3), np.float32),) * 2, np.zeros((7, 3), np.float32), np.full(7, 25.0, np.float32),
          np.full(7, 0.01, np.float32))
    from acs_jax.export.host import state_fields

    st = state_fields(f)
    assert int(st["correct_every"]) == 5 and int(st["phase"]) == 7 % 5


def test_ctypes_mirror_matches_the_c_struct_field_by_field(tmp_path):
    """A C program prints sizeof/offsetof of every acs_state field (names parsed from
    acs_state.h, the one C description); the ctypes Structure must agree on names, order,
    offsets and sizes, and the JAX state's flat names must all be C fields (but those
    listed in ``c_lacks``)."""
    import ctypes

    text = (FIRMWARE_SRC / "acs_state.h").read_text()
    body = text[text.index("typedef struct {") + len("typedef struct {"):text.index("} acs_state;")]
    body = re.sub(r"/\*.*?\*/", "", body, flags=re.S)
    c_names = []
    for decl in body.split(";"):
        decl = decl.strip()
        if not decl:
            continue
        head = decl.split(",")[0].split()
        names = [head[-1]] + [x.strip() for x in decl.split(",")[1:]]
        c_names += [re.sub(r"\[.*\]", "", n).strip("* ") for n in names]
    py_names = [n for n, _ in StateStruct._fields_]
    assert py_names == c_names, f"ctypes {py_names} != C {c_names}"
    prog = tmp_path / "layout.c"
    lines = ["#include <stddef.h>", "#include <stdio.h>", '#include "acs_state.h"', "int main(void) {",
             '    printf("sizeof %lu\\n", (unsigned long)sizeof(acs_state));']
    for n in c_names:
        lines.append(f'    printf("{n} %lu %lu\\n", (unsigned long)offsetof(acs_state, {n}), '
                     f"(unsigned long)sizeof(((acs_state *)0)->{n}));")
    lines += ["    return 0;", "}"]
    prog.write_text("\n".join(lines) + "\n")
    exe = tmp_path / "layout"
    cc = shutil.which("gcc")
    r = subprocess.run([cc, *STRICT_FLAGS, "-I", str(FIRMWARE_SRC), "-o", str(exe), str(prog)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    out = dict((ln.split()[0], tuple(map(int, ln.split()[1:]))) for ln in
               subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines())
    assert out.pop("sizeof") == (ctypes.sizeof(StateStruct),)
    for n, _ in StateStruct._fields_:
        fld = getattr(StateStruct, n)
        assert out[n] == (fld.offset, fld.size), f"{n}: C (offset, size) {out[n]}, ctypes {(fld.offset, fld.size)}"
    try:
        from acs_jax.filter.state import flat_names
    except ImportError:
        pytest.skip("acs_jax.filter.state.flat_names not available")
    # both ways: every JAX state field is a C field, and every C field is a JAX one but
    # those listed here on purpose (the settings, copied at init, and caches of values
    # that depend on dt only)
    c_only = {"correct_every", "use_mag", "gyr_clip_thr", "acc_clip_thr", "mag_clip_thr", "gyr_clip_k", "clip_on",
              "clipped", "cache_ok", "c_key", "c_dt", "c_a_gyr", "c2_key", "c_a_acc", "c_a_mag", "cache2_ok"}
    missing = set(flat_names()) - set(c_names)
    assert not missing, f"JAX state fields with no C field: {sorted(missing)}"
    extra = set(c_names) - set(flat_names()) - c_only
    assert not extra, f"C state fields that are neither JAX state fields nor listed C-only ones: {sorted(extra)}"
    assert not c_only & set(flat_names()), sorted(c_only & set(flat_names()))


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
