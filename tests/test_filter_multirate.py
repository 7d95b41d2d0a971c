"""Multi-rate filter (``correct_every`` = N): the gyro path at every sample, the corrections
on every N-th sample from the rotation-compensated interval mean of the accelerometer.

Checked against independent answers: float64 quaternion integration of the gyro (between
corrections nothing else may move the attitude), the analytic body-frame gravity of a
constant-rate rotation (the interval mean must not lag), the same filter correcting at
every sample (noise densities make the convergence rate-independent), the C build for
other N, and real BROAD recordings.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import dataclasses

from acs_jax.filter import FilterConfig, FilterParams, Inputs, flat_fields, init, run, step
from acs_jax.filter.state import zeros_interval
from acs_jax.tune.free import FreeSet
from tests.conftest import data_root, needs_data
from tests.firmware_helpers import TOL_DEG, angle_deg, jax_run, simulate

P = FilterParams.default()
CFG6 = FilterConfig(use_mag=False)


def _inputs(gyr, acc, mag, dt):
    n = len(dt)
    f = lambda x: jnp.asarray(np.asarray(x, np.float32))  # noqa: E731
    return Inputs(gyr=f(gyr), acc=f(acc), mag=f(mag), temp=f(np.full(n, 25.0)), dt=f(dt), valid=jnp.ones(n, bool))


def _wxyz(rot: Rotation) -> np.ndarray:
    q = rot.as_quat()  # scipy: (x, y, z, w)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def test_correct_every_is_a_validated_static_setting_never_fitted(tmp_path):
    """``correct_every`` is a whole number in :class:`FilterConfig` (static), not a parameter:
    validated on construction, refused as a free tuning parameter, refused under [filter]."""
    from acs_jax.filter.files import load_filter
    assert FilterConfig().correct_every == 12
    assert FilterConfig(correct_every=3).correct_every == 3
    assert FilterConfig(correct_every=3.0).correct_every == 3  # a TOML 3.0 is the whole number 3
    for bad in (0, 2.5, -1, "x", True):
        with pytest.raises(ValueError, match="whole number"):
            FilterConfig(correct_every=bad)
    assert "correct_every" not in FilterParams.names()
    with pytest.raises(KeyError, match="no parameter 'correct_every'"):
        P.replace(correct_every=3)
    with pytest.raises(ValueError, match="not fitted by gradient descent"):
        FreeSet(filter=("acc_noise", "correct_every"))
    old = tmp_path / "old.toml"
    old.write_text("[filter]\nacc_noise = 0.01\ncorrect_every = 12\n")
    with pytest.raises(ValueError) as e:
        load_filter(old)
    msg = str(e.value)
    assert "\n" not in msg and "old.toml" in msg and "correct_every" in msg and "[config]" in msg
    new = tmp_path / "new.toml"
    new.write_text("[filter]\nacc_noise = 0.01\n[config]\ncorrect_every = 5\n")
    p, cfg = load_filter(new)
    assert cfg == FilterConfig(correct_every=5) and abs(p.values()["acc_noise"] - 0.01) < 1e-8


def test_between_corrections_the_attitude_is_the_integrated_gyro():
    """No correction after the start (N larger than the run): the attitude must follow the
    float64 integral of the gyro, renormalised (and the outputs stay unit quaternions)."""
    n, fs = 600, 200.0
    t = np.arange(n) / fs
    w = np.stack([1.5 * np.sin(2.0 * t), 0.8 * np.cos(1.1 * t), 2.0 * np.sin(0.7 * t + 0.3)], 1)
    q0 = Rotation.from_euler("xyz", [10.0, -20.0, 30.0], degrees=True)
    ref = [q0 * Rotation.from_rotvec(w[0] / fs)]  # every sample is integrated, the first too
    for k in range(1, n):
        ref.append(ref[-1] * Rotation.from_rotvec(w[k] / fs))
    acc = Rotation.concatenate(ref).inv().apply([0.0, 0.0, 9.81])
    inp = _inputs(w, acc, np.zeros((n, 3)), np.full(n, 1.0 / fs))
    q = np.asarray(run(P, CFG6.replace(correct_every=10_000), inp, q0=_wxyz(q0)).q)
    err = angle_deg(q, _wxyz(Rotation.concatenate(ref)))
    assert err.max() < 2e-3, f"max {err.max():.2e} deg"  # float32 over 600 steps
    assert np.abs(np.linalg.norm(q, axis=1) - 1.0).max() < 1e-6


def test_interval_mean_is_rotation_compensated():
    """Constant rate about a horizontal axis, gravity fixed in the earth frame: the interval
    mean seen in the frame of the correction sample points along that sample's own body-frame
    gravity (to second order in the interval's rotation); the plain mean lags by (n - 1)/2 samples."""
    n_c, fs, rate = 12, 100.0, 2.0  # rad/s: 0.24 rad over one interval
    w = np.array([rate, 0.0, 0.3])
    rots = [Rotation.identity()]
    for _ in range(n_c):
        rots.append(rots[-1] * Rotation.from_rotvec(w / fs))
    R = Rotation.concatenate(rots)
    acc = R.inv().apply([0.0, 0.0, 9.81])
    p, cfg = P, CFG6.replace(correct_every=n_c)
    state = init(p, q0=_wxyz(rots[0]))
    x = _inputs(np.tile(w, (n_c + 1, 1)), acc, np.zeros((n_c + 1, 3)), np.full(n_c + 1, 1.0 / fs))
    # sample 0 initialises the low-passes; samples 1 .. n_c make one interval
    for k in range(n_c + 1):
        state, _ = step(p, cfg, state, jax.tree.map(lambda leaf: leaf[k], x))
        if k == 0:  # count the interval from sample 1: restart the sums (and the clock) after the first sample
            state = dataclasses.replace(state, since=zeros_interval(state.t), phase=jnp.zeros(()))
    got = np.asarray(state.lp.acc)  # lp_acc_hz = 1000 Hz: the low-pass passes the mean through
    truth = acc[-1]
    plain = acc[1:].mean(axis=0)

    def angle(u, v):
        return np.degrees(np.arccos(np.clip(np.dot(u, v) / np.linalg.norm(u) / np.linalg.norm(v), -1.0, 1.0)))

    assert angle(plain, truth) > 5.0  # what an uncompensated mean would be off by (11 × 2 rad/s / 2 / 100 Hz)
    assert angle(got, truth) < 0.3, f"{got} vs {truth}: {angle(got, truth):.3f} deg"
    # the first-order rotation lengthens the vectors by mean(θ²)/2 (θ ≤ 0.24 rad): a second-order effect
    assert abs(np.linalg.norm(got) / np.linalg.norm(truth) - 1.0) < 0.012


def test_tilt_convergence_does_not_depend_on_the_correction_rate():
    """Static, tilted 10° from the start attitude: the tilt error decays alike whether the
    filter corrects at every sample or every 12th (noise densities: K/Δ is rate-free)."""
    n, fs = 3000, 100.0
    truth = Rotation.from_euler("xyz", [10.0, 0.0, 0.0], degrees=True)
    acc = np.tile(truth.inv().apply([0.0, 0.0, 9.81]), (n, 1))
    inp = _inputs(np.zeros((n, 3)), acc, np.zeros((n, 3)), np.full(n, 1.0 / fs))
    p = P.replace(acc_noise=0.005)  # a visible time constant (seconds), as with the old defaults
    errs = {}
    for ce in (1, 12):
        q = np.asarray(run(p, CFG6.replace(correct_every=ce), inp, q0=[1.0, 0.0, 0.0, 0.0]).q)
        errs[ce] = angle_deg(q, np.tile(_wxyz(truth), (n, 1)))
    for k in (300, 1000, 2999):  # 3 s, 10 s, 30 s
        assert errs[1][k] < 9.0  # it converges at all ...
        assert abs(errs[12][k] - errs[1][k]) < 0.1 * errs[1][k] + 0.02, (k, errs[1][k], errs[12][k])


@pytest.mark.parametrize("ce", [1, 5])
def test_c_matches_jax_for_other_correction_intervals(ce):
    from acs_jax.export.host import host_filter

    v = simulate(2000, seed=4, jitter=0.2)
    for use_mag in (True, False):
        f = host_filter(P, config=FilterConfig(correct_every=ce, use_mag=use_mag))
        q_c = f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"])[0]
        err = angle_deg(q_c, jax_run(P, **v, use_mag=use_mag, correct_every=ce))
        assert err.max() <= TOL_DEG, f"correct_every={ce} use_mag={use_mag}: max {err.max():.2e} deg"


@needs_data("broad")
def test_correcting_every_12th_sample_costs_no_accuracy_on_broad():
    """Real recordings (21 BROAD trials, 286 Hz): the mean total and inclination RMSE with
    N = 12 within 0.03° of the per-sample filter's, every trial within 0.25° (measured before
    the heading innovation gate: total 1.786 → 1.787°, inclination 0.709 → 0.703°, trials move
    by −0.15 … +0.14°; with it one trial moves by 0.21° in total, the mean still within 0.03°)."""
    from acs_jax.filter import run_batch
    from acs_jax.filter.inputs import stack_inputs
    from acs_jax.filter.scan import Quaternions
    from acs_jax.io.broad import load_broad
    from acs_jax.metrics_align import broad_rmse_np  # NumPy: no compile per trial length

    files = sorted((data_root() / "broad").glob("*.hdf5")) + sorted((data_root() / "broad").glob("*.mat"))
    if len(files) < 21:
        pytest.skip(f"{len(files)} of the 21 BROAD trials under {data_root() / 'broad'}")
    recs = [load_broad(path) for path in files]
    x = stack_inputs(recs)  # one padded batch (the padding is invalid samples after each trial's end)
    res = {1: [], 12: []}
    for ce in res:
        q = np.asarray(run_batch(P, FilterConfig(correct_every=ce), x, reducer=Quaternions()))
        for i, rec in enumerate(recs):
            r = broad_rmse_np(q[i, :rec.n], rec.quat_ref, rec.eval_mask)
            res[ce].append([r["total"], r["inclination"]])
    a, b = np.asarray(res[1]), np.asarray(res[12])
    assert np.abs(b.mean(0) - a.mean(0)).max() < 0.03, (a.mean(0), b.mean(0))
    assert np.abs(b - a).max() < 0.25, np.abs(b - a).max(0)


def test_c_state_mirror_holds_the_schedule_as_jax_does():
    """The host binding's view of the C state (``state_fields``) matches the JAX state's
    multi-rate fields after the same samples: clock phase, interval count and sums."""
    from acs_jax.export.host import host_filter, state_fields
    from acs_jax.filter.run import scan_filter

    cfg = FilterConfig(correct_every=5)
    v = simulate(303, seed=6)  # 303 = 60 whole intervals + 3 samples
    f = host_filter(P, config=cfg)
    f.run(v["gyr"], v["acc"], v["mag"], v["temp"], v["dt"])
    c = state_fields(f)
    s, _ = scan_filter(P, cfg, _inputs(v["gyr"], v["acc"], v["mag"], v["dt"]))
    s = flat_fields(s)
    assert c["aligned"] == 1 and bool(s["aligned"])
    assert c["phase"] == float(s["phase"]) == 3.0
    assert c["n_since"] == float(s["n_since"]) == 3.0
    np.testing.assert_allclose(c["acc_sum"], np.asarray(s["acc_sum"]), rtol=1e-5)
    np.testing.assert_allclose(c["q"], np.asarray(s["q"]), atol=1e-5)
