"""Gyro calibration, eq. (2) ``w = M_g ω + b_g`` (rad/s): rate table, full turns, and rotations between static poses.

* **Rate table** (ACS_SPEC §3): sections at known true rates ``ω_k`` (e.g. ±100 °/s about
  each axis); ``[M_g | b_g]`` by linear least squares of the section means.
* **Full turns** (Ferraris et al. 1995, imucal's session format): the bias ``b_g`` is the
  mean over static sections; for a turn of angle ``θ_j`` about body axis ``j``,
  ``∫ (w − b_g) dt = M_g ∫ ω dt = θ_j M_g e_j``, so column ``j`` of ``M_g`` is the integrated,
  de-biased reading divided by ``θ_j``. The turn direction (sign of ``θ_j``) is taken from
  the data unless given. Exactly determined: the standard deviations are propagated from
  the gyro noise and the bias uncertainty,
  ``Var(∫w_i) = n_j σ_i² Δt² + (n_j Δt)² Var(b_i)``.
* **Between static poses** (Tedaldi et al., ICRA 2014): with ``b_g`` from the static
  poses, integrate ``ω = M_g⁻¹ (w − b_g)`` from the end of pose ``k`` to the start of pose
  ``k+1`` to the rotation ``q_k`` (body ``k+1`` → body ``k``), and minimise
  ``Σ_k ‖q_k⁻¹ ⊗ u_k ⊗ q_k − u_{k+1}‖²`` over the full ``M_g`` (9 parameters), with ``u_k``
  the calibrated gravity direction of pose ``k``. ``M_g`` is thereby expressed in the
  accelerometer's body frame.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.errors import CalibrationError
from acs_jax.calibration.linear import fit_affine
from acs_jax.calibration.lsq import bucket, conditioning_warning, covariance, solve
from acs_jax.calibration.model import Calibration, correct_acc
from acs_jax.calibration.result import FitResult, with_fields, zeros_like_calibration
from acs_jax.rotation import quat_exp, quat_identity, quat_mul, quat_normalize, quat_rotate_inv

__all__ = ["rate_table", "full_turns", "multipose_gyr", "integrate_rotation", "static_bias"]


def rate_table(true_rates, gyr_means, base: Calibration | None = None, dtype=jnp.float64) -> FitResult:
    """Rate-table fit from the mean reading of each section (K, 3) and its true rate (K, 3), rad/s."""
    dtype = jax.dtypes.canonicalize_dtype(dtype)  # float64 only under jax_enable_x64 (else float32, no warning)
    M, b, sM, sb, r, cond = fit_affine(jnp.asarray(true_rates, dtype), jnp.asarray(gyr_means, dtype))
    base = Calibration.identity(dtype) if base is None else base.astype(dtype)
    res = jnp.ravel(r)
    return FitResult(with_fields(base, gyr_M=M, gyr_b=b), with_fields(zeros_like_calibration(base), gyr_M=sM, gyr_b=sb),
                     res, jnp.sqrt(jnp.mean(res**2)), cond, {}, "rate_table",
                     conditioning_warning(float(cond), "rate-table gyro fit"))


def static_bias(gyr, intervals):
    """``(b_g, std b_g, σ per axis)``: mean gyro over static intervals, its standard error, and the sample noise."""
    gyr = np.asarray(gyr, np.float64)
    parts = [gyr[a:b] for a, b in intervals]
    x = np.concatenate(parts)
    sig = np.sqrt(np.mean([p.var(0) for p in parts], axis=0))
    b = x.mean(0)
    return b, sig / np.sqrt(len(x)), sig


def full_turns(gyr, t, turn_sections, static_sections, angle_deg: float = 360.0, signs=None,
               base: Calibration | None = None, dtype=jnp.float64) -> FitResult:
    """Full-turn fit: ``turn_sections`` = [(start, stop)] for the x, y, z turns; ``static_sections`` give the bias.

    ``signs`` (3,) fixes each turn's direction (+1 right-handed about +axis); ``None`` infers it.
    """
    dtype = jax.dtypes.canonicalize_dtype(dtype)  # float64 only under jax_enable_x64 (else float32, no warning)
    gyr = np.asarray(gyr, np.float64)
    t = np.asarray(t, np.float64)
    b, sb, sig = static_bias(gyr, static_sections)
    dt_all = np.diff(t, append=t[-1] + np.median(np.diff(t)))
    W = np.zeros((3, 3))
    V = np.zeros((3, 3))
    theta = np.zeros(3)
    for j, (s, e) in enumerate(turn_sections):
        dt = dt_all[s:e]
        W[:, j] = ((gyr[s:e] - b) * dt[:, None]).sum(0)
        sign = (np.sign(W[j, j]) or 1.0) if signs is None else float(signs[j])
        theta[j] = sign * np.radians(angle_deg)
        T = dt.sum()
        V[:, j] = (dt**2).sum() * sig**2 + T**2 * sb**2
    M = W / theta[None, :]
    sM = np.sqrt(V) / np.abs(theta)[None, :]
    base = Calibration.identity(dtype) if base is None else base.astype(dtype)
    calib = with_fields(base, gyr_M=M, gyr_b=b)
    std = with_fields(zeros_like_calibration(base), gyr_M=sM, gyr_b=sb)
    # residual: angle of each turn after correction minus its nominal angle (rad)
    Minv = np.linalg.inv(M)
    ang = np.array([np.linalg.norm(Minv @ W[:, j]) for j in range(3)])
    res = jnp.asarray(ang - np.radians(angle_deg), dtype)
    cond = jnp.asarray(np.linalg.cond(M / np.linalg.norm(M, axis=0)), dtype)
    return FitResult(calib, std, res, jnp.sqrt(jnp.mean(res**2)), cond,
                     {"turn_angles_deg": jnp.asarray(np.degrees(ang) * np.sign(theta), dtype),
                      "gyr_noise": jnp.asarray(sig, dtype)},
                     "full_turns", conditioning_warning(float(cond), "full-turn gyro fit"))


def integrate_rotation(Minv, b, w, dt):
    """Rotation quaternions ``q`` (…, 4) of the corrected rates over each padded motion (w (…, L, 3), dt (…, L)).

    ``q ← q ⊗ exp(M⁻¹ (w − b) Δt)``; padding has ``Δt = 0``. Pure JAX, differentiable.
    """
    lead = w.shape[:-2]
    w2 = w.reshape((-1,) + w.shape[-2:])
    d2 = dt.reshape((-1, dt.shape[-1]))

    def one(wi, di):
        def step(q, x):
            wk, dk = x
            om = Minv @ (wk - b)
            return quat_normalize(quat_mul(q, quat_exp(om * dk))), None

        q, _ = jax.lax.scan(step, quat_identity((), wi.dtype), (wi, di))
        return q

    return jax.vmap(one)(w2, d2).reshape(lead + (4,))


def _gyr_residual(theta, args):
    w, dt, u0, u1, wt, b = args
    M = theta["M"]
    q = integrate_rotation(jnp.linalg.inv(M), b, w, dt)
    return (wt[:, None] * (quat_rotate_inv(q, u0) - u1)).ravel()


@eqx.filter_jit
def _scan_scale(grid, args):
    return jax.vmap(lambda s: jnp.sum(_gyr_residual({"M": s * jnp.eye(3, dtype=grid.dtype)}, args) ** 2))(grid)


_residual_jit = eqx.filter_jit(_gyr_residual)


def _motions(gyr, t, intervals):
    """Padded gyro (Q, L, 3) and Δt (Q, L) from the end of each static interval to the start of the next.

    ``Q ≥ P − 1`` and ``L`` are rounded up to bucket sizes (padding has Δt = 0), so that
    sessions of similar size share one compilation.
    """
    segs = [(intervals[k][1] - 1, intervals[k + 1][0] + 1) for k in range(len(intervals) - 1)]
    L = bucket(max(e - s for s, e in segs), 1024)
    Q = bucket(len(segs), 64)
    dt_all = np.diff(t, append=t[-1])
    w = np.zeros((Q, L, 3))
    d = np.zeros((Q, L))
    for i, (s, e) in enumerate(segs):
        w[i, : e - s] = gyr[s:e]
        d[i, : e - s] = dt_all[s:e]
        d[i, e - s - 1] = 0.0
    return w, d


def multipose_gyr(gyr, t, intervals, acc_calib: Calibration, acc_means, base: Calibration | None = None,
                  dtype=jnp.float64, solver=None, scale_grid=np.logspace(-1, 1, 41), acc_cov=None,
                  acc_sem=None) -> FitResult:
    """Tedaldi's gyro fit from the rotations between consecutive static poses (see module docstring).

    ``acc_calib`` corrects the pose means ``acc_means`` to gravity directions; ``gyr`` (N, 3),
    ``t`` (N,) the whole recording; ``intervals`` the static poses in time order.

    Standard deviations: the residual-based ``σ̂² (JᵀJ)⁻¹`` treats the residuals as white, but
    each gravity direction enters two residuals and all of them share the accelerometer
    calibration. With ``acc_cov`` (the accelerometer fit's ``extra["param_cov"]``, upper-triangular
    ``acc_M`` assumed) and ``acc_sem`` (P, 3) (standard errors of the pose means), the
    covariance is also propagated, ``A⁻¹ Jᵀ Σ J A⁻¹`` with ``A = JᵀJ`` and
    ``Σ = Σ_gyro + J_f Var(f) J_fᵀ + J_a Cov_a J_aᵀ`` (integrated gyro white noise; pose-mean
    noise; accelerometer calibration; their correlation is neglected), and each parameter
    reports the larger of the two standard deviations.
    """
    dtype = jax.dtypes.canonicalize_dtype(dtype)  # float64 only under jax_enable_x64 (else float32, no warning)
    if len(intervals) < 3:
        raise CalibrationError(f"found {len(intervals)} static poses; the gyro fit without a rate table needs at least 3 "
                               "(better 20-40) poses joined by rotations about different axes")
    gyr = np.asarray(gyr, np.float64)
    t = np.asarray(t, np.float64)
    b, sb, gsig = static_bias(gyr, intervals)
    w, d = _motions(gyr, t, intervals)
    u = np.asarray(correct_acc(acc_calib.astype(jnp.float64), jnp.asarray(acc_means, jnp.float64), acc_calib.temp_ref))
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    Q, nm = w.shape[0], len(intervals) - 1
    pad = np.zeros((Q - nm, 3))
    u0 = np.concatenate([u[:-1], pad + u[:1]])
    u1 = np.concatenate([u[1:], pad + u[:1]])
    wt = np.concatenate([np.ones(nm), np.zeros(Q - nm)])
    # Fit in units of the bias-free reading; a scalar pre-scan over M = s·I makes the start robust.
    args = tuple(jnp.asarray(x, dtype) for x in (w - b * (d[..., None] > 0), d, u0, u1, wt, np.zeros(3)))
    grid = jnp.asarray(scale_grid, dtype)
    s0 = grid[jnp.argmin(_scan_scale(grid, args))]
    theta, std, s2, cond = solve(_gyr_residual, {"M": s0 * jnp.eye(3, dtype=dtype)}, args, solver, n_eff=3 * nm)
    sM = std["M"]
    if acc_cov is not None and acc_sem is not None:
        cov = _propagated_cov(theta["M"], args, nm, np.asarray(acc_means, np.float64), acc_calib, acc_cov, acc_sem,
                              gsig, d)
        sM = jnp.maximum(sM, jnp.asarray(np.sqrt(np.maximum(np.diag(cov), 0.0)).reshape(3, 3), dtype))
    base = Calibration.identity(dtype) if base is None else base.astype(dtype)
    calib = with_fields(base, gyr_M=theta["M"], gyr_b=b)
    stdc = with_fields(zeros_like_calibration(base), gyr_M=sM, gyr_b=sb)
    res = _residual_jit(theta, args)[: 3 * nm]
    return FitResult(calib, stdc, res, jnp.sqrt(jnp.mean(res**2)), cond, {"n_motions": jnp.asarray(nm)},
                     "multipose_gyr", conditioning_warning(float(cond), "multi-pose gyro fit"))


_IU = np.triu_indices(3)


def _skew(v):
    z = jnp.zeros(v.shape[:-1], v.dtype)
    x, y, w = v[..., 0], v[..., 1], v[..., 2]
    return jnp.stack([jnp.stack([z, -w, y], -1), jnp.stack([w, z, -x], -1), jnp.stack([-y, x, z], -1)], -2)


@eqx.filter_jit
def _input_jacobians(M, w, dt, b0, f, Ma0, ba0):
    """``(q, J_f, J_a)``: motion rotations and the residual's Jacobians in the pose means and acc parameters."""
    nm = f.shape[0] - 1
    q = integrate_rotation(jnp.linalg.inv(M), b0, w, dt)[:nm]

    def r_of(f, ba, mu):
        Ma = Ma0.at[_IU].set(mu)
        a = jnp.linalg.solve(Ma, (f - ba).T).T
        u = a / jnp.linalg.norm(a, axis=-1, keepdims=True)
        return (quat_rotate_inv(q, u[:-1]) - u[1:]).ravel()

    mu0 = Ma0[_IU]
    Jf = jax.jacfwd(lambda x: r_of(x.reshape(-1, 3), ba0, mu0))(f.ravel())
    Ja = jax.jacfwd(lambda p: r_of(f, p[:3], p[3:]))(jnp.concatenate([ba0, mu0]))
    return q, Jf, Ja


def _propagated_cov(M, args, nm, acc_means, acc_calib, acc_cov, acc_sem, gyr_sigma, d):
    """Covariance (9, 9) of the flattened ``M_g`` propagated from gyro noise, pose-mean noise and ``acc_cov``."""
    w, dt, u0, _, wt, b0 = args
    dtype = M.dtype
    q, Jf, Ja = _input_jacobians(M, w, dt, b0, jnp.asarray(acc_means, dtype), jnp.asarray(acc_calib.acc_M, dtype),
                                 jnp.asarray(acc_calib.acc_b, dtype))
    Jg = covariance(_gyr_residual, {"M": M}, args, jnp.asarray(3 * nm, dtype))[3][: 3 * nm]   # (3nm, 9), as solve's
    Jf, Ja, Jg = (np.asarray(x, np.float64) for x in (Jf, Ja, Jg))
    Sig = Jf @ np.diag(np.asarray(acc_sem, np.float64).ravel() ** 2) @ Jf.T + Ja @ np.asarray(acc_cov, np.float64) @ Ja.T
    # integrated white gyro noise: a rotation error δ moves the residual by [v]ₓ δ (v the rotated direction)
    v = np.asarray(quat_rotate_inv(q, u0[:nm]), np.float64)
    s2 = (np.asarray(d[:nm], np.float64) ** 2).sum(1)[:, None] * np.asarray(gyr_sigma, np.float64) ** 2   # (nm, 3)
    K = np.asarray(_skew(jnp.asarray(v)), np.float64)
    for k in range(nm):
        Sig[3 * k:3 * k + 3, 3 * k:3 * k + 3] += K[k] @ np.diag(s2[k]) @ K[k].T
    A = np.linalg.pinv(Jg.T @ Jg)
    return A @ Jg.T @ Sig @ Jg @ A
