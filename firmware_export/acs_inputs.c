/*
 * acs_inputs.c - saturation, low-pass, temperature + calibration (see acs_inputs.h).
 *
 * Part of acs_jax (MIT).
 */
#include "acs_inputs.h"

#include <math.h>

#include "acs_math.h"
#include "acs_params.h"

/* With a hardware FPU, inlining the saturation test into the update lets the compiler keep
 * the inputs in FP registers; on soft-float targets it would only cost flash. */
#if defined(__ARM_FP) || !defined(__arm__)
#define ACS_INLINE inline
#else
#define ACS_INLINE
#endif

/* jnp.clip(x, -max, max) for a finite x and a positive float32 bound given by its bits: on
 * the bits, so that it costs a few integer instructions on every target */
static float clip_sym(float x, uint32_t max_bits)
{
    uint32_t u = acs_bits_of(x);
    if ((u & 0x7fffffffu) > max_bits) {
        u = (u & 0x80000000u) | max_bits;
    }
    return acs_from_bits(u);
}

/* a 3-vector clipped to [-max, max] per axis (core._saturate): `in` itself when nothing
 * is clipped (always, for a real sensor), else `buf` holding the clipped copy; 0 (NULL)
 * when an element is NaN or +-Inf (the sample is missing). The fast test fails for
 * non-finite elements too, so finite inputs pay nothing for the NaN rule. */
static ACS_INLINE const float *sat3(const float *in, float max, float buf[3])
{
    const uint32_t mb = acs_bits_of(max);
#if defined(__ARM_FP) || !defined(__arm__)
    /* hardware float: one cheap test covers the unsaturated case exactly: if any
     * |x_i| > max then fl(sum x_i^2) >= fl(max^2), so "<" proves every |x_i| <= max
     * (and that none is NaN or Inf) */
    float n2 = (in[0] * in[0] + in[1] * in[1]) + in[2] * in[2];
    if (n2 < max * max) {
        return in;
    }
#else
    /* soft float: the same test on the bits (|x| <= max <=> (bits & 0x7fffffff) <= bits(max)) */
    if ((acs_bits_of(in[0]) & 0x7fffffffu) <= mb && (acs_bits_of(in[1]) & 0x7fffffffu) <= mb
        && (acs_bits_of(in[2]) & 0x7fffffffu) <= mb) {
        return in;
    }
#endif
    if (!acs_is_finite_bits(acs_bits_of(in[0])) || !acs_is_finite_bits(acs_bits_of(in[1]))
        || !acs_is_finite_bits(acs_bits_of(in[2]))) {
        return 0;
    }
    buf[0] = clip_sym(in[0], mb);
    buf[1] = clip_sym(in[1], mb);
    buf[2] = clip_sym(in[2], mb);
    return buf;
}

/* ------------------------------------------------------------------ calibration */

#if ACS_CALIB
static const float gyr_minv[9] = ACS_GYR_MINV;
static const float gyr_b[3] = ACS_GYR_B;
static const float acc_minv[9] = ACS_ACC_MINV;
static const float acc_b[3] = ACS_ACC_B;
static const float mag_minv[9] = ACS_MAG_MINV;
static const float mag_b[3] = ACS_MAG_B;
#if ACS_TEMP_K > 0
static const float gyr_tb[3 * ACS_TEMP_K] = ACS_GYR_TEMP_BIAS;
static const float gyr_ts[3 * ACS_TEMP_K] = ACS_GYR_TEMP_SCALE;
static const float acc_tb[3 * ACS_TEMP_K] = ACS_ACC_TEMP_BIAS;
static const float acc_ts[3 * ACS_TEMP_K] = ACS_ACC_TEMP_SCALE;
#define GYR_TB gyr_tb
#define GYR_TS gyr_ts
#define ACC_TB acc_tb
#define ACC_TS acc_ts
#else
#define GYR_TB 0
#define GYR_TS 0
#define ACC_TB 0
#define ACC_TS 0
#endif

#if ACS_TEMP_K > 0
/* sum_k coef[i][k] dT^(k+1), Horner from the highest power (calibration.model._poly) */
static float poly(const float *coef, int i, float dT)
{
    float acc = 0.0f;
    int k;
    for (k = ACS_TEMP_K - 1; k >= 0; --k) {
        acc = (acc + coef[i * ACS_TEMP_K + k]) * dT;
    }
    return acc;
}
#endif

/* true = Minv (x' - b), x' = (x - poly_b(dT)) / (1 + poly_s(dT)) (no temperature terms
 * when tb is NULL: the magnetometer) */
static void correct3(const float *minv, const float *b, const float *tb, const float *ts,
                     const float x[3], float temp, float out[3])
{
    float d[3];
    int i;
#if ACS_TEMP_K > 0
    float dT = temp - ACS_TEMP_REF;
#else
    (void)temp;
    (void)ts;
#endif
    for (i = 0; i < 3; ++i) {
        float xp = x[i];
#if ACS_TEMP_K > 0
        if (tb) {
            xp = (x[i] - poly(tb, i, dT)) / (1.0f + poly(ts, i, dT));
        }
#else
        (void)tb;
#endif
        d[i] = xp - b[i];
    }
    for (i = 0; i < 3; ++i) {
        out[i] = (minv[3 * i] * d[0] + minv[3 * i + 1] * d[1]) + minv[3 * i + 2] * d[2];
    }
}
#endif

/* ------------------------------------------------------------------ every sample */

/* core.coefficients (the gyro low-pass alpha) for the clipped dt; keyed by the raw dt's
 * bits, so a repeated dt costs one integer compare and no exp. */
static void update_cache(acs_state *s, uint32_t key, float dt_raw)
{
    float dt = dt_raw > 0.0f ? dt_raw : 0.0f; /* jnp.clip(dt, 0, DT_MAX) */
    dt = dt < ACS_DT_MAX ? dt : ACS_DT_MAX;
    s->c_key = key;
    s->c_dt = dt;
    s->c_a_gyr = 1.0f - acs_expf(ACS_LP_GYR_W * dt);
    s->cache_ok = 1;
}

static int over3(const float x[3], float thr)
{
    return fabsf(x[0]) >= thr || fabsf(x[1]) >= thr || fabsf(x[2]) >= thr;
}

/* the sample's clipped readings, 1 gyro + 2 accelerometer + 4 magnetometer (finite
 * inputs: the NaN rule has passed) */
static unsigned char clip_code(const acs_state *restrict s, const float g[3], const float a[3], const float *m)
{
    return (unsigned char)(over3(g, s->gyr_clip_thr) + 2 * over3(a, s->acc_clip_thr)
                           + (m ? 4 * over3(m, s->mag_clip_thr) : 0));
}

const float *acs_inputs_fast(acs_state *restrict s, const float gyr[3], const float acc[3], const float *mag,
                             float *temp, float dt, int first, float g[restrict 3], float abuf[3])
{
    float gb[3], mbuf[3];
    const float *gi, *ai, *mi = 0;
    const uint32_t key = acs_bits_of(dt);

    /* ---- the NaN rule and input saturation (core._saturate): finite inputs never
     * overflow float32. The cache only ever holds a finite dt, so a hit proves dt finite. */
    gi = sat3(gyr, ACS_GYR_MAX, gb);
    ai = sat3(acc, ACS_ACC_MAX, abuf);
    if (!gi || !ai || !acs_is_finite_bits(acs_bits_of(*temp))) {
        return 0;
    }
    /* mag is checked (and saturated) whenever given, used or not, as the JAX checks its
     * (zero-filled) mag */
    if (mag) {
        mi = sat3(mag, ACS_MAG_MAX, mbuf);
        if (!mi) {
            return 0;
        }
    }
    if (!s->cache_ok || key != s->c_key) {
        if (!acs_is_finite_bits(key)) {
            return 0;
        }
        update_cache(s, key, dt);
    }

    /* ---- gyro low-pass (the first sample initialises it) */
    if (first) {
        s->lp_gyr[0] = gi[0];
        s->lp_gyr[1] = gi[1];
        s->lp_gyr[2] = gi[2];
    } else {
        const float cg = s->c_a_gyr;
        float *y = s->lp_gyr;
        y[0] = y[0] + cg * (gi[0] - y[0]);
        y[1] = y[1] + cg * (gi[1] - y[1]);
        y[2] = y[2] + cg * (gi[2] - y[2]);
    }

    /* ---- temperature + gyro calibration */
#if ACS_CALIB
    *temp = *temp > ACS_TEMP_MIN ? *temp : ACS_TEMP_MIN;
    *temp = *temp < ACS_TEMP_MAX ? *temp : ACS_TEMP_MAX;
    correct3(gyr_minv, gyr_b, GYR_TB, GYR_TS, s->lp_gyr, *temp, g);
#else
    g[0] = s->lp_gyr[0];
    g[1] = s->lp_gyr[1];
    g[2] = s->lp_gyr[2];
#endif
    /* ---- the magnetometer's interval sum (propagate.py: S_m; whenever mag is given: while
     * aligning it is cleared with the other sums when the alignment ends) */
    if (mi) {
        s->mag_sum[0] = s->mag_sum[0] + mi[0];
        s->mag_sum[1] = s->mag_sum[1] + mi[1];
        s->mag_sum[2] = s->mag_sum[2] + mi[2];
    }
    /* ---- clipped readings (only with a sensor range: acs_settings.h; last, so that no
     * load above waits on its stores) */
    if (s->clip_on) {
        const unsigned char c = clip_code(s, gi, ai, mag);
        s->clipped = c;
        if (c & 1u) { /* a clipped gyro: its rate beyond the range is unknown (step.py) */
            float v = s->gyr_clip_k * s->c_dt;
            v = v * v;
            s->p_tilt = s->p_tilt + v;
            s->p_yaw = s->p_yaw + v;
        }
        /* the interval's flags (read by the next correction; while aligning they are
         * unused, and cleared when the alignment ends, as the JAX never sets them then) */
        s->gyr_clip = (unsigned char)(s->gyr_clip | (c & 1u));
        s->acc_clip = (unsigned char)(s->acc_clip | ((c >> 1) & 1u));
        s->mag_clip = (unsigned char)(s->mag_clip | ((c >> 2) & 1u));
    }

    return ai;
}

/* ------------------------------------------------------------------ correction samples */

void acs_inputs_slow(acs_state *restrict s, const float am[3], const float *mag, int use_mag, float temp, float dt_c,
                     int first, float a[restrict 3], float m[restrict 3])
{
    float mb[3];
    const float *mi;
    const uint32_t key = acs_bits_of(dt_c);
    int i;
    if (use_mag) {
        mi = sat3(mag, ACS_MAG_MAX, mb); /* finite: acs_inputs_fast checked it */
    } else {
        mb[0] = 0.0f;
        mb[1] = 0.0f;
        mb[2] = 0.0f;
        mi = mb;
    }
    if (!s->cache2_ok || key != s->c2_key) {
        s->c2_key = key;
        s->c_a_acc = 1.0f - acs_expf(ACS_LP_ACC_W * dt_c);
        s->c_a_mag = 1.0f - acs_expf(ACS_LP_MAG_W * dt_c);
        s->cache2_ok = 1;
    }
    if (first) {
        for (i = 0; i < 3; ++i) {
            s->lp_acc[i] = am[i];
            s->lp_mag[i] = mi[i];
        }
    } else {
        const float ca = s->c_a_acc, cm = s->c_a_mag;
        float *y = s->lp_acc;
        y[0] = y[0] + ca * (am[0] - y[0]);
        y[1] = y[1] + ca * (am[1] - y[1]);
        y[2] = y[2] + ca * (am[2] - y[2]);
        if (use_mag) {
            y = s->lp_mag;
            y[0] = y[0] + cm * (mi[0] - y[0]);
            y[1] = y[1] + cm * (mi[1] - y[1]);
            y[2] = y[2] + cm * (mi[2] - y[2]);
        }
    }
#if ACS_CALIB
    correct3(acc_minv, acc_b, ACC_TB, ACC_TS, s->lp_acc, temp, a);
    correct3(mag_minv, mag_b, 0, 0, s->lp_mag, temp, m);
#else
    (void)temp; /* identity calibration: the filter reads the low-pass states */
    for (i = 0; i < 3; ++i) {
        a[i] = s->lp_acc[i];
        m[i] = s->lp_mag[i];
    }
#endif
}
