"""Shared helpers of the firmware tests: vectors, angle error, the JAX reference."""

from __future__ import annotations

from pathlib import Path

import numpy as np

VECTORS = Path(__file__).resolve().parent / "fixtures" / "firmware"
VECTOR_NAMES = ("broad_02_slow_rotation", "broad_29_stationary_magnet", "fusion_sensor_data")
TOL_DEG = 0.01


def load_vector(name: str) -> dict:
    with np.load(VECTORS / f"{name}.npz") as z:
        return {k: z[k] for k in z.files}


def angle_deg(qa, qb) -> np.ndarray:
    """Rotation angle (deg) between two arrays of quaternions, in float64, robust near 0."""
    a = np.asarray(qa, np.float64)
    b = np.asarray(qb, np.float64)
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    w = np.abs(np.sum(a * b, axis=-1))
    # |a* ⊗ b| vector part via the identity |v|² = 1 − w² is not robust; use the cross terms
    aw, av = a[..., :1], a[..., 1:]
    bw, bv = b[..., :1], b[..., 1:]
    v = aw * bv - bw * av - np.cross(av, bv)
    return np.degrees(2.0 * np.arctan2(np.linalg.norm(v, axis=-1), w))


def jax_run(params, gyr, acc, mag, temp, dt, use_mag=True, calib=None, correct_every=None, valid=None):
    """The JAX filter's quaternions (``filter.run``) for float32 arrays; ``correct_every``
    None: :class:`FilterConfig`'s default; ``valid``: False marks missing samples."""
    import inspect

    import jax
    import jax.numpy as jnp

    from acs_jax.filter import Inputs, run

    n = len(dt)
    inp = Inputs(gyr=jnp.asarray(gyr, jnp.float32), acc=jnp.asarray(acc, jnp.float32),
                 mag=jnp.asarray(mag, jnp.float32), temp=jnp.asarray(temp, jnp.float32),
                 dt=jnp.asarray(dt, jnp.float32), valid=jnp.ones(n, bool) if valid is None else jnp.asarray(valid, bool))
    if "config" in inspect.signature(run).parameters:  # run(params, config, inputs, calib)
        from acs_jax.filter.config import FilterConfig

        cfg = FilterConfig(use_mag=bool(use_mag)) if correct_every is None else FilterConfig(
            correct_every=int(correct_every), use_mag=bool(use_mag))
        return np.asarray(run(params, cfg, inp, calib).q)
    # the one-module filter: correct_every is a parameter, a calibration goes through core.step
    from acs_jax.export.constants import _prepare32
    from acs_jax.filter import init, step

    if correct_every is not None:
        params = params.replace(correct_every=correct_every)
    if calib is None:
        return np.asarray(run(params, inp, use_mag=use_mag).q)
    corr = _prepare32(calib)

    @jax.jit
    def scan(p, c, x):
        return jax.lax.scan(lambda s, xi: step(p, s, xi, c, use_mag), init(p), x)[1].q

    return np.asarray(scan(params, corr, inp))


def simulate(n=3000, fs=100.0, seed=0, jitter=0.0):
    """A simulated 9-axis recording: smooth random rotation, gravity + noise, a constant field."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    dt = np.full(n, 1.0 / fs) * (1.0 + jitter * rng.uniform(-1, 1, n))
    t = np.cumsum(dt) - dt[0]
    w = np.stack([np.sin(0.7 * t + 1.0), 0.8 * np.sin(1.3 * t), 1.2 * np.cos(0.4 * t)], 1) * 1.5
    w[: int(1.0 * fs)] = 0.0  # static start for the alignment
    rots = [Rotation.identity()]
    for k in range(1, n):
        rots.append(rots[-1] * Rotation.from_rotvec(w[k] * dt[k]))
    R = Rotation.concatenate(rots)
    g_e = np.array([0.0, 0.0, 9.81])
    m_e = np.array([0.0, 20.0, -40.0])
    acc = R.inv().apply(g_e) + rng.normal(0, 0.05, (n, 3))
    mag = R.inv().apply(m_e) + rng.normal(0, 0.5, (n, 3))
    gyr = w + 0.01 + rng.normal(0, 0.005, (n, 3))
    return {k: np.asarray(v, np.float32) for k, v in
            dict(gyr=gyr, acc=acc, mag=mag, temp=np.full(n, 25.0), dt=dt).items()}
