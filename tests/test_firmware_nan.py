"""The NaN rule (issue 16, D6), the same in C and JAX: a sample with any non-finite input
(gyr, acc, mag, temp or dt) is missing. The state is held, except the correction
schedule's clock, which runs on as for a padding sample; the output is the held attitude.

Checked on a real recording (BROAD trial 2, the stored vector) with NaN/Inf samples put
in the middle: against the JAX with those samples marked invalid (``valid = False``,
exactly the rule) and, where the JAX applies the rule itself, against the JAX on the raw
NaN input.
"""

from __future__ import annotations

import numpy as np
import pytest

from acs_jax.export.host import host_filter
from acs_jax.filter import FilterParams
from tests.firmware_helpers import TOL_DEG, angle_deg, jax_run, load_vector

KEYS = ("gyr", "acc", "mag", "temp", "dt")


def _with_holes():
    v = {k: load_vector("broad_02_slow_rotation")[k].copy() for k in KEYS}
    bad = np.zeros(len(v["dt"]), bool)
    for k, idx, col, val in (("gyr", 0, 1, np.nan), ("dt", 1, None, np.inf),  # before the filter has started
                             ("mag", 30, 0, np.inf),  # during coarse alignment (0.2 s = 57 samples)
                             ("gyr", 700, 0, np.nan), ("acc", slice(1201, 1204), 2, np.inf), ("mag", 1500, 1, np.nan),
                             ("dt", 1800, None, np.nan), ("temp", 2100, None, -np.inf), ("gyr", 2300, 2, -np.inf),
                             ("acc", slice(2400, 2412), 0, np.nan)):  # 12 in a row: a whole correction interval
        if col is None:
            v[k][idx] = val
        else:
            v[k][idx, col] = val
        bad[idx] = True
    return v, bad


@pytest.fixture(scope="module")
def params():
    return FilterParams.default()


@pytest.mark.parametrize("use_mag", [True, False])
def test_nan_samples_hold_the_attitude_and_match_jax(params, use_mag):
    v, bad = _with_holes()
    f = host_filter(params, use_mag=use_mag)
    q, rpy = f.run(*(v[k] for k in KEYS))
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(rpy))
    k = np.flatnonzero(bad)
    k = k[k > 1]  # samples 0 and 1 have no previous output: the initial attitude is held
    assert np.array_equal(q[:2], np.tile(np.float32([1, 0, 0, 0]), (2, 1)))
    assert np.array_equal(q[k].view(np.uint32), q[k - 1].view(np.uint32)), "a missing sample moved the attitude"
    # reference: the JAX with the same samples marked missing (NaNs replaced, so the
    # reference cannot be driven by them)
    clean = {kk: np.where(np.isfinite(a), a, 0.0).astype(np.float32) for kk, a in v.items()}
    q_ref = jax_run(params, **clean, use_mag=use_mag, valid=~bad)
    err = angle_deg(q, q_ref)
    assert err.max() <= TOL_DEG, f"use_mag={use_mag}: max {err.max():.2e} deg against JAX with valid=False"
    # and the same rule applied by the JAX itself, on the raw input
    q_raw = jax_run(params, **v, use_mag=use_mag)
    if not np.all(np.isfinite(q_raw)):
        pytest.skip("the JAX filter does not apply the NaN rule itself yet (D6)")
    err = angle_deg(q, q_raw)
    assert err.max() <= TOL_DEG, f"use_mag={use_mag}: max {err.max():.2e} deg against JAX on the NaN input"


def test_a_missing_sample_holds_the_state_but_runs_the_clock(params):
    """Field by field: after a NaN sample the C state equals the state before, but for the
    schedule phase, which advanced by one (modulo correct_every)."""
    from acs_jax.export.host import state_fields

    v = {k: load_vector("broad_02_slow_rotation")[k][:300] for k in KEYS}
    f = host_filter(params)
    f.run(*(v[k] for k in KEYS))
    before = state_fields(f)
    raw = f.state_bytes()
    f.update(v["gyr"][0], v["acc"][0], v["mag"][0], 25.0, float("nan"))
    after = state_fields(f)
    assert int(after["phase"]) == (int(before["phase"]) + 1) % f.correct_every
    for name in before:
        if name != "phase":
            assert np.array_equal(before[name], after[name]), name
    assert f.state_bytes() != raw  # the clock did move
