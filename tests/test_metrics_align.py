"""metrics_align: the fitted constant rotations are the ones put in, and nothing else is removed."""

import numpy as np
import pytest

from acs_jax.metrics import broad_rmse
from acs_jax.metrics_align import aligned_rmse, apply_alignment, fit_alignment


def _qmul(p, q):
    from acs_jax.metrics_align import _qmul as m

    return m(p, q)


def _axis_angle(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(deg) / 2
    return np.concatenate([[np.cos(a)], np.sin(a) * axis])


def _random_walk(n=3000, seed=0):
    """A smooth random body→earth trajectory (rotation vector increments)."""
    rng = np.random.default_rng(seed)
    w = np.cumsum(rng.normal(0, 0.02, (n, 3)), axis=0)
    q = np.empty((n, 4))
    q[0] = [1, 0, 0, 0]
    dt = 0.01
    for k in range(1, n):
        r = w[k] * dt
        ang = np.linalg.norm(r)
        dq = np.concatenate([[np.cos(ang / 2)], np.sin(ang / 2) * r / max(ang, 1e-12)])
        q[k] = _qmul(q[k - 1], dq)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _conj(q):
    return q * np.array([1, -1, -1, -1])


def test_recovers_constant_offsets_exactly():
    q_ref = _random_walk()
    E0 = _axis_angle([0, 0, 1], 73.0)
    S0 = _axis_angle([0.3, -0.5, 0.8], 6.0)
    # q_ref = E0 q_est S0⁻¹  ⇔  q_est = E0⁻¹ q_ref S0
    q_est = _qmul(_qmul(_conj(E0)[None], q_ref), S0[None])
    raw = broad_rmse(q_est, q_ref)
    assert raw["total"] > 30  # without alignment the error is the offsets
    E, S = fit_alignment(q_est, q_ref)
    assert abs(abs(np.dot(E, E0)) - 1) < 1e-9 and abs(abs(np.dot(S, S0)) - 1) < 1e-9
    m = aligned_rmse(q_est, q_ref)
    assert m["total"] < 0.05 and m["heading"] < 0.05 and m["inclination"] < 0.05
    assert m["heading_offset_deg"] == pytest.approx(73.0, abs=1e-4)
    assert m["body_misalignment_deg"] == pytest.approx(6.0, abs=1e-4)


def test_time_varying_error_is_not_removed():
    """A heading that drifts 0 → 20° stays in the residual (the fit takes out its mean only),
    and an inclination error that switches sign half-way cannot be fitted away either."""
    q_ref = _random_walk(seed=1)
    n = len(q_ref)
    drift = np.stack([_axis_angle([0, 0, 1], d) for d in np.linspace(0, 20, n)])
    q_est = _qmul(drift, q_ref)
    m = aligned_rmse(q_est, q_ref)
    # a ramp 0..20° about its mean leaves 20/sqrt(12) = 5.77°; the body misalignment (3 more
    # degrees of freedom) can soak up only the part that correlates with the body's attitude
    assert 0.8 * 20 / np.sqrt(12) < m["heading"] < 1.01 * 20 / np.sqrt(12)
    tilt = np.stack([_axis_angle([1, 0, 0], 3.0 if k < n // 2 else -3.0) for k in range(n)])
    m2 = aligned_rmse(_qmul(tilt, q_ref), q_ref)
    assert m2["inclination"] > 2.0


def test_mask_and_nan_reference_are_skipped():
    q_ref = _random_walk(seed=2)
    E0 = _axis_angle([0, 0, 1], -120.0)
    q_est = _qmul(_conj(E0)[None], q_ref)
    q_ref2 = q_ref.copy()
    q_ref2[100:200] = np.nan
    mask = np.ones(len(q_ref), bool)
    mask[:50] = False
    q_est2 = q_est.copy()
    q_est2[:50] = [0, 1, 0, 0]  # garbage where the mask is off
    m = aligned_rmse(q_est2, q_ref2, mask)
    assert m["total"] < 0.05
    qa = apply_alignment(q_est, *fit_alignment(q_est, q_ref))
    assert np.allclose(np.abs(np.sum(qa * q_ref, axis=1)), 1.0, atol=1e-9)


def test_full_earth_rotation_option():
    q_ref = _random_walk(seed=3)
    E0 = _axis_angle([0.1, 0.2, 1.0], 40.0)  # tilted base: not a pure heading offset
    q_est = _qmul(_conj(E0)[None], q_ref)
    assert aligned_rmse(q_est, q_ref)["inclination"] > 1.0
    assert aligned_rmse(q_est, q_ref, earth="full")["total"] < 0.05


def test_numpy_metric_equals_the_jax_metric():
    rng = np.random.default_rng(5)
    q_ref = _random_walk(n=800, seed=5)
    noise = np.stack([_axis_angle(rng.normal(size=3), abs(rng.normal(0, 4))) for _ in range(800)])
    q_est = _qmul(noise, q_ref) * rng.choice([-1, 1], (800, 1))  # sign flips must not matter
    q_ref2 = q_ref.copy()
    q_ref2[10:20] = np.nan
    mask = rng.random(800) > 0.2
    from acs_jax.metrics_align import broad_rmse_np

    a = broad_rmse_np(q_est, q_ref2, mask)
    b = broad_rmse(q_est.astype(np.float32), q_ref2.astype(np.float32), mask)
    for k in ("total", "heading", "inclination"):
        assert a[k] == pytest.approx(b[k], rel=1e-4)


def test_large_heading_offset_mostly_level_motion_is_found():
    """A heading offset of 150° and a body that is level most of the time (yaw turns), tilting
    only at the end (as the robot's Sequencia1: yaw, then pitch): from E = 1 alone the
    alternation ends in a local minimum (the offset taken up as a body rotation, 10° left);
    the multi-start must find the exact answer."""
    import acs_jax.metrics_align as M

    n = 3000
    t = np.linspace(0, 1, n)
    yaw = np.where(t < 0.8, np.radians(90) * np.sin(2 * np.pi * 3 * t), 0)
    pitch = np.where(t >= 0.8, np.radians(30) * np.sin(2 * np.pi * 10 * t), 0)
    z = 0 * t
    q_ref = _qmul(np.column_stack([np.cos(yaw / 2), z, z, np.sin(yaw / 2)]),
                  np.column_stack([np.cos(pitch / 2), z, np.sin(pitch / 2), z]))
    E0 = _axis_angle([0, 0, 1], 150.0)
    S0 = _axis_angle([0.3, 0.5, 0.2], 5.0)
    q_est = _qmul(_qmul(_conj(E0)[None], q_ref), S0[None])
    assert aligned_rmse(q_est, q_ref)["total"] < 0.05
    one = M.STARTS
    try:
        M.STARTS = 1  # the trap is real: a single start from E = 1 does not get there
        assert aligned_rmse(q_est, q_ref)["total"] > 3.0
    finally:
        M.STARTS = one
