"""The correction schedule set in time (issue 15 item 1): ``[config] correction_hz`` gives
``N = round(rate / correction_hz)`` samples per correction at any rate, and a schedule in
samples that corrects too rarely for the recording's rate gets a warning.

Independent reference: the optical ground truth of a real BROAD trial decimated (block
means) to 143, 95 and 48 Hz — the schedule in Hz stays as accurate as correcting at every
sample, where a fixed 12 samples loses accuracy as the rate drops."""

from __future__ import annotations

import numpy as np
import pytest

from acs_jax.api import FilterSource, schedule_warning
from acs_jax.filter import FilterConfig


@pytest.mark.parametrize("rate,n", [(285.714, 12), (143.0, 6), (95.2, 4), (47.6, 2), (20.0, 1), (1000.0, 42)])
def test_for_rate(rate, n):
    assert FilterConfig.shipped().for_rate(rate).correct_every == n
    assert FilterConfig(correct_every=5).for_rate(rate).correct_every == 5  # an explicit N wins


def test_low_correction_rate_warns():
    dt48 = np.full(200, 1 / 48)
    w = schedule_warning(FilterSource(None, FilterConfig(correct_every=12)), dt48)
    assert w and "4 Hz" in w and "correction_hz" in w
    assert schedule_warning(FilterSource(None, None), dt48) is None  # the shipped schedule is in Hz
    assert schedule_warning(FilterSource(None, FilterConfig(correct_every=12)), np.full(200, 1 / 286)) is None


def test_schedule_in_hz_holds_accuracy_at_lower_rates(data_dir):
    from acs_jax.filter import FilterParams, Quaternions, run, to_inputs
    from acs_jax.io import load_recording
    from acs_jax.metrics import broad_rmse
    from acs_jax.sim.decimate import decimate

    f = data_dir / "broad" / "05_undisturbed_slow_rotation_with_breaks_B.hdf5"
    if not f.exists():
        pytest.skip(f"{f} not present")
    rec = load_recording(f)
    p = FilterParams.default()
    for k in (2, 3, 6):
        r = decimate(rec, k)

        def err(cfg):
            q = np.asarray(run(p, cfg, to_inputs(r), reducer=Quaternions(), chunk=16384))
            return broad_rmse(q, r.quat_ref, r.eval_mask)["total"]

        hz, every, n12 = err(FilterConfig.shipped()), err(FilterConfig(correct_every=1)), err(FilterConfig())
        assert hz <= 1.1 * every + 0.05, (k, hz, every)
        if k == 6:  # 48 Hz: 12 samples is a 4 Hz correction rate
            assert n12 > 1.1 * hz, (n12, hz)
