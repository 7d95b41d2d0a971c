"""A small simulator of calibration sessions for the calibration tests (NumPy, float64).

Truth: ``f = M_a a + b_a + n_a``, ``w = M_g ω + b_g + n_g`` with white noise; poses are random
orientations held still, joined by smooth rotations; gravity reads +g *up* in the body frame.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from acs_jax.recording import Recording

G = 9.81


def random_truth(rng, upper_acc=True):
    Ma = np.eye(3) + 0.03 * rng.standard_normal((3, 3))
    if upper_acc:
        Ma = np.triu(Ma)
    Mg = np.eye(3) + 0.03 * rng.standard_normal((3, 3))
    return {"acc_M": Ma, "acc_b": 0.3 * rng.standard_normal(3), "gyr_M": Mg, "gyr_b": 0.02 * rng.standard_normal(3)}


def _smooth(n):
    """Positions 0…1 at n + 1 points (smoothstep); the rate between points is their forward difference."""
    s = np.linspace(0, 1, n + 1)
    return s * s * (3 - 2 * s)


def session(rng, truth, n_poses=30, rate=100.0, static_s=3.0, move_s=2.0, acc_noise=0.02, gyr_noise=0.005,
            rotations=None, temp=None, lead_s=0.0):
    """Continuous multi-pose session; ``rotations``: list of scipy Rotations (body→world) to use as poses.

    ``static_s`` / ``move_s``: seconds per pose / per motion, a number or a ``(lo, hi)`` range
    drawn uniformly for each; ``lead_s``: the first pose lasts this much longer (an initial
    static period).
    """
    rots = rotations if rotations is not None else list(Rotation.random(n_poses, random_state=rng))

    def draw(v):
        return float(rng.uniform(*v)) if isinstance(v, (tuple, list)) else float(v)

    R_all, W_all, truth_iv = [], [], []
    n0 = 0
    for k, R in enumerate(rots):
        ns = int(round((draw(static_s) + (lead_s if k == 0 else 0.0)) * rate))
        R_all.append(np.repeat(R.as_matrix()[None], ns, 0))
        W_all.append(np.zeros((ns, 3)))
        truth_iv.append((n0, n0 + ns))
        n0 += ns
        if k + 1 < len(rots):
            nm = int(round(draw(move_s) * rate))
            r = (R.inv() * rots[k + 1]).as_rotvec()          # body-frame rotation vector
            pos = _smooth(nm)
            R_all.append((R * Rotation.from_rotvec(pos[:nm, None] * r)).as_matrix())
            W_all.append(np.diff(pos)[:, None] * r * rate)   # exact: exp(ω Δt) takes sample i to i+1
            n0 += nm
    Rm = np.concatenate(R_all)
    a = np.einsum("nji,j->ni", Rm, np.array([0.0, 0.0, G]))    # Rᵀ g_up
    w = np.concatenate(W_all)
    n = len(a)
    f = a @ truth["acc_M"].T + truth["acc_b"] + acc_noise * rng.standard_normal((n, 3))
    g = w @ truth["gyr_M"].T + truth["gyr_b"] + gyr_noise * rng.standard_normal((n, 3))
    return Recording(t=np.arange(n) / rate, gyr=g, acc=f, temp=temp, name="sim", extras={"true_intervals": truth_iv})


def axis_rotations(axis: int, n: int):
    """Poses that all turn about one body axis (gravity stays in the plane ⟂ to it)."""
    e = np.eye(3)[axis]
    base = Rotation.from_rotvec(np.array([0.0, np.pi / 2, 0.0]) if axis == 2 else np.zeros(3))
    return [base * Rotation.from_rotvec(e * (2 * np.pi * k / n)) for k in range(n)]
