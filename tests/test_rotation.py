"""Rotation maths against float64 references (SciPy) and group identities on random inputs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from acs_jax import rotation as R



@pytest.fixture(autouse=True, scope="module")
def _x64():
    jax.config.update("jax_enable_x64", True)
    yield
    jax.config.update("jax_enable_x64", False)


RNG = np.random.default_rng(0)


def rand_quats(n):
    q = RNG.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def scipy_rot(q):  # (w,x,y,z) -> scipy (x,y,z,w)
    return Rotation.from_quat(np.concatenate([q[:, 1:], q[:, :1]], axis=1))


def test_matrix_and_rotate_match_scipy():
    q = rand_quats(200)
    v = RNG.normal(size=(200, 3))
    ref = scipy_rot(q)
    np.testing.assert_allclose(np.asarray(R.quat_to_matrix(jnp.asarray(q))), ref.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(np.asarray(R.quat_rotate(jnp.asarray(q), jnp.asarray(v))), ref.apply(v), atol=1e-12)
    np.testing.assert_allclose(np.asarray(R.quat_rotate_inv(jnp.asarray(q), jnp.asarray(v))), ref.inv().apply(v), atol=1e-12)


def test_mul_is_composition():
    p, q = rand_quats(100), rand_quats(100)
    pq = np.asarray(R.quat_mul(jnp.asarray(p), jnp.asarray(q)))
    ref = (scipy_rot(p) * scipy_rot(q)).as_matrix()
    np.testing.assert_allclose(np.asarray(R.quat_to_matrix(jnp.asarray(pq))), ref, atol=1e-12)


def test_matrix_to_quat_roundtrip_all_branches():
    q = rand_quats(500)
    # include 180° rotations about each axis (trace = -1 branches)
    q = np.concatenate([q, [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0]]])
    m = R.quat_to_matrix(jnp.asarray(q))
    q2 = np.asarray(R.matrix_to_quat(m))
    sign = np.sign(np.sum(q * q2, axis=1, keepdims=True))
    np.testing.assert_allclose(q2 * sign, q, atol=1e-10)


def test_exp_log_inverse_and_scipy():
    r = RNG.normal(size=(200, 3)) * 1.2
    n = np.linalg.norm(r, axis=1, keepdims=True)
    r = np.where(n > 3.0, r / n * 3.0, r)  # log returns the shortest rotation: keep |r| < π
    q = np.asarray(R.quat_exp(jnp.asarray(r)))
    ref = Rotation.from_rotvec(r)
    np.testing.assert_allclose(np.asarray(R.quat_to_matrix(jnp.asarray(q))), ref.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(np.asarray(R.quat_log(jnp.asarray(q))), r, atol=1e-10)
    tiny = np.array([[1e-9, -2e-9, 3e-10]])
    np.testing.assert_allclose(np.asarray(R.quat_log(R.quat_exp(jnp.asarray(tiny)))), tiny, rtol=1e-6)


def test_rpy_sequence_matches_scipy_intrinsic_zyx():
    rpy = np.stack([RNG.uniform(-np.pi, np.pi, 300), RNG.uniform(-1.5, 1.5, 300), RNG.uniform(-np.pi, np.pi, 300)], 1)
    q = np.asarray(R.quat_from_rpy(rpy[:, 0], rpy[:, 1], rpy[:, 2]))
    ref = Rotation.from_euler("ZYX", rpy[:, ::-1])  # intrinsic yaw, pitch, roll
    np.testing.assert_allclose(np.asarray(R.quat_to_matrix(jnp.asarray(q))), ref.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(np.asarray(R.quat_to_rpy(jnp.asarray(q))), rpy, atol=1e-9)


def test_group_identities():
    q = jnp.asarray(rand_quats(100))
    p = jnp.asarray(rand_quats(100))
    s = jnp.asarray(rand_quats(100))
    ident = R.quat_identity((100,), jnp.float64)
    qinv = R.quat_conj(q)
    np.testing.assert_allclose(np.abs(np.asarray(R.quat_mul(q, qinv))), np.asarray(ident), atol=1e-12)
    np.testing.assert_allclose(np.asarray(R.quat_mul(R.quat_mul(p, q), s)), np.asarray(R.quat_mul(p, R.quat_mul(q, s))), atol=1e-12)
    v = jnp.asarray(RNG.normal(size=(100, 3)))
    np.testing.assert_allclose(np.asarray(R.quat_rotate(R.quat_mul(p, q), v)), np.asarray(R.quat_rotate(p, R.quat_rotate(q, v))), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(R.quat_rotate(q, v)), axis=1), np.linalg.norm(np.asarray(v), axis=1), rtol=1e-12)


def test_enu_ned_conversion():
    # a body facing north (body x = north), level: in ENU yaw = +90°, in NED yaw = 0 and roll = 180°? No:
    # body axes x-north, y-west, z-up is the ENU yaw=90° attitude; in NED its z axis points up, i.e. roll 180°.
    q_enu = R.quat_from_rpy(0.0, 0.0, np.pi / 2)
    q_ned = R.enu_to_ned(jnp.asarray(q_enu))
    m = np.asarray(R.quat_to_matrix(q_ned))
    # body x expressed in NED must be north (1,0,0); body z (up) must be (0,0,-1)
    np.testing.assert_allclose(m[:, 0], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(m[:, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(np.asarray(R.ned_to_enu(q_ned)) * np.sign(np.asarray(R.ned_to_enu(q_ned))[0]), np.asarray(q_enu), atol=1e-12)
    # any vector: v_ned = (v_e[1], v_e[0], -v_e[2])
    q = jnp.asarray(rand_quats(20))
    v = jnp.asarray(RNG.normal(size=(20, 3)))
    ve = np.asarray(R.quat_rotate(q, v))
    vn = np.asarray(R.quat_rotate(R.enu_to_ned(q), v))
    np.testing.assert_allclose(vn, np.stack([ve[:, 1], ve[:, 0], -ve[:, 2]], 1), atol=1e-12)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_gradients_finite_at_identity_and_gimbal_lock(dtype):
    def f_rpy(r):
        return jnp.sum(R.quat_to_rpy(R.quat_exp(r)) ** 2)

    for r in (jnp.zeros(3, dtype), jnp.asarray([0.0, np.pi / 2, 0.0], dtype), jnp.asarray([0.0, -np.pi / 2, 0.0], dtype)):
        g = jax.grad(f_rpy)(r)
        assert np.all(np.isfinite(np.asarray(g))), (r, g)
    for fn in (lambda r: jnp.sum(R.quat_log(R.quat_exp(r))), lambda r: R.quat_angle(R.quat_exp(r)),
               lambda r: jnp.sum(R.quat_normalize(R.quat_exp(r)))):
        g = jax.grad(fn)(jnp.zeros(3, dtype))
        assert np.all(np.isfinite(np.asarray(g)))


def test_exp_gradient_matches_finite_difference():
    r0 = np.array([0.3, -0.2, 0.5])
    f = lambda r: jnp.sum(R.quat_exp(r) * jnp.asarray([0.1, 0.7, -0.4, 0.2]))
    g = np.asarray(jax.grad(f)(jnp.asarray(r0)))
    eps = 1e-6
    fd = [(f(jnp.asarray(r0 + eps * e)) - f(jnp.asarray(r0 - eps * e))) / (2 * eps) for e in np.eye(3)]
    np.testing.assert_allclose(g, np.asarray(fd), rtol=1e-6)


def test_vmap_and_jit():
    q = jnp.asarray(rand_quats(10))
    v = jnp.asarray(RNG.normal(size=(10, 3)))
    a = jax.jit(jax.vmap(R.quat_rotate))(q, v)
    np.testing.assert_allclose(np.asarray(a), np.asarray(R.quat_rotate(q, v)), atol=1e-12)


def test_numpy_frame_constant_matches_and_imports_no_jax():
    """io.quat_np keeps its own copy of the ENU→NED rotation (the C path imports no JAX)."""
    import subprocess
    import sys

    from acs_jax import rotation
    from acs_jax.io import quat_np

    np.testing.assert_array_equal(np.asarray(quat_np.Q_ENU_TO_NED), np.asarray(rotation.Q_ENU_TO_NED))
    q = np.array([[0.9, 0.1, -0.3, 0.2]]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])
    np.testing.assert_allclose(quat_np.ned_to_enu(quat_np.enu_to_ned(q)), q, atol=1e-15)
    r = subprocess.run([sys.executable, "-c", "import sys, acs_jax.io.quat_np, acs_jax.api; print('jax' in sys.modules)"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "False", r.stdout + r.stderr
