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
 * Part of acs_jax (MIT). No dynamic memory, no global state.
 */
#ifndef ACS_MATH_H
#define ACS_MATH_H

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

/* e^x; 0 below -103.9, +inf above 88.72, NaN passes through. */
float acs_expf(float x);

/* atan2(y, x) in [-pi, pi]; atan2(0, 0) = 0 (the filter's safe_atan2). */
float acs_atan2f(float y, float x);

#endif /* ACS_MATH_H */
