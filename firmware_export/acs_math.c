/*
 * acs_math.c - float32 exp, atan2 from + - * / only (see acs_math.h).
 *
 * Method (standard, e.g. Muller, "Elementary Functions", 2016):
 *  exp:     x = k ln2 + r, |r| <= ln2/2 (Cody-Waite two-part ln2, exact k*hi),
 *           e^r by a degree-7 minimax polynomial (Moshier's Cephes coefficients),
 *           2^k assembled from the exponent bits.
 *  atan2:   reduce to t = min/max in [0, 1], then t > tan(pi/8) -> (t-1)/(t+1) + pi/4,
 *           odd minimax polynomial (Cephes), quadrant fix-up.
 *
 * Part of acs_jax (MIT).
 */
#include "acs_math.h"

#include <stdint.h>

/* NaN test on the bits: a float comparison would be a library call without an FPU */
static int is_nan(float x)
{
    return (acs_bits_of(x) & 0x7fffffffu) > 0x7f800000u;
}

/* 2^k for -126 <= k <= 127 (a normal float). */
static float pow2i(int k)
{
    return acs_from_bits((uint32_t)(k + 127) << 23);
}

static int round_to_int(float x)
{
    return (int)(x >= 0.0f ? x + 0.5f : x - 0.5f);
}

float acs_expf(float x)
{
    const float log2e = 0x1.715476p+0f;
    const float ln2_hi = 0x1.62ep-1f;       /* 12 significant bits: k*ln2_hi is exact */
    const float ln2_lo = 0x1.0bfbe8p-15f;   /* ln2 - ln2_hi */
    float r, z, p;
    int k;

    if (is_nan(x)) {
        return x;
    }
    if (x > 88.72283f) {
        return acs_from_bits(0x7f800000u);
    }
    if (x < -103.97208f) {
        return 0.0f;
    }
    k = round_to_int(x * log2e);
    r = (x - (float)k * ln2_hi) - (float)k * ln2_lo;
    z = r * r;
    p = (((((1.9875691500e-4f * r + 1.3981999507e-3f) * r + 8.3334519073e-3f) * r
           + 4.1665795894e-2f) * r + 1.6666665459e-1f) * r + 5.0000001201e-1f) * z + r + 1.0f;
    if (k > 127) {
        return p * pow2i(127) * pow2i(k - 127);
    }
    if (k < -126) {
        return p * pow2i(-126) * pow2i(k + 126);
    }
    return p * pow2i(k);
}

float acs_atan2f(float y, float x)
{
    const float pi = 0x1.921fb6p+1f;
    const float pio2 = 0x1.921fb6p+0f;
    const float pio4 = 0x1.921fb6p-1f;
    float ax = x < 0.0f ? -x : x;
    float ay = y < 0.0f ? -y : y;
    float t, z, a, base = 0.0f;
    int swap;

    if (is_nan(x) || is_nan(y)) {
        return x + y;
    }
    if (ax == 0.0f && ay == 0.0f) {
        return 0.0f;
    }
    swap = ay > ax;
    t = swap ? ax / ay : ay / ax; /* in [0, 1] */
    if (t > 0.41421356f) {        /* tan(pi/8) */
        base = pio4;
        t = (t - 1.0f) / (t + 1.0f);
    }
    z = t * t;
    a = base + ((((8.05374449538e-2f * z - 1.38776856032e-1f) * z + 1.99777106478e-1f) * z
                 - 3.33329491539e-1f) * z * t + t);
    if (swap) {
        a = pio2 - a;
    }
    if (x < 0.0f) {
        a = pi - a;
    }
    return y < 0.0f ? -a : a;
}
