"""Re-timing bursty receive times on a steady sample clock (:mod:`acs_jax.io.retime`).

Against known answers: a synthetic sensor clock with lost samples (1 and 10 %), random
delivery delays and stalls delivered in bursts; a packetised link; a clean clock left alone; the lower support line of points
with known delay-free ends. On real data (skips without ``$ACS_JAX_DATA/rasteiro``): on the
steady clock the gyro agrees better with the ABB robot's reference, an independent
measurement of the same motion.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import data_root, needs_data

from acs_jax.io.retime import (apply_time_base, block_hulls, clock_extras, retime, retime_note, steady_clock, steady_period,
                               support_slope)
from acs_jax.io.validate import time_base_bursts
from acs_jax.recording import Recording


def _bursty(seed=0, n=6000, T=0.01, lost=0.01, stalls=5, stall_s=0.5, return_starts=False):
    """(receive times, true sample times) of a 1/T sensor: exponential delays (4 ms), ``lost``
    of the samples missing, and ``stalls`` stalls whose samples arrive 2.5 ms apart at the end."""
    rng = np.random.default_rng(seed)
    tau = np.cumsum(np.where(rng.random(n) < lost, 2 * T, T))
    tau -= tau[0]
    t = tau + rng.exponential(0.004, n)
    k = int(stall_s / T)
    starts = np.sort(rng.choice(np.arange(100, n - 2 * k, 2 * k), stalls, replace=False))
    for s0 in starts:
        t[s0:s0 + k] = tau[s0 + k] + np.arange(k) * 0.0025
    if return_starts:
        return np.maximum.accumulate(t) + np.arange(n) * 1e-7, tau, starts
    return np.maximum.accumulate(t) + np.arange(n) * 1e-7, tau


def test_support_slope_of_points_with_delay_free_ends():
    rng = np.random.default_rng(3)
    i = np.arange(500)
    t = 2.0 + 0.0123 * i + np.r_[0.0, rng.exponential(0.01, 498), 0.0]  # delays ≥ 0, none at the ends
    assert support_slope(t) == pytest.approx(0.0123, rel=1e-12)


def test_steady_clock_recovers_the_sample_times_of_a_bursty_stream():
    t, tau = _bursty()
    assert time_base_bursts(t) is not None  # what --time-base auto acts on
    c = steady_clock(t)
    err = c.t - tau
    err -= np.median(err)  # the clocks' offset is arbitrary
    assert np.abs((t - t[0]) - tau).max() > 0.4  # the stamps: off by a stall
    assert np.abs(err).max() < 2.5 * 0.01  # the steady clock: within 2.5 periods everywhere
    assert np.percentile(np.abs(err), 90) < 0.01
    assert c.period_s == pytest.approx(0.01, rel=1e-3)  # most 1 s blocks hold no lost sample
    assert np.all(np.diff(c.t) > 0) and np.all(c.delay >= -1e-12)
    # the gyro angle a burst under-counts on the stamps is counted on the steady clock:
    w = np.ones_like(t)  # 1 rad/s, all along
    for clock, tol in ((t, None), (c.t, 0.01)):
        dt = np.diff(clock)
        ang = np.sum(w[1:] * dt)
        assert (tol is None) or abs(ang - (tau[-1] - tau[0])) < tol * (tau[-1] - tau[0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_period_counts_lost_samples(seed):
    # 10 % of the samples lost: most 1 s blocks hold several, so the median of the blocks'
    # support slopes (step 1a) is ~10 % long; counting the lost samples of every hull edge
    # (step 1b) recovers the period, and with it the sample times
    t, tau = _bursty(seed=seed, lost=0.10)
    assert np.median(block_hulls(t)[0]) > 1.05 * 0.01
    assert steady_period(t) == pytest.approx(0.01, rel=2e-3)
    err = np.abs(steady_clock(t).t - tau)
    err = np.abs(err - np.median(err))
    # 90 % of the sample times within a third of a period (on the blocks' median: ~4 periods);
    # inside a stall the lost samples between a row and the next delay-free one cannot be
    # seen from receive times (no sample counter): there a few periods
    assert np.percentile(err, 50) < 0.1 * 0.01 and np.percentile(err, 90) < 0.01
    assert err.max() < 15 * 0.01
    # the note counts them: sample periods of the span with no row (true: ~600)
    info = clock_extras(steady_clock(t), t)["time_base"]
    true_lost = int(round((tau[-1] - tau[0]) / 0.01)) - (len(t) - 1)
    assert abs(info["lost_samples"] - true_lost) <= 0.02 * true_lost
    assert f"{info['lost_samples']} samples lost" in retime_note("x", info)


def _packets(seed=0, n=6000, T=0.0115, lost=0.005, sizes=(7, 8)):
    """(receive times, sample times) of a link that delivers 7 or 8 samples at a time, when
    the last of them is taken plus an exponential delay (2 ms), 2.5 ms apart."""
    rng = np.random.default_rng(seed)
    tau = np.cumsum(np.where(rng.random(n) < lost, 2 * T, T))
    tau -= tau[0]
    t = np.empty(n)
    i = 0
    while i < n:
        j = min(i + int(rng.choice(sizes)), n)
        t[i:j] = tau[j - 1] + rng.exponential(0.002) + np.arange(j - i) * 0.0025
        i = j
    return np.maximum.accumulate(t) + np.arange(n) * 1e-7, tau


@pytest.mark.parametrize("seed", [0, 1])
def test_period_of_a_packetised_link_is_not_an_alias(seed):
    # edges between the first rows of packets are 7 or 8 samples long: a period 7/8 or 8/9 of
    # the true one explains them too, with a lost sample per packet; the loss prior refuses it
    t, tau = _packets(seed)
    assert steady_period(t) == pytest.approx(0.0115, rel=1e-3)
    err = steady_clock(t).t - tau
    err = np.abs(err - np.median(err))
    assert np.percentile(err, 90) < 0.5 * 0.0115 and err.max() < 2.0 * 0.0115


def test_period_of_a_clean_clock_and_of_a_long_one():
    rng = np.random.default_rng(4)
    t = 3.0 + np.arange(20000) * 0.002 + rng.uniform(0.0, 2e-4, 20000)  # 500 Hz, 0.2 ms jitter
    assert steady_period(t) == pytest.approx(0.002, rel=2e-4)
    # 4 kHz with 2 % lost: 1 s blocks give hull edges of thousands of rows, longer than the
    # grid search resolves; they join the refinement once the period can count their losses
    T = 2.5e-4
    tau = np.cumsum(np.where(rng.random(240000) < 0.02, 2 * T, T))
    t = np.maximum.accumulate(tau + rng.exponential(0.3 * T, tau.size)) + np.arange(tau.size) * 1e-9
    assert steady_period(t) == pytest.approx(T, rel=1e-4)


def test_clean_clock_is_kept_and_fast_rows_stay_ordered():
    t = 5.0 + np.arange(3000) * 0.004
    np.testing.assert_allclose(steady_clock(t).t, t, atol=1e-9)
    # rows that come faster than the period over whole windows (a logger repeating samples):
    # still strictly increasing, at least a quarter period apart
    t2 = np.r_[np.arange(1000) * 0.01, 10.0 + np.arange(1000) * 0.004, 14.0 + np.arange(1000) * 0.01]
    c = steady_clock(t2)
    assert np.all(np.diff(c.t) >= 0.25 * c.period_s - 1e-12)


def test_bad_time_stamps_are_refused():
    with pytest.raises(ValueError, match="strictly increasing"):
        steady_clock([0.0, 0.1, 0.1, 0.2])
    with pytest.raises(ValueError, match="at least 3"):
        steady_clock([0.0, 0.1])
    with pytest.raises(ValueError, match="finite"):
        steady_clock([0.0, np.nan, 0.2])


def _rec(t):
    n = len(t)
    z = np.zeros((n, 3))
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    return Recording(t=np.asarray(t), gyr=z, acc=acc, name="x", extras={"warnings": ["x: time stamps arrive in bursts (…)"]})


def test_time_base_choices():
    t, _ = _bursty(n=3000)
    rec = _rec(t)
    auto = apply_time_base(rec, "auto")
    assert auto.extras["time_base"]["method"] == "steady"
    (w,) = auto.extras["warnings"]  # the burst warning is answered and replaced by the note
    assert "re-timed on a steady sample clock of 10" in w
    assert apply_time_base(rec, "stamps") is rec
    assert apply_time_base(auto, "steady") is auto  # already re-timed: not twice
    clean = Recording(t=np.arange(3000) * 0.01 + np.random.default_rng(0).uniform(0, 0.003, 3000),
                      gyr=np.zeros((3000, 3)), acc=rec.acc, name="c")
    assert apply_time_base(clean, "auto") is clean  # jittery but not bursty: left alone
    assert "time_base" in apply_time_base(clean, "steady").extras
    with pytest.raises(ValueError, match="time_base"):
        apply_time_base(rec, "uniform")
    assert retime(rec).t[0] == rec.t[0]


def test_load_recording_and_the_command_line_take_the_option(tmp_path, capsys):
    from acs_jax.cli.main import main
    from acs_jax.io import load_recording
    from acs_jax.io.registry import save_recording

    t, _ = _bursty(n=3000)
    rng = np.random.default_rng(1)
    n = len(t)
    rec = Recording(t=t, gyr=rng.normal(0, 0.01, (n, 3)), acc=np.tile([0.0, 0.0, 9.81], (n, 1)) + rng.normal(0, 0.05, (n, 3)),
                    name="b")
    f = tmp_path / "bursty.csv"
    save_recording(rec, f)
    assert "time_base" in load_recording(f).extras
    assert "time_base" not in load_recording(f, time_base="stamps").extras
    out = tmp_path / "out.csv"
    assert main(["estimate", str(f), "--no-mag", "--backend", "jax", "--out", str(out)]) in (0, None)
    assert "re-timed on a steady sample clock" in capsys.readouterr().err
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 0], t, rtol=0, atol=1e-6)  # the output keeps the input's stamps
    with pytest.raises(SystemExit):
        main(["estimate", "--help"])
    assert "--time-base" in capsys.readouterr().out
    # the report shows the clock (period, lost samples, delays) unless asked to keep the stamps
    for extra, shown in (([], True), (["--time-base", "stamps"], False)):
        d = tmp_path / f"rep{len(extra)}"
        assert main(["report", str(f), "--no-mag", "--backend", "jax", "--out", str(d), *extra]) == 0
        assert ("## Time base" in (d / "index.md").read_text()) is shown
        assert (d / "bursty_time_base.png").exists() is shown


S3 = ["V_300", "V_500", "V_800", "V1000", "V1500"]


@needs_data("rasteiro/DataSets")
@pytest.mark.parametrize("speed", S3)
def test_rasteiro_gyro_matches_the_robot_better_on_the_steady_clock(speed):
    """The first turn of Sequencia3 arrives in a burst: on the receive times the gyro's rate
    norm correlates 0.85-0.96 with the robot's (MPU6500), on the steady clock 0.965-0.99."""
    from acs_jax.io.rasteiro import load_rasteiro

    f = data_root() / f"rasteiro/DataSets/{speed}/Sequencia3/MPU6500RM3100.mat"
    stamps = load_rasteiro(f, time_base="stamps")
    steady = load_rasteiro(f)
    r0, r1 = stamps.extras["ref_lag_corr"], steady.extras["ref_lag_corr"]
    assert r1 > 0.96 and r1 > r0 + 0.03
    assert steady.extras["time_base"]["method"] == "steady"
    assert not any("arrive in bursts" in w for w in steady.extras.get("warnings", ()))


def test_api_estimate_counts_a_turn_that_arrives_in_a_burst(capsys):
    """A 6-axis unit that turns about z by 0.3 rad (1 rad/s for 0.3 s) inside each of five
    stalls of its link: the samples of the turn arrive in a burst 2.5 ms apart. The yaw
    change is the turned angle on the steady clock (``time_base="auto"``, the default) and a
    quarter of it on the stamps."""
    import acs_jax

    t, tau, starts = _bursty(seed=2, n=3000, lost=0.0, return_starts=True)
    n = len(t)
    gyr = np.zeros((n, 3))
    for s0 in starts:
        gyr[s0 + 10:s0 + 40, 2] = 1.0
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    turned = np.degrees(0.3 * len(starts))
    yaw = {}
    for tb in ("auto", "stamps"):
        res = acs_jax.estimate(gyr, acc, t=t, backend="jax", time_base=tb)
        y = np.degrees(np.unwrap(np.radians(res.rpy_deg[:, 2])))
        yaw[tb] = y[-1] - y[0]
        np.testing.assert_array_equal(res.t, t)
    assert "re-timed on a steady sample clock" in capsys.readouterr().err
    assert abs(yaw["auto"] - turned) < 0.03 * turned
    assert yaw["stamps"] < 0.4 * turned


# ----------------------------------------------------------------------------- a sample counter
def test_counter_clock_is_exact_where_the_stamps_cannot_be():
    # 10 % lost and stalls: from the stamps alone the lost samples inside a stall cannot be
    # placed (several periods off there); the sensor's 8-bit counter places every sample
    from acs_jax.io.retime import counter_clock

    t, tau = _bursty(seed=1, lost=0.10)
    idx = np.round((tau - tau[0]) / 0.01).astype(int)
    c = counter_clock(t, idx % 256)
    err = c.t - tau
    assert np.ptp(err) < 0.1 * 0.01 and np.all(c.delay >= 0)
    assert c.period_s == pytest.approx(0.01, rel=1e-5) and c.method == "counter"
    assert c.lost == idx[-1] - (idx.size - 1)
    s = steady_clock(t)
    assert np.ptp(s.t - tau) > 5 * 0.01


def test_unwrap_counter_wraps_and_refuses_what_is_not_a_count():
    from acs_jax.io.retime import CounterError, unwrap_counter

    np.testing.assert_array_equal(unwrap_counter([254, 255, 0, 2]), [0, 1, 2, 4])  # 8 bit, one lost
    np.testing.assert_array_equal(unwrap_counter([998, 999, 0, 1]), [0, 1, 2, 3])  # wraps at 1000
    np.testing.assert_array_equal(unwrap_counter([98, 99, 0], modulus=128), [0, 1, 30])
    for bad, row in (([0, 1, 1, 2], 2), ([0, 1.5, 2], 1), ([3, -1, 4], 1)):
        with pytest.raises(CounterError) as e:
            unwrap_counter(bad)
        assert e.value.row == row
    with pytest.raises(CounterError, match="not below the modulus 256"):
        unwrap_counter([0, 300, 2], modulus=256)


def test_csv_with_a_counter_column_is_retimed_from_it(tmp_path):
    from acs_jax.io import load_recording
    from acs_jax.io.registry import save_recording
    from acs_jax.recording import RecordingError

    t, tau = _bursty(seed=2, n=3000, lost=0.08)
    idx = np.round((tau - tau[0]) / 0.01).astype(int)
    n = t.size
    rec = Recording(t=t, gyr=np.zeros((n, 3)), acc=np.tile([0.0, 0.0, 9.81], (n, 1)), name="c",
                    extras={"seq": (idx % 256).astype(float)})
    f = tmp_path / "counted.csv"
    save_recording(rec, f)
    assert f.read_text().splitlines()[0].endswith(",seq")
    got = load_recording(f)
    tb = got.extras["time_base"]
    assert tb["method"] == "counter" and tb["lost_samples"] == idx[-1] - (n - 1)
    assert np.ptp(got.t - (tau - tau[0]) - got.t[0]) < 0.1 * 0.01
    assert any("from its sample counter" in w for w in got.extras["warnings"])
    # a repeated count is a file error naming the line and the column
    lines = f.read_text().splitlines()
    head, rows = lines[0], lines[1:]
    cells = rows[10].split(",")
    cells[-1] = rows[9].split(",")[-1]
    rows[10] = ",".join(cells)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([head] + rows) + "\n")
    # in the default layout a seq column that is no counter is left out, with a warning naming
    # the line (the stamps' own clock is used); a mapping that declares it a counter refuses it
    got = load_recording(bad)
    assert "seq" not in got.extras and got.extras["time_base"]["method"] == "steady"
    assert any("line 12: column seq (the sample counter): repeats" in w and "ignored" in w
               for w in got.extras["warnings"])
    m = tmp_path / "m.toml"
    m.write_text('[columns]\nt = "t"\ngyr = ["gyr_x", "gyr_y", "gyr_z"]\nacc = ["acc_x", "acc_y", "acc_z"]\nseq = "seq"\n')
    with pytest.raises(RecordingError, match=r"line 12: column seq \(the sample counter\): repeats"):
        load_recording(bad, format=str(m))


def test_api_estimate_takes_a_sample_counter(capsys):
    """The turns of the test above, now with 10 % of the samples lost: from the stamps alone the
    lost samples inside a stall cannot be placed, from the counter (``seq=``) they are, and the
    yaw change is the turned angle."""
    import acs_jax
    from acs_jax.recording import RecordingError

    t, tau, starts = _bursty(seed=2, n=3000, lost=0.10, return_starts=True)
    idx = np.round((tau - tau[0]) / 0.01).astype(int)
    n = len(t)
    gyr = np.zeros((n, 3))
    for s0 in starts:
        gyr[s0 + 10:s0 + 40, 2] = 1.0
    # the truth: each turn row's rate held until the next sample (lost ones included)
    turned = np.degrees(np.sum(gyr[:-1, 2] * np.diff(tau)))
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    res = acs_jax.estimate(gyr, acc, t=t, seq=idx % 256, backend="jax")
    y = np.degrees(np.unwrap(np.radians(res.rpy_deg[:, 2])))
    assert abs((y[-1] - y[0]) - turned) < 0.01 * turned
    assert "from its sample counter" in capsys.readouterr().err
    with pytest.raises(RecordingError, match="seq row 5"):
        acs_jax.estimate(gyr, acc, t=t, seq=np.r_[idx[:5], idx[4], idx[6:]] % 256, backend="jax")
    with pytest.raises(ValueError, match="give t="):
        acs_jax.estimate(gyr, acc, rate_hz=100.0, seq=idx % 256)
