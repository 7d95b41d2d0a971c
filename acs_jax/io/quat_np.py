"""Float64 NumPy quaternion helpers for file output and the C path (no JAX imported).

Same conventions as :mod:`acs_jax.rotation`: ``(w, x, y, z)``, Hamilton, body→earth,
``R = Rz(ψ) Ry(θ) Rx(φ)``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["qmul", "enu_to_ned", "ned_to_enu", "to_rpy", "Q_ENU_TO_NED"]

# the rotation ENU -> NED (x <-> y, z -> -z), as acs_jax.rotation.Q_ENU_TO_NED (NumPy only
# here, so the C path of acs_jax.api imports no JAX; tests/test_rotation.py checks they agree)
Q_ENU_TO_NED = (0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0)


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` (broadcasting, float64)."""
    pw, px, py, pz = np.moveaxis(np.asarray(p, np.float64), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q, np.float64), -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def enu_to_ned(q_enu: np.ndarray) -> np.ndarray:
    """Body→ENU to body→NED: ``q_ned = q_(ENU→NED) ⊗ q_enu``."""
    return qmul(np.asarray(Q_ENU_TO_NED), q_enu)


def to_rpy(q: np.ndarray) -> np.ndarray:
    """``(roll, pitch, yaw)`` in rad, shape (..., 3): ``φ = atan2(R21, R22)``,
    ``θ = atan2(−R20, √(R00² + R10²))``, ``ψ = atan2(R10, R00)``."""
    w, x, y, z = np.moveaxis(np.asarray(q, np.float64), -1, 0)
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    return np.stack([np.arctan2(r21, r22), np.arctan2(-r20, np.hypot(r00, r10)), np.arctan2(r10, r00)], axis=-1)


def ned_to_enu(q_ned: np.ndarray) -> np.ndarray:
    """Body→NED to body→ENU: ``q_enu = q_(ENU→NED)* ⊗ q_ned``."""
    c = np.asarray(Q_ENU_TO_NED) * np.array([1.0, -1.0, -1.0, -1.0])
    return qmul(c, q_ned)
