"""Tuning losses against the exact BROAD metric, and every tuning config in configs/ loads."""

from __future__ import annotations

import numpy as np
import pytest

from acs_jax.config import CONFIG_DIR
from acs_jax.metrics import error_angles, rmse_deg
from acs_jax.tune.config import load_tune_config
from acs_jax.tune.losses import LossSpec, penalty, reduce_losses, sample_loss


def _rand_quats(rng, n, scale):
    v = rng.normal(size=(n, 3)) * scale
    a = np.linalg.norm(v, axis=1, keepdims=True)
    return np.concatenate([np.cos(a / 2), np.sin(a / 2) * v / a], 1)


def _qmul(p, q):
    w1, x1, y1, z1 = p.T
    w2, x2, y2, z2 = q.T
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], 1)


@pytest.fixture(scope="module")
def pair():
    rng = np.random.default_rng(0)
    q_ref = _rand_quats(rng, 500, 1.5)
    q_est = _qmul(_rand_quats(rng, 500, 0.1), q_ref)
    mask = rng.random(500) > 0.3
    return q_est, q_ref, mask


def test_total_loss_is_square_of_broad_rmse(pair):
    q_est, q_ref, mask = pair
    ell = np.asarray(sample_loss(LossSpec(), q_est, q_ref))
    mse = ell[mask].mean()
    tot = error_angles(q_est, q_ref)[0]
    rmse = float(rmse_deg(tot, mask))
    np.testing.assert_allclose(mse, np.deg2rad(rmse) ** 2, rtol=1e-5)
    # independent check: the angle of the error quaternion computed in NumPy float64
    e = _qmul(q_est, q_ref * np.array([1, -1, -1, -1]))
    ang = 2 * np.arccos(np.clip(np.abs(e[:, 0]), 0, 1))
    np.testing.assert_allclose(np.sqrt(mse), np.sqrt(np.mean(ang[mask] ** 2)), rtol=1e-4)


def test_rmse_reduction_is_mean_of_per_recording_rmse(pair):
    q_est, q_ref, mask = pair
    spec = LossSpec(reduce="rmse")
    ell = np.asarray(sample_loss(spec, q_est, q_ref))
    halves = [slice(0, 250), slice(250, 500)]
    sums = np.array([ell[h][mask[h]].sum() for h in halves])
    counts = np.array([mask[h].sum() for h in halves], float)
    loss, _ = reduce_losses(spec, sums, counts)
    tot = np.asarray(error_angles(q_est, q_ref)[0])
    expect = np.mean([np.deg2rad(float(rmse_deg(tot[h], mask[h]))) for h in halves])
    np.testing.assert_allclose(float(loss), expect, rtol=1e-5)


def test_heading_plus_inclination_squares_approach_total_for_small_errors():
    rng = np.random.default_rng(1)
    q_ref = _rand_quats(rng, 200, 2.0)
    for scale, tol in ((1e-2, 1e-3), (1e-3, 1e-5)):
        q_est = _qmul(_rand_quats(rng, 200, scale), q_ref)
        split = np.asarray(sample_loss(LossSpec(w_total=0.0, w_heading=1.0, w_inclination=1.0), q_est, q_ref))
        total = np.asarray(sample_loss(LossSpec(), q_est, q_ref))
        assert np.max(np.abs(split / total - 1)) < tol * 10


def test_6d_loss_is_inclination_only_and_ignores_heading():
    rng = np.random.default_rng(2)
    q_ref = _rand_quats(rng, 50, 1.0)
    yaw = 0.7
    qz = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    q_est = _qmul(np.tile(qz, (50, 1)), q_ref)  # pure heading error in the earth frame
    assert np.max(np.asarray(sample_loss(LossSpec.for_6d(), q_est, q_ref))) < 1e-10
    np.testing.assert_allclose(np.asarray(sample_loss(LossSpec(w_total=0, w_heading=1), q_est, q_ref)), yaw ** 2, rtol=1e-5)


def test_huber_is_quadratic_then_linear():
    a = np.array([0.0, 0.01, 0.05, 0.2, -0.3])
    d = 0.05
    got = np.asarray(penalty(a, d))
    expect = np.where(np.abs(a) <= d, a ** 2, d * (2 * np.abs(a) - d))
    np.testing.assert_allclose(got, expect, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(penalty(a, 0.0)), a ** 2)


def test_loss_spec_rejects_bad_values():
    with pytest.raises(ValueError, match="reduce"):
        LossSpec(reduce="mean")
    with pytest.raises(ValueError, match="w_total"):
        LossSpec(w_total=-1.0)


@pytest.mark.parametrize("name", ["broad.toml", "broad_6d.toml", "hexapod_sim.toml"])
def test_tuning_configs_load(name):
    cfg = load_tune_config(CONFIG_DIR / name)
    assert cfg.free.filter and cfg.settings.steps > 0
    assert cfg.settings.seg_len % cfg.settings.chunk == 0
    assert cfg.settings.use_mag == (name != "broad_6d.toml")
    if name == "broad_6d.toml":
        assert cfg.loss.w_inclination == 1.0 and cfg.loss.w_total == 0.0
        assert not any(n.startswith("mag_") for n in cfg.free.filter)


@pytest.mark.parametrize("name", ["tuned_broad.toml", "tuned_broad_6d.toml"])
def test_tuned_parameter_files_load(name):
    from acs_jax.config import read_toml

    from acs_jax.filter.files import load_filter
    p, fcfg = load_filter(CONFIG_DIR / name)
    meta = read_toml(CONFIG_DIR / name)["tuning"]
    cfg = load_tune_config(CONFIG_DIR / meta["config"])
    assert meta["mode"] == ("9D" if cfg.settings.use_mag else "6D")
    assert fcfg.use_mag == cfg.settings.use_mag  # the [config] table says which filter the values are for
    vals = p.values()
    assert all(np.isfinite(v) for v in vals.values())
    assert set(meta["free"]) == set(cfg.free.filter)


def test_bad_config_names_file_and_problem(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('[data]\nrecordings = ["x"]\n[tune]\nfree = ["no_such_param"]\n')
    with pytest.raises(ValueError, match=r"bad\.toml: unknown filter parameter"):
        load_tune_config(f)
    f.write_text('[data]\nrecordings = ["x"]\n[tune]\nfree = ["acc_noise"]\nstepz = 3\n')
    with pytest.raises(ValueError, match=r"bad\.toml: \[tune\] unknown key"):
        load_tune_config(f)
