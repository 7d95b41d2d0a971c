"""Accelerometer calibration, eq. (1) ``f = M_a a + b_a``: six-position test and multi-pose gravity-norm fit.

* **Six-position** (ACS_SPEC §3): each axis up and down, true specific force ``±g e_j``
  (a reading of +g means the axis points *up*), full 3×3 ``M_a``. Two solutions:

  - ``method="axes"`` (default; the classical closed form, as Ferraris et al. 1995):
    ``M_a e_j = (f_{j+} − f_{j−}) / 2g`` and ``b_{a,j} = (f_{j+,j} + f_{j−,j}) / 2``. The bias takes
    only the on-axis component of each face pair, so a face placed slightly off vertical
    moves the gravity norm only to second order; standard deviations are propagated from
    the standard errors of the face means.
  - ``method="lsq"``: ``[M_a | b_a]`` by linear least squares of all 18 components
    (:mod:`acs_jax.calibration.linear`); placement errors of the faces go into the residual
    (standard deviations from it), which makes the gravity norms of the faces worse.
* **Multi-pose** (Tedaldi et al., ICRA 2014): ``P ≥ 9`` arbitrary static poses with means
  ``f_i``; minimise ``Σ_i (‖M_a⁻¹ (f_i − b_a)‖ − g)²``. The norm cannot see a rotation of the
  body frame, so ``M_a`` is parameterised **upper-triangular** (6 + 3 bias = 9 parameters):
  the body z axis is the sensor's z axis and the body y axis lies in the sensor's y–z plane.
  Solved by an optimistix least-squares solver (default Levenberg–Marquardt) in units
  normalised by an axis-aligned ellipsoid initial fit, then mapped back. ``extra["param_cov"]``
  is the full 9×9 covariance of ``(acc_b, upper acc_M row-major)`` (the multi-pose gyro fit
  propagates it).
"""

from __future__ import annotations

import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np

from acs_jax.calibration.errors import CalibrationError
from acs_jax.calibration.linear import fit_affine
from acs_jax.calibration.lsq import bucket, conditioning_warning, covariance, solve
from acs_jax.calibration.model import Calibration, correct_acc
from acs_jax.calibration.result import FitResult, with_fields, zeros_like_calibration
from acs_jax.calibration.static import require_coverage

__all__ = ["six_position", "multipose_acc", "axis_of", "gravity_norms", "axis_aligned_ellipsoid", "G_DEFAULT"]

G_DEFAULT = 9.81


def axis_of(name: str | None, mean) -> tuple[int, float]:
    """(axis, sign) of a six-position face: from a name ``x_p``/``x_a``/``+x``/``-x`` … or the dominant component."""
    if name:
        n = name.lower().strip()
        for j, a in enumerate("xyz"):
            if n in (f"{a}_p", f"+{a}", f"{a}_up", f"{a}+", f"{a}p"):
                return j, 1.0
            if n in (f"{a}_a", f"-{a}", f"{a}_down", f"{a}-", f"{a}a", f"{a}_n"):
                return j, -1.0
    m = np.asarray(mean, np.float64)
    j = int(np.argmax(np.abs(m)))
    return j, float(np.sign(m[j]))


def gravity_norms(calib, acc_means, temp=None):
    """``‖a_i‖`` of the corrected pose means (m/s²)."""
    t = calib.temp_ref if temp is None else temp
    return jnp.linalg.norm(correct_acc(calib, jnp.asarray(acc_means, calib.acc_M.dtype), t), axis=-1)


def six_position(acc_means, names=None, g: float = G_DEFAULT, base: Calibration | None = None, dtype=jnp.float64,
                 source: str = "session", method: str = "axes", sem=None) -> FitResult:
    """Six-position fit from the static means of the six faces (``acc_means`` (6, 3), optional face names).

    ``sem`` (6, 3): standard errors of the face means (``σ/√n``), needed for the standard
    deviations of ``method="axes"``.
    """
    dtype = jax.dtypes.canonicalize_dtype(dtype)  # float64 only under jax_enable_x64 (else float32, no warning)
    means = np.asarray(acc_means, np.float64).reshape(-1, 3)
    names = list(names) if names is not None else [None] * len(means)
    faces = {}
    for nm, m in zip(names, means):
        key = axis_of(nm, m)
        if key in faces:
            raise CalibrationError(f"{source}: two faces read {'+-'[key[1] < 0]}{'xyz'[key[0]]} up; the six-position "
                                   "test needs each axis once up and once down")
        faces[key] = m
    sems = {}
    if sem is not None:
        for nm, m, e in zip(names, means, np.asarray(sem, np.float64).reshape(-1, 3)):
            sems[axis_of(nm, m)] = e
    missing = [f"{'+-'[s < 0]}{'xyz'[j]}" for j in range(3) for s in (1.0, -1.0) if (j, s) not in faces]
    if missing:
        raise CalibrationError(f"{source}: six-position test lacks the face(s) {', '.join(missing)} up: record each axis "
                               "pointing up and pointing down, held still for a few seconds each")
    keys = sorted(faces)
    x = np.array([s * g * np.eye(3)[j] for j, s in keys])
    y = np.array([faces[k] for k in keys])
    if method == "lsq":
        M, b, sM, sb, r, cond = fit_affine(jnp.asarray(x, dtype), jnp.asarray(y, dtype))
    elif method == "axes":
        fp = np.array([faces[(j, 1.0)] for j in range(3)])
        fn = np.array([faces[(j, -1.0)] for j in range(3)])
        Mn = (fp - fn).T / (2 * g)
        bn = 0.5 * np.diag(fp + fn)
        ep = np.array([sems.get((j, 1.0), np.full(3, np.nan)) for j in range(3)])
        en = np.array([sems.get((j, -1.0), np.full(3, np.nan)) for j in range(3)])
        M, b = jnp.asarray(Mn, dtype), jnp.asarray(bn, dtype)
        sM = jnp.asarray(np.sqrt(ep**2 + en**2).T / (2 * g), dtype)
        sb = jnp.asarray(0.5 * np.sqrt(np.diag(ep**2 + en**2)), dtype)
        r = jnp.asarray(y, dtype) - (jnp.asarray(x, dtype) @ M.T + b)   # off-axis placement residuals
        cond = jnp.asarray(np.linalg.cond(Mn / np.linalg.norm(Mn, axis=0)), dtype)
    else:
        raise ValueError(f"six_position: unknown method {method!r} (use 'axes' or 'lsq')")
    base = Calibration.identity(dtype) if base is None else base.astype(dtype)
    calib = with_fields(base, acc_M=M, acc_b=b)
    std = with_fields(zeros_like_calibration(base), acc_M=sM, acc_b=sb)
    norms = gravity_norms(calib, y)
    res = jnp.ravel(r)
    return FitResult(calib, std, res, jnp.sqrt(jnp.mean(res**2)), cond,
                     {"gravity_norm": norms, "gravity_norm_rms": jnp.sqrt(jnp.mean((norms - g) ** 2))},
                     f"six_position_{method}", conditioning_warning(float(cond), "six-position accelerometer fit"))


def axis_aligned_ellipsoid(pts):
    """Centre and per-axis radii of ``Σ_j a_j (x_j − c_j)² = 1`` fitted linearly to points (NumPy, initial guess)."""
    p = np.asarray(pts, np.float64)
    A = np.concatenate([p**2, p], axis=1)
    sol, *_ = np.linalg.lstsq(A, np.ones(len(p)), rcond=None)
    a, l = sol[:3], sol[3:]
    if np.any(a <= 0):
        c = p.mean(0)
        r = np.full(3, np.linalg.norm(p - c, axis=1).mean())
        return c, r
    c = -l / (2 * a)
    G = 1 + np.sum(a * c**2)
    return c, np.sqrt(G / a)


_IU = np.triu_indices(3)
_EU = np.zeros((6, 3, 3))
_EU[np.arange(6), _IU[0], _IU[1]] = 1.0


def _upper(v):
    """Upper-triangular 3×3 from its 6 entries (row-major), by a constant 0/1 tensor (no integer indexing)."""
    return jnp.tensordot(v, jnp.asarray(_EU, v.dtype), axes=1)


def _norm_residual(theta, args):
    f, w, g = args
    M = _upper(theta["m"])
    a = jnp.linalg.solve(M, (f - theta["b"]).T).T
    return w * (jnp.linalg.norm(a, axis=-1) - g)


def _pad_poses(fn, dtype):
    """Pad the normalised pose means to a bucket size with zero weights (shared compilation)."""
    P = fn.shape[0]
    n = bucket(P, 64)
    f = np.concatenate([fn, np.repeat(fn[:1], n - P, axis=0)])
    w = np.concatenate([np.ones(P), np.zeros(n - P)])
    return jnp.asarray(f, dtype), jnp.asarray(w, dtype)


def _propagated(theta, fn, sem_n, J, r, P, p: int = 9):
    """Covariance (normalised units) propagated from the pose-mean noise, PDG-scaled by the residuals."""
    M = np.asarray(_upper(theta["m"]), np.float64)
    a = np.linalg.solve(M, (np.asarray(fn, np.float64) - np.asarray(theta["b"], np.float64)).T).T
    u = a / np.linalg.norm(a, axis=1, keepdims=True)
    gk = u @ np.linalg.inv(M)                                   # ∂‖a_k‖/∂f_k
    var_r = np.sum(gk**2 * sem_n**2, axis=1)                   # (P,)
    J = np.asarray(J, np.float64)
    A = np.linalg.pinv(J.T @ J)
    cov = A @ (J.T * var_r) @ J @ A
    chi2 = float(np.sum(np.asarray(r, np.float64) ** 2 / np.maximum(var_r, 1e-300)))
    return cov * max(1.0, chi2 / (P - p)) if P > p else cov


def multipose_acc(acc_means, g: float = G_DEFAULT, base: Calibration | None = None, dtype=jnp.float64, solver=None,
                  source: str = "session", check: bool = True, sem=None) -> FitResult:
    """Gravity-norm fit over ``P ≥ 9`` static pose means (reading units); see module docstring.

    ``sem`` (P, 3): standard errors of the pose means. Without it the standard deviations
    are residual-based (``σ̂² (JᵀJ)⁻¹``, nothing at all for exactly 9 poses); with it the
    covariance is propagated from the pose-mean noise, ``A⁻¹ Jᵀ diag(Var r) J A⁻¹``, and
    scaled by ``max(1, χ²/(P − 9))`` when the residuals are larger than that noise explains
    (model errors), as the PDG scale factor does.
    """
    dtype = jax.dtypes.canonicalize_dtype(dtype)  # float64 only under jax_enable_x64 (else float32, no warning)
    means = np.asarray(acc_means, np.float64).reshape(-1, 3)
    cov_rep = require_coverage(means, source) if check else {}
    c0, r0 = axis_aligned_ellipsoid(means) if len(means) >= 6 else (np.zeros(3), np.full(3, g))
    s0 = r0 / g                                                   # reading units per m/s², per axis
    fpad, wpad = _pad_poses((means - c0) / s0, dtype)              # normalised: ≈ gravity vectors in m/s²
    theta0 = {"m": jnp.asarray(np.eye(3)[_IU], dtype), "b": jnp.zeros(3, dtype)}
    args = (fpad, wpad, jnp.asarray(g, dtype))
    theta, std, s2, cond = solve(_norm_residual, theta0, args, solver, n_eff=len(means))
    S = jnp.asarray(s0, dtype)
    M = S[:, None] * _upper(theta["m"])                            # diag(s0) · upper = upper
    b = S * theta["b"] + jnp.asarray(c0, dtype)
    sM = S[:, None] * _upper(std["m"])
    sb = S * std["b"]
    base = Calibration.identity(dtype) if base is None else base.astype(dtype)
    calib = with_fields(base, acc_M=M, acc_b=b)
    stdc = with_fields(zeros_like_calibration(base), acc_M=sM, acc_b=sb)
    res = _norm_residual(theta, args)[: len(means)]
    rms = jnp.sqrt(jnp.mean(res**2))
    # full covariance in physical units, parameters (acc_b, upper acc_M row-major): M_ij = s0_i m_ij, b = s0 b_n + c0
    cov_n, _, _, J = covariance(_norm_residual, theta, args, jnp.asarray(len(means), dtype))
    if sem is not None and np.all(np.isfinite(sem)):
        cov_n = _propagated(theta, fpad[: len(means)], np.asarray(sem, np.float64) / s0, J[: len(means)],
                            np.asarray(_norm_residual(theta, args)[: len(means)]), len(means))
        sd = np.sqrt(np.maximum(np.diag(cov_n), 0.0))
        _, unravel = jax.flatten_util.ravel_pytree(theta)
        std = unravel(jnp.asarray(sd, dtype))
        sM = S[:, None] * _upper(std["m"])
        sb = S * std["b"]
        stdc = with_fields(zeros_like_calibration(base), acc_M=sM, acc_b=sb)
        cov_n = jnp.asarray(cov_n, dtype)
    D = jnp.concatenate([S, S[_IU[0]]])
    extra = {"gravity_norm": gravity_norms(calib, means), "gravity_norm_rms": rms,
             "param_cov": D[:, None] * cov_n * D[None, :]}
    if cov_rep:
        extra["min_eigenvalue"] = jnp.asarray(cov_rep["min_eigenvalue"])
        extra["max_gap_deg"] = jnp.asarray(cov_rep["max_gap_deg"])
    return FitResult(calib, stdc, res, rms, cond, extra, "multipose_acc",
                     conditioning_warning(float(cond), "multi-pose accelerometer fit"))
