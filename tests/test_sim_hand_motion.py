"""The simulated fast hand-moved sensor (acs_jax.sim.hand_motion): it moves as fast as the
issue's unseen recordings, its accelerometer obeys the lever-arm kinematics (checked by
integrating it back to zero velocity, not against the formula that made it), and it is read on
a steady clock at rates that do not divide the simulation rate."""

from __future__ import annotations

import numpy as np
import pytest

from acs_jax.sim.hand_motion import HAND_SCENARIOS, hand_ideal, hand_recordings
from acs_jax.sim.trajectory import GRAVITY, np_quat_rotate_inv


def _rotate(q, v):
    """Body → ENU: R(q) v, as the inverse of np_quat_rotate_inv with the conjugate."""
    return np_quat_rotate_inv(q * np.array([1.0, -1.0, -1.0, -1.0]), v)


def test_hand_motion_specific_force_integrates_back_to_rest():
    """The sensor starts and ends every move at rest, so the earth-frame acceleration
    R f − g integrates to zero velocity wherever the gyro reads zero (a pause); its peak is
    several g and the gyro's 99th percentile is that of a fast hand-moved chain."""
    m = hand_ideal("hand_clean", 30.0, 0)
    dt = float(np.median(np.diff(m.t)))
    a_e = _rotate(m.quat, m.acc) - np.array([0.0, 0.0, GRAVITY])
    v = np.cumsum(0.5 * (a_e[1:] + a_e[:-1]) * dt, axis=0)  # trapezoid
    rest = np.linalg.norm(m.gyr[1:], axis=1) < 1e-9
    assert rest.sum() > 1000
    peak_v = np.abs(v).max()
    assert peak_v > 0.5  # m/s: it moves
    assert np.abs(v[rest]).max() < 1e-3 * peak_v + 1e-3
    assert np.linalg.norm(a_e, axis=1).max() > 2 * GRAVITY
    w = np.linalg.norm(m.gyr[m.t >= 3.0], axis=1)
    assert 4.0 < np.percentile(w, 99) < 11.0


def test_hand_recordings_rates_groups_and_fields():
    recs = hand_recordings([0], rates=(40.0, 107.0), seconds=20.0)
    assert [g for _, (g,) in recs] == [f"sim/{k}/{r}Hz" for k in HAND_SCENARIOS for r in (40, 107)]
    for rec, _ in recs:
        rate = float(rec.name.split("@")[1][:-2])
        np.testing.assert_allclose(np.diff(rec.t), 1.0 / rate, rtol=1e-9)
        assert np.abs(rec.gyr).max() < 17.0  # inside the BMI088's ±1000 °/s: no clipping
        n = np.linalg.norm(rec.mag, axis=1)
        mid = (rec.t > 8.0) & (rec.t < 12.0)
        if "clean" in rec.name:
            assert np.abs(n / 50.0 - 1.0).max() < 0.08
        else:  # ferrous surroundings from 25 % to 75 % of the time
            assert np.abs(n[mid] / 50.0 - 1.0).max() > 0.15
            assert np.abs(n[rec.t < 4.0] / 50.0 - 1.0).max() < 0.08


def test_hand_ideal_unknown_kind():
    with pytest.raises(KeyError, match="hand_clean"):
        hand_ideal("hand_dirty", 10.0, 0)
