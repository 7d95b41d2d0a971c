"""CSV loader: default layout, mapping files, the shipped presets, on fixtures and real data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acs_jax.io import load_csv, load_recording, read_mapping, save_csv
from acs_jax.recording import Recording, RecordingError
from conftest import FIXTURES, data_root, needs_data

D2R = math.pi / 180.0
G0 = 9.80665


def _raw(path, skip=1):
    """Independent parse: the numbers as written in the file."""
    return np.loadtxt(path, delimiter=",", skiprows=skip)


# ------------------------------------------------------------------- default layout
def test_default_layout_fixture_matches_numbers_in_file():
    p = FIXTURES / "broad_02_excerpt.csv"
    rec = load_csv(p)
    raw = _raw(p)
    assert rec.n == 2000 == raw.shape[0]
    np.testing.assert_array_equal(rec.t, raw[:, 0])
    np.testing.assert_array_equal(rec.gyr, raw[:, 1:4])
    np.testing.assert_array_equal(rec.acc, raw[:, 4:7])
    np.testing.assert_array_equal(rec.mag, raw[:, 7:10])
    np.testing.assert_array_equal(rec.quat_ref, raw[:, 10:14])
    np.testing.assert_array_equal(rec.eval_mask, raw[:, 14] != 0)
    assert rec.temp is None and rec.frame == "enu"


@needs_data("broad/02_undisturbed_slow_rotation_B.hdf5")
def test_fixture_is_exact_excerpt_of_broad_trial():
    from acs_jax.io import load_broad

    full = load_broad(data_root() / "broad/02_undisturbed_slow_rotation_B.hdf5").slice(10500, 12500)
    ex = load_csv(FIXTURES / "broad_02_excerpt.csv")
    for k in ("gyr", "acc", "mag", "quat_ref", "eval_mask"):
        np.testing.assert_array_equal(getattr(ex, k), getattr(full, k), err_msg=k)
    np.testing.assert_allclose(ex.t, full.t - full.t[0], atol=1e-12)


def test_save_csv_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    n = 50
    t = np.cumsum(rng.uniform(0.004, 0.006, n))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[3] = np.nan  # a missing reference sample survives the round trip
    rec = Recording(t=t, gyr=rng.normal(0, 0.5, (n, 3)) / 3, acc=rng.normal(0, 0.1, (n, 3)) + [0, 0, 9.81],
                    mag=rng.normal(0, 1, (n, 3)) + [20, 0, -40], temp=rng.normal(30, 1, n), quat_ref=q,
                    eval_mask=rng.uniform(size=n) > 0.5)
    p = tmp_path / "r.csv"
    save_csv(rec, p)
    back = load_csv(p)
    assert p.read_text().splitlines()[0] == "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,temp,qw,qx,qy,qz,eval_mask"
    for k in ("t", "gyr", "acc", "mag", "temp", "quat_ref", "eval_mask"):
        np.testing.assert_array_equal(getattr(back, k), getattr(rec, k), err_msg=k)
    assert not list(tmp_path.glob(".*part"))


def test_column_order_and_mask_alias(tmp_path):
    p = tmp_path / "r.csv"
    rows = ["acc_z,acc_y,acc_x,gyr_z,gyr_y,gyr_x,t,mask,other"]
    for k in range(20):
        rows.append(f"9.8,0.1,0.2,0.03,0.02,0.01,{k * 0.01},{'true' if k % 2 else 'false'},x")
    p.write_text("\n".join(rows) + "\n")
    rec = load_csv(p)
    np.testing.assert_array_equal(rec.acc[0], [0.2, 0.1, 9.8])
    np.testing.assert_array_equal(rec.gyr[0], [0.01, 0.02, 0.03])
    np.testing.assert_array_equal(rec.eval_mask, np.arange(20) % 2 == 1)
    assert rec.mag is None and rec.quat_ref is None


# ------------------------------------------------------------------- mapping files
def test_mapping_units_index_columns_delimiter(tmp_path):
    """A headerless, semicolon-separated file with ms, deg/s, g, gauss, K: converted to SI."""
    m = tmp_path / "m.toml"
    m.write_text(
        '[format]\nname = "logger"\ndelimiter = ";"\nskip_rows = 2\nheader = false\n'
        "[columns]\nt = 0\ngyr = [1, 2, 3]\nacc = [4, 5, 6]\nmag = [7, 8, 9]\ntemp = 10\n"
        '[units]\ntime = "ms"\ngyr = "deg/s"\nacc = "g"\nmag = "gauss"\ntemp = "K"\n'
    )
    p = tmp_path / "d.txt"
    lines = ["logger v1", "some banner"]
    for k in range(30):
        lines.append(f"{10 * k};1;-2;3;0.01;0.02;1.0;0.2;0;-0.4;300.15")
    p.write_text("\n".join(lines) + "\n")
    rec = load_csv(p, m)
    np.testing.assert_allclose(rec.t, np.arange(30) * 0.01)
    np.testing.assert_allclose(rec.gyr[0], np.array([1, -2, 3]) * D2R)
    np.testing.assert_allclose(rec.acc[0], np.array([0.01, 0.02, 1.0]) * G0)
    np.testing.assert_allclose(rec.mag[0], [20.0, 0.0, -40.0])
    np.testing.assert_allclose(rec.temp, 27.0)
    assert rec.extras["format"] == "logger"


def test_mapping_sample_counter_column(tmp_path):
    """A sample counter column named by the mapping, wrapping at the mapping's seq_modulus."""
    m = tmp_path / "m.toml"
    m.write_text('[format]\nseq_modulus = 100\n[columns]\nt = "time"\ngyr = ["gx", "gy", "gz"]\n'
                 'acc = ["ax", "ay", "az"]\nseq = "Count"\n')
    p = tmp_path / "d.csv"
    rows = ["time,gx,gy,gz,ax,ay,az,Count"] + [f"{0.01 * k},0,0,0,0,0,9.81,{(90 + k) % 100}" for k in range(30)]
    p.write_text("\n".join(rows) + "\n")
    rec = load_csv(p, m)
    np.testing.assert_array_equal(rec.extras["seq"], (90 + np.arange(30)) % 100)
    assert rec.extras["seq_modulus"] == 100


def test_mapping_errors_are_one_line(tmp_path):
    bad = {
        "[columns]\ngyr = [\"a\", \"b\"]\nacc = [\"c\", \"d\", \"e\"]\nt = \"t\"\n": "columns.gyr needs 3",
        "[columns]\nacc = [\"c\", \"d\", \"e\"]\nt = \"t\"\n": "columns.gyr is required",
        "[columns]\ngyr = [\"a\", \"b\", \"c\"]\nacc = [\"c\", \"d\", \"e\"]\nt = \"t\"\n[units]\ngyr = \"rpm\"\n": "units.gyr",
        "[columns]\ngyr = [\"a\", \"b\", \"c\"]\nacc = [\"c\", \"d\", \"e\"]\n": "sample_rate",
        "[colums]\n": "unknown table",
        "[format]\nseq_modulus = 1\n[columns]\ngyr = [\"a\", \"b\", \"c\"]\nacc = [\"c\", \"d\", \"e\"]\nt = \"t\"\n"
        "seq = \"n\"\n": "seq_modulus",
        "[format]\nseq_modulus = 256\n[columns]\ngyr = [\"a\", \"b\", \"c\"]\nacc = [\"c\", \"d\", \"e\"]\nt = \"t\"\n":
            "columns.seq",
    }
    for i, (text, msg) in enumerate(bad.items()):
        m = tmp_path / f"m{i}.toml"
        m.write_text(text)
        with pytest.raises(RecordingError, match=msg) as e:
            read_mapping(m)
        assert str(m) in str(e.value) and "\n" not in str(e.value)


def test_every_preset_parses():
    from acs_jax.io import preset_paths

    presets = preset_paths()
    assert {"fusion_xio", "imucal_ferraris"} <= set(presets)
    for p in presets.values():
        read_mapping(p)


# ------------------------------------------------------------------- presets on fixtures / real files
def _check_fusion(path, n):
    rec = load_recording(path)  # auto-detected from the header
    assert rec.extras["format"] == "x-io Fusion sensor_data.csv"
    raw = _raw(path)
    assert rec.n == n == raw.shape[0]
    np.testing.assert_array_equal(rec.t, raw[:, 0])
    np.testing.assert_allclose(rec.gyr, raw[:, 1:4] * D2R, rtol=1e-15)
    np.testing.assert_allclose(rec.acc, raw[:, 4:7] * G0, rtol=1e-15)
    np.testing.assert_array_equal(rec.mag, raw[:, 7:10])
    # jittered time stamps are kept: per-sample dt is not constant
    assert np.ptp(np.diff(rec.t)) > 1e-4
    np.testing.assert_array_equal(rec.dt[1:], np.diff(raw[:, 0]))
    return rec


def test_fusion_preset_fixture():
    rec = _check_fusion(FIXTURES / "fusion_sensor_data_excerpt.csv", 500)
    same = load_recording(FIXTURES / "fusion_sensor_data_excerpt.csv", "fusion")
    np.testing.assert_array_equal(same.gyr, rec.gyr)


@needs_data("fusion_xio/sensor_data.csv")
def test_fusion_preset_real():
    rec = _check_fusion(data_root() / "fusion_xio/sensor_data.csv", 13514)
    assert 0.007 < rec.dt.min() < 0.008 and 0.029 < rec.dt.max() < 0.031  # README: dt 7.6-30 ms


def _check_imucal(path, n):
    rec = load_recording(path, "imucal_ferraris")
    raw = _raw(path)
    assert rec.n == n
    np.testing.assert_allclose(rec.t, raw[:, 0] / 102.4, rtol=1e-15)
    np.testing.assert_allclose(rec.gyr, raw[:, 1:4] * D2R, rtol=1e-15)
    np.testing.assert_array_equal(rec.acc, raw[:, 4:7])
    assert rec.sample_rate == pytest.approx(102.4)
    # auto-detection finds the same preset from the header
    assert load_recording(path).extras["format"] == "imucal Ferraris session"
    return rec


def test_imucal_preset_fixture():
    _check_imucal(FIXTURES / "imucal_ferraris_excerpt.csv", 500)


@needs_data("imucal/example_ferraris_session.csv")
def test_imucal_preset_real():
    rec = _check_imucal(data_root() / "imucal/example_ferraris_session.csv", 10376)
    # the static x_p section (x axis up) reads about +g on x
    import json

    sec = json.loads((data_root() / "imucal/example_ferraris_session_list.json").read_text())
    a, b = sec["x_p"] if isinstance(sec["x_p"], list) else (sec["x_p"]["start"], sec["x_p"]["end"])
    assert np.mean(rec.acc[a:b, 0]) == pytest.approx(9.81, abs=0.6)
