"""Issue 16, input data: mapping keys (D7, D15, D16), empty cells and transposed data (D18),
foreign layouts (the mapping hint, delimiter, decimal comma), magnetometer units (D14) and unit
detection both ways, time-stamp gaps (D5) and duplicate stamps."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from acs_jax.io import load_csv, load_recording, save_csv
from acs_jax.io.validate import DEG_PER_RAD, validate
from acs_jax.recording import Recording, RecordingError, default_max_gap, find_gaps, split_at_gaps
from conftest import FIXTURES, data_root, needs_data

FIX = FIXTURES / "broad_02_excerpt.csv"
HDF = FIXTURES / "broad_02_excerpt.hdf5"


@pytest.fixture(scope="module")
def rec():
    return load_recording(FIX)


def _err(fn, *a, **k) -> str:
    with pytest.raises(RecordingError) as e:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no NumPy RuntimeWarnings on the way
            fn(*a, **k)
    msg = str(e.value)
    assert "\n" not in msg, msg
    return msg


def _toml(tmp_path, text, name="m.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


_NOHDR = """[format]
header = false
{extra}
[columns]
t = 0
gyr = {gyr}
acc = [4, 5, 6]
"""


def _nohdr_csv(tmp_path, rec):
    p = tmp_path / "plain.csv"
    data = np.column_stack([rec.t, rec.gyr, rec.acc, rec.quat_ref])
    np.savetxt(p, data, delimiter=",", fmt="%.17g")
    return p


# ----------------------------------------------------------------------------- D7, D15, D16
def test_negative_column_index_is_an_error(tmp_path, rec):
    csvp = _nohdr_csv(tmp_path, rec)
    m = _toml(tmp_path, _NOHDR.format(extra="", gyr="[1, 2, -1]"))
    msg = _err(load_csv, csvp, m)
    assert str(m) in msg and "columns.gyr" in msg and "negative" in msg
    ok = _toml(tmp_path, _NOHDR.format(extra="", gyr="[1, 2, 3]"), "ok.toml")
    np.testing.assert_array_equal(load_csv(csvp, ok).gyr, rec.gyr)


@pytest.mark.parametrize("rate", ["0", "-100", "0.0", "nan"])
def test_sample_rate_not_positive(tmp_path, rate):
    m = _toml(tmp_path, _NOHDR.format(extra=f"sample_rate = {rate}", gyr="[1, 2, 3]").replace("t = 0\n", ""))
    msg = _err(load_csv, FIX, m)
    assert str(m) in msg and "format.sample_rate" in msg and "positive" in msg


def test_broad_sampling_rate_zero(tmp_path):
    h5py = pytest.importorskip("h5py")
    p = tmp_path / "zero_rate.hdf5"
    p.write_bytes(HDF.read_bytes())
    with h5py.File(p, "r+") as f:
        f.attrs["sampling_rate"] = 0.0
    msg = _err(load_recording, p)
    assert "sampling_rate" in msg and "positive" in msg


@pytest.mark.parametrize("skip", ["-5", "1.5", '"2"'])
def test_skip_rows_must_be_non_negative_integer(tmp_path, skip):
    m = _toml(tmp_path, f'[format]\nskip_rows = {skip}\n[columns]\nt = "t"\ngyr = ["gyr_x", "gyr_y", "gyr_z"]\n'
                        'acc = ["acc_x", "acc_y", "acc_z"]\n')
    msg = _err(load_csv, FIX, m)
    assert str(m) in msg and "format.skip_rows" in msg


def test_unknown_mapping_keys(tmp_path):
    m = _toml(tmp_path, '[format]\ndelimter = ";"\n[columns]\ngyr = ["a", "b", "c"]\nacc = ["d", "e", "f"]\n')
    assert "format.delimter" in _err(load_csv, FIX, m)


# ----------------------------------------------------------------------------- D18
def test_empty_cell_is_named_by_row_and_column(tmp_path):
    lines = FIX.read_text().splitlines()
    f = lines[7].split(",")
    f[2] = ""  # gyr_y of data row 7 (file line 8)
    lines[7] = ",".join(f)
    p = tmp_path / "empty.csv"
    p.write_text("\n".join(lines) + "\n")
    msg = _err(load_recording, p)
    assert "empty cell at row 7 column gyr_y (line 8)" in msg and "NaN" not in msg


def test_transposed_broad_dataset_is_transposed_with_a_warning(tmp_path):
    h5py = pytest.importorskip("h5py")
    p = tmp_path / "transposed.hdf5"
    p.write_bytes(HDF.read_bytes())
    with h5py.File(p, "r+") as f:
        for k in ("imu_gyr", "imu_acc"):
            a = np.asarray(f[k])
            del f[k]
            f[k] = a.T
    ref, got = load_recording(HDF), load_recording(p)
    np.testing.assert_array_equal(got.gyr, ref.gyr)
    np.testing.assert_array_equal(got.acc, ref.acc)
    assert any("transposed imu_gyr (3, 400)" in w for w in got.extras["warnings"])


def test_wrong_shape_broad_dataset(tmp_path):
    h5py = pytest.importorskip("h5py")
    p = tmp_path / "bad.hdf5"
    p.write_bytes(HDF.read_bytes())
    with h5py.File(p, "r+") as f:
        a = np.asarray(f["imu_gyr"])
        del f["imu_gyr"]
        f["imu_gyr"] = a[:, :2]
    assert "imu_gyr has shape (400, 2); expected (N, 3)" in _err(load_recording, p)


# ----------------------------------------------------------------------------- foreign layouts
def _foreign(tmp_path, rec, delim=",", decimal="."):
    """The fixture as another logger writes it: own names, ms, deg/s, g, gauss, other order."""
    names = ["timestamp_ms", "AccX (g)", "AccY (g)", "AccZ (g)", "GyroX (deg/s)", "GyroY (deg/s)",
             "GyroZ (deg/s)", "MagX (gauss)", "MagY (gauss)", "MagZ (gauss)"]
    data = np.column_stack([rec.t * 1e3, rec.acc / 9.80665, rec.gyr * DEG_PER_RAD, rec.mag / 100.0])
    rows = [delim.join(repr(float(v)).replace(".", decimal) for v in r) for r in data]
    p = tmp_path / "foreign.csv"
    p.write_text(delim.join(names) + "\n" + "\n".join(rows) + "\n")
    return p


def _same_sensors(a, b):
    np.testing.assert_allclose(a.t, b.t, rtol=1e-12, atol=1e-12)
    for f in ("gyr", "acc", "mag"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-12, atol=1e-12)


def test_missing_columns_hint_is_a_ready_mapping(tmp_path, rec):
    p = _foreign(tmp_path, rec)
    with pytest.raises(RecordingError) as e:
        load_recording(p)
    msg, hint = str(e.value), e.value.hint
    assert "\n" not in msg and "found: timestamp_ms, AccX (g)" in msg
    assert "--format" in hint and "decimal" in hint and "sample_rate" in hint and "delimiter" in hint
    m = _toml(tmp_path, hint, "guessed.toml")  # the hint, used as it is
    _same_sensors(load_recording(p, str(m)), rec)


def test_missing_columns_hint_in_cli(tmp_path, rec, capsys):
    from acs_jax.cli.main import main

    assert main(["estimate", str(_foreign(tmp_path, rec)), "--out", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err
    assert err.splitlines()[0].startswith("acs-jax estimate: error:") and "[columns]" in err
    assert 'gyr = ["GyroX (deg/s)", "GyroY (deg/s)", "GyroZ (deg/s)"]' in err and 'time = "ms"' in err


def test_hint_without_time_column_and_other_delimiter(tmp_path, rec):
    p = tmp_path / "semi.csv"
    p.write_text("gx;gy;gz;ax;ay;az\n" + "\n".join(";".join(repr(float(v)) for v in r) for r in np.column_stack([rec.gyr, rec.acc]))
                 + "\n")
    with pytest.raises(RecordingError) as e:
        load_recording(p)
    hint = e.value.hint
    assert 'delimiter = ";"' in hint and "sample_rate = " in hint
    m = _toml(tmp_path, hint, "guessed.toml")
    got = load_recording(p, str(m))
    np.testing.assert_allclose(got.gyr, rec.gyr, rtol=1e-15)
    np.testing.assert_allclose(np.diff(got.t), 0.01)


def test_decimal_comma(tmp_path, rec):
    p = _foreign(tmp_path, rec, delim=";", decimal=",")
    m = _toml(tmp_path, """[format]
delimiter = ";"
decimal = ","
[columns]
t = "timestamp_ms"
gyr = ["GyroX (deg/s)", "GyroY (deg/s)", "GyroZ (deg/s)"]
acc = ["AccX (g)", "AccY (g)", "AccZ (g)"]
mag = ["MagX (gauss)", "MagY (gauss)", "MagZ (gauss)"]
[units]
time = "ms"
gyr = "deg/s"
acc = "g"
mag = "gauss"
""")
    _same_sensors(load_recording(p, str(m)), rec)
    bad = _toml(tmp_path, '[format]\ndecimal = ","\n[columns]\ngyr = ["a","b","c"]\nacc = ["d","e","f"]\n'
                          '[format.x]\n'.replace("[format.x]\n", ""), "bad.toml")
    assert "another delimiter" in _err(load_csv, p, bad)


# ----------------------------------------------------------------------------- D14: magnetometer
def _with_mag(tmp_path, rec, mag, name):
    p = tmp_path / name
    save_csv(rec.replace(mag=mag), p)
    return p


def test_tesla_magnetometer_is_called_tesla(tmp_path, rec):
    msg = _err(load_recording, _with_mag(tmp_path, rec, rec.mag * 1e-6, "tesla.csv"))
    assert "looks like tesla" in msg and "gauss" not in msg.split("(")[0]


def test_gauss_magnetometer_is_called_gauss(tmp_path, rec):
    assert "looks like gauss" in _err(load_recording, _with_mag(tmp_path, rec, rec.mag / 100, "gauss.csv"))


def test_nanotesla_magnetometer(tmp_path, rec):
    assert "looks like nT" in _err(load_recording, _with_mag(tmp_path, rec, rec.mag * 1e3, "nt.csv"))


def test_all_zero_magnetometer_suggests_no_mag(tmp_path, rec):
    msg = _err(load_recording, _with_mag(tmp_path, rec, np.zeros_like(rec.mag), "zero.csv"))
    assert "zero" in msg and "--no-mag" in msg and "gauss" not in msg


def test_direction_only_magnetometer(tmp_path, rec):
    unit = rec.mag / np.linalg.norm(rec.mag, axis=1, keepdims=True)
    p = _with_mag(tmp_path, rec, unit, "direction.csv")
    assert "--mag-units au" in _err(load_recording, p)
    for u in ("au", "direction"):
        got = load_recording(p, mag_units=u)
        assert np.median(np.linalg.norm(got.mag, axis=1)) == pytest.approx(50.0)
        np.testing.assert_allclose(got.mag / np.linalg.norm(got.mag, axis=1, keepdims=True), unit, atol=1e-12)
    # the unit through a mapping, and --mag-units overriding a wrong declaration
    assert load_recording(p, mag_units="au").mag.shape == rec.mag.shape


def test_mag_units_override_and_other_formats(tmp_path, rec):
    p = _with_mag(tmp_path, rec, rec.mag * 1e-6, "tesla.csv")
    np.testing.assert_allclose(load_recording(p, mag_units="T").mag, rec.mag, rtol=1e-12)
    h = load_recording(HDF, mag_units="au")
    assert np.median(np.linalg.norm(h.mag, axis=1)) == pytest.approx(50.0)
    assert "CSV input only" in _err(load_recording, HDF, mag_units="gauss")


def test_mag_units_au_gives_the_same_attitude(tmp_path, rec):
    """The filter uses the field's direction and relative norm: direction-only data, rescaled, gives the µT answer."""
    from acs_jax.cli.main import main

    p = _with_mag(tmp_path, rec, rec.mag / 46.0, "scaled.csv")
    o1, o2 = tmp_path / "ut.csv", tmp_path / "au.csv"
    assert main(["estimate", str(FIX), "--out", str(o1)]) == 0
    assert main(["estimate", str(p), "--mag-units", "au", "--out", str(o2)]) == 0
    a, b = (np.loadtxt(o, delimiter=",", skiprows=1) for o in (o1, o2))
    np.testing.assert_allclose(b[:, 1:5] * np.sign(b[:, 1:2]), a[:, 1:5] * np.sign(a[:, 1:2]), atol=2e-3)


# ----------------------------------------------------------------------------- unit detection, both ways
def test_gyro_rad_s_numbers_declared_deg_s(rec):
    """rad/s numbers read as deg/s are 57× too small after conversion."""
    small = rec.replace(gyr=rec.gyr / DEG_PER_RAD)
    assert "looks like rad/s although deg/s" in _err(validate, small, {"gyr": "deg/s"})


def test_gyro_deg_s_numbers_declared_rad_s(rec):
    big = rec.replace(gyr=rec.gyr * DEG_PER_RAD)
    assert "looks like deg/s although rad/s" in _err(validate, big, {"gyr": "rad/s"})


@needs_data("broad/11_undisturbed_slow_translation_B.hdf5")
def test_gyro_unit_weak_fit_translation_trial():
    """A translation trial (R² of the fit 0.15): still caught 57× too small, still passes in the right unit."""
    r = load_recording(data_root() / "broad/11_undisturbed_slow_translation_B.hdf5")
    validate(r)
    assert "looks like rad/s" in _err(validate, r.replace(gyr=r.gyr / DEG_PER_RAD), {"gyr": "deg/s"})


def test_acc_both_ways(rec):
    assert "looks like g although m/s2" in _err(validate, rec.replace(acc=rec.acc / 9.80665))
    assert "looks like m/s2 although g" in _err(validate, rec.replace(acc=rec.acc * 9.80665), {"acc": "g"})


# ----------------------------------------------------------------------------- D5: gaps, duplicates
def _gap_rec(rec, at=1000, gap=10.0):
    t = rec.t.copy()
    t[at:] += gap
    return rec.replace(t=t)


def test_split_at_gaps_library(rec):
    g = _gap_rec(rec)
    assert default_max_gap(g.t) == pytest.approx(1.0)
    np.testing.assert_array_equal(find_gaps(g.t), [1000])
    pieces = split_at_gaps(g)
    assert [p.n for p in pieces] == [1000, 1000]
    assert [p.extras["segment"] for p in pieces] == [(0, 1000), (1000, 2000)]
    np.testing.assert_array_equal(np.concatenate([p.t for p in pieces]), g.t)
    np.testing.assert_array_equal(np.concatenate([p.gyr for p in pieces]), g.gyr)
    assert split_at_gaps(rec) == [rec]
    assert len(split_at_gaps(g, 20.0)) == 1
    assert default_max_gap(np.arange(100) * 0.1) == pytest.approx(5.0)  # 50 × dt above 1 s


def test_gap_is_refused_naming_the_row(tmp_path, rec, capsys):
    from acs_jax.cli.main import main

    p = tmp_path / "gap.csv"
    save_csv(_gap_rec(rec), p)
    out = tmp_path / "o.csv"
    assert main(["estimate", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "row 1001" in err and "--on-gap split" in err
    assert not out.exists()
    assert main(["estimate", str(p), "--out", str(out), "--max-gap", "0"]) == 2
    assert "--max-gap" in capsys.readouterr().err


def test_gap_split_restarts_the_filter(tmp_path, rec):
    """With --on-gap split the rows after the gap are exactly a fresh run over them."""
    from acs_jax.cli.main import main

    g = _gap_rec(rec)
    p, p2 = tmp_path / "gap.csv", tmp_path / "second.csv"
    save_csv(g, p)
    save_csv(g.slice(1000), p2)
    o, o2 = tmp_path / "o.csv", tmp_path / "o2.csv"
    assert main(["estimate", str(p), "--out", str(o), "--on-gap", "split"]) == 0
    assert main(["estimate", str(p2), "--out", str(o2)]) == 0
    a, b = (np.loadtxt(x, delimiter=",", skiprows=1) for x in (o, o2))
    assert a.shape == (2000, 8)
    np.testing.assert_array_equal(a[:, 0], g.t)
    np.testing.assert_array_equal(a[1000:], b)


def _dup_csv(tmp_path, rec, rows=(100, 500, 1500)):
    t = rec.t.copy()
    for k in rows:
        t[k] = t[k - 1]
    p = tmp_path / "dup.csv"
    save_csv(rec.replace(t=t), p)
    return p


def test_duplicate_timestamps_refused_then_repaired(tmp_path, rec):
    p = _dup_csv(tmp_path, rec)
    msg = _err(load_recording, p)
    assert "duplicate timestamps" in msg and "--repair-timestamps" in msg
    got = load_recording(p, repair_timestamps=True)
    assert got.n == rec.n - 3
    keep = np.setdiff1d(np.arange(rec.n), [100, 500, 1500])
    np.testing.assert_array_equal(got.gyr, rec.gyr[keep])
    assert any("dropped 3 sample(s)" in w for w in got.extras["warnings"])


def test_repair_timestamps_cli(tmp_path, rec, capsys):
    from acs_jax.cli.main import main

    p = _dup_csv(tmp_path, rec)
    out = tmp_path / "o.csv"
    assert main(["estimate", str(p), "--out", str(out)]) == 2
    capsys.readouterr()
    assert main(["estimate", str(p), "--out", str(out), "--repair-timestamps"]) == 0
    assert "dropped 3 sample(s) with a duplicate time stamp" in capsys.readouterr().err
    assert np.loadtxt(out, delimiter=",", skiprows=1).shape == (rec.n - 3, 8)


def test_plain_npz_sampling_rate_zero(tmp_path, rec):
    p = tmp_path / "plain.npz"
    np.savez(p, gyr=rec.gyr, acc=rec.acc, sampling_rate=np.array(0.0))
    assert "sampling_rate = 0: must be a positive" in _err(load_recording, p)


def test_microtesla_numbers_declared_gauss(tmp_path, rec):
    """The other direction: µT numbers declared gauss are 100× too large after conversion."""
    p = tmp_path / "ut.csv"
    save_csv(rec, p)
    m = _toml(tmp_path, '[columns]\nt = "t"\ngyr = ["gyr_x", "gyr_y", "gyr_z"]\nacc = ["acc_x", "acc_y", "acc_z"]\n'
                        'mag = ["mag_x", "mag_y", "mag_z"]\n[units]\nmag = "gauss"\n')
    assert "looks like uT although gauss was declared" in _err(load_recording, p, str(m))
    assert "looks like uT although gauss" in _err(load_recording, p, mag_units="gauss")
