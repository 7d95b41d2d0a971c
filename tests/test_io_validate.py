"""Bad input gives one clear line naming the file and the problem; good input passes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acs_jax.io import load_csv, load_recording, save_csv, validate
from acs_jax.io.validate import gyro_scale_fit, time_base_bursts
from acs_jax.recording import Recording, RecordingError
from conftest import FIXTURES, data_root, needs_data

FIX = FIXTURES / "broad_02_excerpt.csv"
HEADER = "t,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,qw,qx,qy,qz,eval_mask"


@pytest.fixture(scope="module")
def fix_lines():
    return FIX.read_text().splitlines()


def _write(tmp_path, lines, name="bad.csv"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def _err(path, *args, **kw) -> str:
    with pytest.raises(RecordingError) as e:
        load_recording(path, *args, **kw)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg, msg
    return msg


def _set(line: str, col: int, value: str) -> str:
    f = line.split(",")
    f[col] = value
    return ",".join(f)


# ------------------------------------------------------------------- structure
def test_missing_columns_are_named(tmp_path, fix_lines):
    cols = HEADER.split(",")
    keep = [i for i, c in enumerate(cols) if c not in ("gyr_y", "acc_z")]
    lines = [",".join(line.split(",")[i] for i in keep) for line in fix_lines[:50]]
    msg = _err(_write(tmp_path, lines))
    assert "missing column(s) gyr_y, acc_z" in msg


def test_incomplete_optional_group(tmp_path, fix_lines):
    cols = HEADER.split(",")
    keep = [i for i, c in enumerate(cols) if c != "mag_z"]
    lines = [",".join(line.split(",")[i] for i in keep) for line in fix_lines[:50]]
    msg = _err(_write(tmp_path, lines))
    assert "incomplete column group mag" in msg and "mag_z" in msg


def test_empty_and_header_only_files(tmp_path, fix_lines):
    assert "empty file" in _err(_write(tmp_path, [""], "e.csv"))
    assert "no data rows" in _err(_write(tmp_path, fix_lines[:1], "h.csv"))
    for suffix in (".hdf5", ".mat", ".npz"):
        p = tmp_path / f"zero{suffix}"
        p.write_bytes(b"")
        assert "empty file" in _err(p)


def test_truncated_csv_last_row(tmp_path, fix_lines):
    lines = fix_lines[:100] + [",".join(fix_lines[100].split(",")[:5])]
    msg = _err(_write(tmp_path, lines))
    assert "truncated file? last line 101 has 5 of 15 fields" in msg


def test_short_row_in_the_middle(tmp_path, fix_lines):
    lines = fix_lines[:10] + [",".join(fix_lines[10].split(",")[:14])] + fix_lines[11:40]
    assert "line 11 has 14 fields, expected 15" in _err(_write(tmp_path, lines))


def test_not_a_number(tmp_path, fix_lines):
    lines = fix_lines[:40]
    lines[7] = _set(lines[7], 4, "abc")
    assert "line 8, column acc_x: 'abc' is not a number" in _err(_write(tmp_path, lines))


@pytest.mark.parametrize("suffix", [".hdf5", ".mat", ".npz"])
def test_truncated_binary_files(tmp_path, suffix):
    if suffix == ".npz":
        from acs_jax.io import save_recording

        src = tmp_path / "full.npz"
        save_recording(load_csv(FIX).slice(0, 300), src)
    else:
        src = FIXTURES / f"broad_02_excerpt{suffix}"
    b = src.read_bytes()
    p = tmp_path / f"cut{suffix}"
    p.write_bytes(b[: int(len(b) * 0.8)])
    assert "truncated or corrupt" in _err(p)


def test_binary_data_in_csv(tmp_path):
    p = tmp_path / "b.csv"
    p.write_bytes((FIXTURES / "broad_02_excerpt.hdf5").read_bytes()[:5000])
    assert "binary data" in _err(p)


# ------------------------------------------------------------------- values
def test_nan_and_inf_rows_named(tmp_path, fix_lines):
    lines = list(fix_lines[:200])
    for k in (5, 6, 150):
        lines[k] = _set(lines[k], 2, "nan")
    msg = _err(_write(tmp_path, lines))
    assert "NaN in column gyr_y at lines 6, 7, 151" in msg
    lines = list(fix_lines[:200])
    lines[20] = _set(lines[20], 9, "inf")
    assert "Inf in column mag_z at line 21" in _err(_write(tmp_path, lines, "inf.csv"))
    lines = list(fix_lines[:200])
    lines[30] = _set(lines[30], 5, "")
    assert "empty cell at row 30 column acc_y (line 31)" in _err(_write(tmp_path, lines, "empty_cell.csv"))  # D18


def test_many_nan_rows_are_summarised():
    rec = load_csv(FIX)
    gyr = rec.gyr.copy()
    gyr[100:130, 0] = np.nan
    with pytest.raises(RecordingError, match=r"NaN in column gyr_x at samples 100, 101, 102, 103, 104 and 25 more"):
        validate(rec.replace(gyr=gyr))


def test_nan_in_reference_is_allowed(tmp_path, fix_lines):
    lines = list(fix_lines[:300])
    for k in range(1, 40):
        lines[k] = _set(lines[k], 10, "nan")
    lines[50] = _set(lines[50], 11, "")
    rec = load_recording(_write(tmp_path, lines))
    assert np.isnan(rec.quat_ref[:39, 0]).all() and np.isnan(rec.quat_ref[49, 1])


@needs_data("broad/02_undisturbed_slow_rotation_B.hdf5")
def test_real_broad_reference_nan_rows_load():
    rec = load_recording(data_root() / "broad/02_undisturbed_slow_rotation_B.hdf5")
    assert (~np.isfinite(rec.quat_ref).all(axis=1)).sum() > 1000  # optical dropouts, allowed


def test_timestamps_backwards_and_duplicate(tmp_path, fix_lines):
    lines = list(fix_lines[:100])
    lines[40], lines[41] = lines[41], lines[40]
    assert "timestamps (t) go backwards at line 42" in _err(_write(tmp_path, lines))
    lines = list(fix_lines[:100])
    lines[60] = _set(lines[60], 0, lines[59].split(",")[0])
    assert "duplicate timestamps (t) at line 61" in _err(_write(tmp_path, lines, "dup.csv"))


def test_fusion_column_names_in_messages(tmp_path):
    lines = (FIXTURES / "fusion_sensor_data_excerpt.csv").read_text().splitlines()
    lines[3] = _set(lines[3], 8, "nan")
    p = _write(tmp_path, lines)
    assert "NaN in column Magnetometer Y (uT) at line 4" in _err(p)


def test_too_few_samples():
    with pytest.raises(RecordingError, match="no samples"):
        validate(Recording(t=np.zeros(0), gyr=np.zeros((0, 3)), acc=np.zeros((0, 3)), name="x"))
    with pytest.raises(RecordingError, match="only one sample"):
        validate(Recording(t=np.zeros(1), gyr=np.zeros((1, 3)), acc=np.ones((1, 3)), name="x"))


# ------------------------------------------------------------------- units
def test_acc_in_g_declared_m_s2(tmp_path):
    rec = load_csv(FIX)
    p = tmp_path / "g.csv"
    save_csv(rec.replace(acc=rec.acc / 9.80665), p)
    assert "accelerometer looks like g although m/s2 was declared" in _err(p)


def _mapping(tmp_path, gyr="rad/s", acc="m/s2"):
    m = tmp_path / f"m_{gyr.replace('/', '')}_{acc.replace('/', '')}.toml"
    m.write_text('[columns]\nt = "t"\ngyr = ["gyr_x", "gyr_y", "gyr_z"]\nacc = ["acc_x", "acc_y", "acc_z"]\n'
                 f'[units]\ngyr = "{gyr}"\nacc = "{acc}"\n')
    return m


def test_acc_in_m_s2_declared_g(tmp_path):
    assert "accelerometer looks like m/s2 although g was declared" in _err(FIX, str(_mapping(tmp_path, acc="g")))


def test_acc_raw_counts(tmp_path):
    rec = load_csv(FIX)
    p = tmp_path / "counts.csv"
    save_csv(rec.replace(acc=rec.acc / 9.81 * 2048), p)
    assert "is not near g" in _err(p)


def test_gyro_deg_s_declared_rad_s_fast(tmp_path):
    rec = load_csv(FIX)
    p = tmp_path / "deg.csv"
    save_csv(rec.replace(gyr=np.rad2deg(rec.gyr)), p)
    assert "gyro looks like deg/s although rad/s was declared" in _err(p)


def test_gyro_rad_s_declared_deg_s(tmp_path):
    """Real BROAD motion (rad/s) under a mapping that says deg/s: the accelerometer turns 57× faster."""
    msg = _err(FIX, str(_mapping(tmp_path, gyr="deg/s")))
    assert "gyro looks like rad/s although deg/s was declared" in msg


def _slow_tilt(n=3000, fs=100.0, amp=0.2, f=0.3, seed=1):
    """Roll oscillation φ = amp·sin(2πft) about body x: ω = (φ̇, 0, 0), f_b = g (0, sin φ, cos φ)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    phi = amp * np.sin(2 * np.pi * f * t)
    w = amp * 2 * np.pi * f * np.cos(2 * np.pi * f * t)
    gyr = np.stack([w, 0 * w, 0 * w], 1) + rng.normal(0, 0.005, (n, 3))
    acc = 9.81 * np.stack([0 * phi, np.sin(phi), np.cos(phi)], 1) + rng.normal(0, 0.03, (n, 3))
    return Recording(t=t, gyr=gyr, acc=acc, name="slow_tilt")


def test_gyro_consistency_catches_slow_deg_s():
    """Slow motion in deg/s has small numbers (p99 < 40), so only the accelerometer consistency can tell."""
    rec = _slow_tilt()
    validate(rec)  # rad/s, correct
    deg = rec.replace(gyr=np.rad2deg(rec.gyr))
    assert np.percentile(np.linalg.norm(deg.gyr, axis=1), 99) < 40
    with pytest.raises(RecordingError, match="gyro looks like deg/s although rad/s was declared"):
        validate(deg)
    validate(deg.replace(gyr=deg.gyr * math.pi / 180))
    s, r2, _ = gyro_scale_fit(rec.t, rec.gyr, rec.acc)
    assert s == pytest.approx(1.0, abs=0.05) and r2 > 0.9


def test_still_recording_gyro_noise_is_not_a_unit_test():
    rng = np.random.default_rng(2)
    n = 2000
    rec = Recording(t=np.arange(n) / 100.0, gyr=rng.normal(0, 2.0, (n, 3)),  # noisy deg/s-sized numbers, no motion
                    acc=np.array([0, 0, 9.81]) + rng.normal(0, 0.02, (n, 3)), name="still")
    validate(rec)
    validate(rec, {"gyr": "deg/s"})


def test_magnetometer_gauss(tmp_path):
    rec = load_csv(FIX)
    with pytest.raises(RecordingError, match="magnetometer looks like gauss"):
        validate(rec.replace(mag=rec.mag / 100))
    with pytest.raises(RecordingError, match="magnetometer looks like nT"):
        validate(rec.replace(mag=rec.mag * 1000))


def test_validate_names_source_and_declared_units():
    rec = _slow_tilt()
    with pytest.raises(RecordingError, match=r"^sim://tilt: accelerometer looks like g although m/s2"):
        validate(rec.replace(acc=rec.acc / 9.81), source="sim://tilt")
    assert validate(rec) is rec


@needs_data("fusion_xio/sensor_data.csv")
def test_real_fusion_declared_rad_s_is_caught(tmp_path):
    """The real hand-held recording's gyro is deg/s; a mapping claiming rad/s is rejected."""
    from acs_jax.config import CONFIG_DIR

    text = (CONFIG_DIR / "formats" / "fusion_xio.toml").read_text().replace('gyr = "deg/s"', 'gyr = "rad/s"')
    m = tmp_path / "wrong.toml"
    m.write_text(text)
    assert "gyro looks like deg/s although rad/s was declared" in _err(data_root() / "fusion_xio/sensor_data.csv", str(m))


@needs_data("broad")
def test_all_real_broad_trials_pass_validation():
    """No false alarms on the 21 real trials (the unit heuristics must not fire on good data)."""
    from acs_jax.io import load_broad

    files = sorted(p for p in (data_root() / "broad").iterdir() if p.suffix in (".hdf5", ".mat"))
    assert files
    for p in files:
        validate(load_broad(p))


def _retimed(t_new):
    rec = load_recording(FIX)
    n = min(rec.n, len(t_new))
    return Recording(t=np.asarray(t_new[:n]), gyr=rec.gyr[:n], acc=rec.acc[:n], mag=rec.mag[:n], name="retimed")


def test_time_stamps_in_bursts_are_warned_about():
    # 100 Hz samples delivered 4 at a time every 40 ms (receive times 0.5 ms apart inside a packet)
    t = np.repeat(np.arange(0, 2000, 4) * 0.01, 4) + np.tile([0.0, 5e-4, 1e-3, 1.5e-3], 500)
    rec = validate(_retimed(t), check_units=False)
    (w,) = rec.extras["warnings"]
    assert "time stamps arrive in bursts" in w and "75 %" in w and "10.0 ms" in w
    b = time_base_bursts(t)
    assert b["period_s"] == pytest.approx(0.01, rel=1e-3) and b["max_s"] == pytest.approx(0.0385, rel=1e-3)


@pytest.mark.parametrize("case", ["uniform", "jitter", "dropped", "gap"])
def test_steady_clocks_are_not_warned_about(case):
    rng = np.random.default_rng(1)
    t = np.arange(2000) * 0.01
    if case == "jitter":  # ±30 % per step, as a phone's sensor events
        t = np.cumsum(0.01 * (1.0 + 0.3 * rng.uniform(-1, 1, 2000)))
    elif case == "dropped":  # 3 % of the samples lost: gaps of 2-3 periods, no bunching
        t = t[rng.uniform(size=2000) > 0.03]
    elif case == "gap":  # one long pause (a logger restarted)
        t = np.concatenate([t[:1000], t[1000:] + 300.0])
    assert time_base_bursts(t) is None
    assert "warnings" not in validate(_retimed(t), check_units=False).extras


@needs_data("rasteiro/DataSets/V1000/Sequencia3/MPU6050RM3100.mat", "broad/02_undisturbed_slow_rotation_B.hdf5")
def test_real_rasteiro_receive_times_are_warned_about_and_broad_is_not():
    from acs_jax.io.rasteiro import load_rasteiro

    ras = load_rasteiro(data_root() / "rasteiro/DataSets/V1000/Sequencia3/MPU6050RM3100.mat", time_base="stamps")
    assert any("time stamps arrive in bursts" in w for w in ras.extras.get("warnings", ()))
    broad = load_recording(data_root() / "broad/02_undisturbed_slow_rotation_B.hdf5")
    assert time_base_bursts(broad.t) is None
