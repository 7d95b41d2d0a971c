"""The BROAD metric on data whose reference frames are not those of the IMU and of magnetic north.

A reference such as a robot's tool orientation (the Rasteiro dataset) differs from what an
attitude filter estimates by two *constant* rotations:

* a **body misalignment** ``S`` (IMU frame → tool frame, a few degrees: mounting), and
* an **earth heading offset** ``E`` (the filter's earth frame, ENU with y along magnetic
  north — or, in 6D, wherever the start-up heading put it — to the reference's earth frame,
  the robot base), a rotation about the vertical: both frames have z up along gravity.

Model: ``q_ref,k ≈ E ⊗ q_est,k ⊗ S⁻¹`` (body→earth quaternions, Hamilton, (w,x,y,z)).

Procedure (the same for every filter, fitted on that filter's own output, so that none is
favoured; the reference is never touched):

1. Over the evaluation mask (finite reference samples only), ``E`` and ``S`` minimise the
   chordal cost ``Σ_k (1 − (q_ref,k · (E ⊗ q_est,k ⊗ S⁻¹))²) = Σ_k sin²(θ_k/2)``
   (θ_k the error angle; ≈ Σ θ_k²/4 for small errors, so close to the RMSE itself), by
   alternating the two closed-form partial solutions from ``E = S = 1``:

   * given ``E``: ``S`` is the chordal mean of ``s_k = q_ref,k⁻¹ ⊗ E ⊗ q_est,k``, the unit
     eigenvector of the largest eigenvalue of ``Σ s_k s_kᵀ``;
   * given ``S``: ``E`` about z is the dominant eigenvector of the 2×2 matrix
     ``Σ (w_k, z_k)ᵀ (w_k, z_k)`` of ``e_k = q_ref,k ⊗ S ⊗ q_est,k⁻¹`` (the ``x, y`` parts of
     ``e_k`` cannot be matched by a rotation about z); with ``earth="full"`` it is the full
     4×4 chordal mean instead (a tilted reference base).

   Each half-step cannot increase the cost, but the alternation has local minima (from
   ``E = 1`` a large heading offset can be taken up as a body rotation while the body is
   near level, leaving a tens-of-degrees "inclination" error): it is started from 12 heading
   offsets 30° apart on a subsample of ≤ ~1000 samples (20 rounds each), and the start of
   lowest cost is refined on all samples (50 rounds, or a change below 1e-12).
2. The BROAD metric (:func:`acs_jax.metrics.broad_rmse`, here as :func:`broad_rmse_np`: total,
   heading, inclination RMSE in degrees over the mask) of the aligned estimate ``E ⊗ q_est ⊗ S⁻¹``.

For 6D runs the same fit is made (the heading offset then also absorbs the arbitrary
start-up heading), and only the inclination is meaningful: heading is not judged.

What the fit can and cannot hide: it removes constant offsets only — a heading that drifts
or jumps, a tilt error that comes and goes, stays in the residual. A constant heading error
of a 9D filter against true north is invisible on such data (the reference has no north).
"""

from __future__ import annotations

import numpy as np

__all__ = ["fit_alignment", "apply_alignment", "aligned_rmse", "broad_rmse_np"]


def _qmul(p, q):
    pw, px, py, pz = np.moveaxis(np.asarray(p, np.float64), -1, 0)
    qw, qx, qy, qz = np.moveaxis(np.asarray(q, np.float64), -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw], axis=-1)


def _conj(q):
    return np.asarray(q, np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def _chordal_mean(p: np.ndarray) -> np.ndarray:
    """Unit quaternion maximising ``Σ (m·p_k)²`` (sign-free; returned with w ≥ 0)."""
    vals, vecs = np.linalg.eigh(p.T @ p)
    m = vecs[:, -1]
    return m if m[0] >= 0 else -m


def _mean_about_z(e: np.ndarray) -> np.ndarray:
    """Rotation about z, ``(c, 0, 0, s)``, maximising ``Σ (c w_k + s z_k)²``."""
    wz = e[:, [0, 3]]
    vals, vecs = np.linalg.eigh(wz.T @ wz)
    c, s = vecs[:, -1]
    if c < 0:
        c, s = -c, -s
    return np.array([c, 0.0, 0.0, s])


def _cost(q_est, q_ref, E, S):
    a = _qmul(_qmul(E[None], q_est), _conj(S)[None])
    return float(np.mean(1.0 - np.sum(a * q_ref, axis=1) ** 2))


def _valid(q_est, q_ref, mask):
    q_est = np.asarray(q_est, np.float64)
    q_ref = np.asarray(q_ref, np.float64)
    ok = np.all(np.isfinite(q_ref), axis=1) & np.all(np.isfinite(q_est), axis=1)
    if mask is not None:
        ok &= np.asarray(mask, bool)
    return q_est, q_ref, ok


def fit_alignment(q_est, q_ref, mask=None, earth: str = "heading", rounds: int = 50,
                  tol: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """``(E, S)``: the earth offset and body misalignment with ``q_ref ≈ E ⊗ q_est ⊗ S⁻¹``
    over ``mask`` (see the module docstring). ``earth``: ``"heading"`` (E about z, default)
    or ``"full"``."""
    if earth not in ("heading", "full"):
        raise ValueError(f"earth must be 'heading' or 'full', got {earth!r}")
    q_est, q_ref, ok = _valid(q_est, q_ref, mask)
    qe = q_est[ok] / np.linalg.norm(q_est[ok], axis=1, keepdims=True)
    qr = q_ref[ok] / np.linalg.norm(q_ref[ok], axis=1, keepdims=True)
    if len(qe) == 0:
        return np.array([1.0, 0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0, 0.0])
    # the alternation has local minima (a heading offset taken up as a body rotation while the
    # body is near level): start from STARTS headings on a subsample, refine the best on all
    sub = slice(None, None, max(1, len(qe) // 1000))
    best = None
    for a in np.arange(STARTS) * (2 * np.pi / STARTS):
        E0 = np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])
        E, S, c = _alternate(qe[sub], qr[sub], E0, earth, 20, tol)
        if best is None or c < best[2]:
            best = (E, S, c)
    E, S, _ = _alternate(qe, qr, best[0], earth, rounds, tol)
    return E, S


STARTS = 12  # initial heading offsets, 30° apart


def _alternate(qe, qr, E, earth, rounds, tol):
    last = np.inf
    S = np.array([1.0, 0.0, 0.0, 0.0])
    for _ in range(rounds):
        # S given E: q_ref ⊗ S ≈ E ⊗ q_est  ⇒  S ≈ q_ref⁻¹ ⊗ E ⊗ q_est
        S = _chordal_mean(_qmul(_conj(qr), _qmul(E[None], qe)))
        # E given S: E ≈ q_ref ⊗ S ⊗ q_est⁻¹
        e = _qmul(_qmul(qr, S[None]), _conj(qe))
        E = _mean_about_z(e) if earth == "heading" else _chordal_mean(e)
        c = _cost(qe, qr, E, S)
        if last - c < tol:
            break
        last = c
    return E, S, c


def apply_alignment(q_est, E, S) -> np.ndarray:
    """``E ⊗ q_est ⊗ S⁻¹``."""
    return _qmul(_qmul(np.asarray(E, np.float64)[None], np.asarray(q_est, np.float64)), _conj(S)[None])


def _angle_deg(q) -> float:
    return float(np.degrees(2.0 * np.arctan2(np.linalg.norm(q[1:]), abs(q[0]))))


def broad_rmse_np(q_est, q_ref, mask=None) -> dict[str, float]:
    """:func:`acs_jax.metrics.broad_rmse` in NumPy float64 (same formulas: ``e = q_est ⊗ q_ref⁻¹``,
    total ``2 atan2(‖e_xyz‖, |e_w|)``, heading ``2 atan2(|e_z|, |e_w|)``, inclination
    ``2 atan2(√(e_x²+e_y²), √(e_w²+e_z²))``; RMSE in degrees over the mask and the finite
    reference samples). No JAX op is compiled per recording length, so scoring many
    recordings of different lengths stays cheap."""
    q_est, q_ref, ok = _valid(q_est, q_ref, mask)
    e = _qmul(q_est[ok], _conj(q_ref[ok]))
    w, x, y, z = np.abs(e[:, 0]), e[:, 1], e[:, 2], e[:, 3]
    ang = {"total": 2 * np.arctan2(np.sqrt(x * x + y * y + z * z), w), "heading": 2 * np.arctan2(np.abs(z), w),
           "inclination": 2 * np.arctan2(np.sqrt(x * x + y * y), np.sqrt(w * w + z * z))}
    n = max(int(ok.sum()), 1)
    return {k: float(np.degrees(np.sqrt(np.sum(v * v) / n))) for k, v in ang.items()}


def aligned_rmse(q_est, q_ref, mask=None, earth: str = "heading") -> dict[str, float]:
    """BROAD metric after the alignment: ``{"total", "heading", "inclination"}`` RMSE (deg),
    plus ``"body_misalignment_deg"`` and ``"heading_offset_deg"`` (the fitted rotations' angles)."""
    E, S = fit_alignment(q_est, q_ref, mask, earth=earth)
    qa = apply_alignment(q_est, E, S)
    out = broad_rmse_np(qa, q_ref, mask)
    out["body_misalignment_deg"] = _angle_deg(S)
    out["heading_offset_deg"] = float(np.degrees(2.0 * np.arctan2(E[3], E[0]))) if earth == "heading" else _angle_deg(E)
    return out
