"""The magnetic disturbance gates are 0 for a field at its reference (issue 15).

The gates are smooth steps of a deviation ``r ≥ 0`` (norm, dip, heading innovation). The plain
step ``s(z) = ½ + ½ z/(1 + |z|)`` has heavy tails: at ``r = 0`` each still gave 0.07–0.10, and
their sum (≈ 0.26) multiplied R of an undisturbed compass by ≈ 3.6 with the shipped
``mag_gate_gain`` 10. :func:`acs_jax.filter.ops.excess_step` takes that value off. Checked
here against the closed form, and through the whole filter: a clean static field gives a
gate of 0 (below 1e-5), and a field whose norm steps up by 20 % (dip and direction unchanged)
gives the norm gate's closed-form value.
"""

from __future__ import annotations

import numpy as np
import pytest


def _s(z):
    return 0.5 + 0.5 * z / (1.0 + abs(z))


@pytest.mark.parametrize("z0", [-4.0, -4.8, -6.0, -0.5])
def test_excess_step_is_zero_at_its_origin_and_rises_to_one(z0):
    import jax.numpy as jnp

    from acs_jax.filter.ops import excess_step

    assert float(excess_step(jnp.float32(z0), jnp.float32(z0))) == 0.0
    assert float(excess_step(jnp.float32(z0 - 1.0), jnp.float32(z0))) == 0.0  # never negative
    for z in (z0 + 0.3, 0.0, 2.5, 40.0):
        want = (_s(z) - _s(z0)) / (1.0 - _s(z0))
        assert abs(float(excess_step(jnp.float32(z), jnp.float32(z0))) - want) < 2e-6, z
    assert float(excess_step(jnp.float32(1e6), jnp.float32(z0))) > 0.9999


def _static(rate, seconds, step_at=None, factor=1.0):
    """A unit at rest, level, in a field (µT) of 48° dip; past ``step_at`` s the field's norm
    is ``factor`` times larger (direction unchanged)."""
    from acs_jax.filter import Inputs
    import jax.numpy as jnp

    n = int(rate * seconds)
    t = np.arange(n) / rate
    mag = np.tile([0.0, 20.0, -22.0], (n, 1))
    if step_at is not None:
        mag[t >= step_at] *= factor
    f32 = jnp.float32
    return Inputs(gyr=jnp.zeros((n, 3), f32), acc=jnp.tile(jnp.asarray([0.0, 0.0, 9.81], f32), (n, 1)),
                  mag=jnp.asarray(mag, f32), temp=jnp.full((n,), 25.0, f32), dt=jnp.full((n,), 1.0 / rate, f32),
                  valid=jnp.ones((n,), bool)), t


def _gates(inputs):
    from acs_jax.filter import FilterConfig, FilterParams, Outputs, run

    p = FilterParams.default()
    c = FilterConfig.shipped().replace(use_mag=True, correct_every=1)
    out = run(p, c, inputs, reducer=Outputs())
    return p, np.asarray(out.mag_gate, np.float64)


def test_a_field_at_its_reference_is_not_gated():
    inputs, t = _static(100.0, 6.0)
    _, g = _gates(inputs)
    assert np.all(np.isfinite(g))
    assert np.max(np.abs(g[t > 1.0])) < 1e-5, np.max(np.abs(g[t > 1.0]))


def test_a_norm_step_gives_the_norm_gate_of_the_closed_form():
    inputs, t = _static(100.0, 6.0, step_at=3.0, factor=1.2)
    p, g = _gates(inputs)
    k, r0 = float(p.value("mag_norm_sharpness")), float(p.value("mag_norm_threshold"))
    # right after the step the reference is still the old norm: r_n = 0.2; dip and heading
    # are unchanged, so the dip and innovation gates stay 0
    want = (_s(k * (0.2 - r0)) - _s(-k * r0)) / (1.0 - _s(-k * r0))
    i = int(np.searchsorted(t, 3.0))
    assert abs(g[i] - want) < 2e-3, (g[i], want)
    assert np.max(np.abs(g[(t > 1.0) & (t < 2.99)])) < 1e-5
    # the plain step would have given s(k (r - r0)) plus the other two gates' tails
    assert want < _s(k * (0.2 - r0))
