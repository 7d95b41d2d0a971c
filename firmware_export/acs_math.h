/*
 * acs_math.h - float32 elementary functions for the exported filter.
 *
 * The filter needs exp (its low-pass coefficients, when dt changes) and atan2 (the
 * roll/pitch/yaw getter). They are implemented here, in plain C99
 * float arithmetic, so that every target (host gcc/glibc, newlib on ARM7 / Cortex-M,
 * soft float or FPU) computes bit-identical results: only + - * / and sqrtf (IEEE 754
 * correctly rounded everywhere) are used. Accuracy: within 2 ulp of the exact value
 * over the ranges the filter uses.
 *
 * Below them: the small vector and quaternion helpers every part of the filter shares.
 *
 * Part of acs_jax (MIT). No dynamic memory, no global state.
 */
#ifndef ACS_MATH_H
#define ACS_MATH_H

#include <math.h>
#include <stdint.h>

/* float <-> bits through a union (C99 TC3 6.5.2.3): integer work, no soft-float call */
typedef union {
    float f;
    uint32_t u;
} acs_fbits;

static inline uint32_t acs_bits_of(float x)
{
    acs_fbits b;
    b.f = x;
    return b.u;
}

static inline float acs_from_bits(uint32_t u)
{
    acs_fbits b;
    b.u = u;
    return b.f;
}

/* 1 when x is neither NaN nor +-Inf (exponent field not all ones): integer work only */
static inline int acs_is_finite_bits(uint32_t u)
{
    return (u & 0x7f800000u) != 0x7f800000u;
}

/* e^x; 0 below -103.9, +inf above 88.72, NaN passes through. */
float acs_expf(float x);

/* atan2(y, x) in [-pi, pi]; atan2(0, 0) = 0 (the filter's safe_atan2). */
float acs_atan2f(float y, float x);

/* ---- vector and quaternion helpers shared by the filter's parts (acs_jax.rotation,
 * acs_jax.filter.core). static inline, so that each part inlines them and keeps its values
 * in registers; each keeps the JAX operand order (sums left to right). */

/* a . b */
static inline float acs_dot3(const float a[3], const float b[3])
{
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2];
}

/* out = a x b (out may alias a or b) */
static inline void acs_cross3(const float a[3], const float b[3], float out[3])
{
    float c0 = a[1] * b[2] - a[2] * b[1];
    float c1 = a[2] * b[0] - a[0] * b[2];
    float c2 = a[0] * b[1] - a[1] * b[0];
    out[0] = c0;
    out[1] = c1;
    out[2] = c2;
}

/* sqrt(|v|^2 + 1e-12): the filter's guarded norm (core._norm3) */
static inline float acs_norm3_eps(const float v[3])
{
    return sqrtf(acs_dot3(v, v) + 1e-12f);
}

/* s(z) = 1/2 + (z/2) / (1 + |z|): core.smooth_step, every gate */
static inline float acs_smooth_step(float z)
{
    return 0.5f + (0.5f * z) / (1.0f + fabsf(z));
}

/* e(z; z0) = max(s(z) - s(z0), 0) / (1 - s(z0)): core.excess_step, the magnetic gates
 * (0 for a field at its reference) */
static inline float acs_excess_step(float z, float z0)
{
    const float f = acs_smooth_step(z0);
    const float e = acs_smooth_step(z) - f;
    return (e > 0.0f ? e : 0.0f) * (1.0f / (1.0f - f)); /* a literal when z0 is constant */
}

/* a magnetic gate of a deviation r >= 0, threshold r0, sharpness k: e(k (r - r0); -k r0),
 * 0 at r = 0 (core.deviation_gate) */
static inline float acs_deviation_gate(float r, float k, float r0)
{
    return acs_excess_step(k * (r - r0), -(k * r0));
}

/* h(z) = u^2 (3 - 2u), u = clip((z + 1)/2, 0, 1): core.hermite_step, the rest detector */
static inline float acs_hermite_step(float z)
{
    float u = 0.5f * (z + 1.0f);
    u = u < 0.0f ? 0.0f : (u > 1.0f ? 1.0f : u);
    return (u * u) * (3.0f - 2.0f * u);
}

/* q / |q|; the zero quaternion maps to the identity (rotation.quat_normalize) */
static inline void acs_quat_normalize(float q[4])
{
    float n2 = ((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3];
    float n;
    if (!(n2 > 1e-30f)) {
        q[0] = 1.0f;
        q[1] = 0.0f;
        q[2] = 0.0f;
        q[3] = 0.0f;
        return;
    }
    n = 1.0f / sqrtf(n2); /* XLA: q / broadcast(n) -> q * broadcast(1 / n) */
    q[0] = q[0] * n;
    q[1] = q[1] * n;
    q[2] = q[2] * n;
    q[3] = q[3] * n;
}

/* rotation.quat_exp_small, the coefficients of a2 = |r|^2:
 * w = (1 - a2/8) + a2^2/384, s = (1/2 - a2/48) + a2^2/3840, q = (w, s r) */
static inline void acs_exp_small_ws(float a2, float *w, float *s)
{
    const float c8 = 0x1p-3f;          /* f32(1/8) */
    const float c384 = 0x1.555556p-9f; /* f32(1/384) */
    const float c48 = 0x1.555556p-6f;  /* f32(1/48) */
    const float c3840 = 0x1.111112p-12f; /* f32(1/3840) */
    float a4 = a2 * a2;
    *w = (1.0f - a2 * c8) + a4 * c384;
    *s = (0.5f - a2 * c48) + a4 * c3840;
}

/* R(q) v = (v + w t) + u x t, t = 2 u x v, u = (x, y, z) (rotation.quat_rotate) */
static inline void acs_quat_rotate(const float q[4], const float v[3], float out[3])
{
    float t0 = 2.0f * (q[2] * v[2] - q[3] * v[1]);
    float t1 = 2.0f * (q[3] * v[0] - q[1] * v[2]);
    float t2 = 2.0f * (q[1] * v[1] - q[2] * v[0]);
    out[0] = (v[0] + q[0] * t0) + (q[2] * t2 - q[3] * t1);
    out[1] = (v[1] + q[0] * t1) + (q[3] * t0 - q[1] * t2);
    out[2] = (v[2] + q[0] * t2) + (q[1] * t1 - q[2] * t0);
}

#endif /* ACS_MATH_H */
