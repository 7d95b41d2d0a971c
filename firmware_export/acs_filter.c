/*
 * acs_filter.c - one step of acs_jax/filter/core.py in C99 float32 (see acs_filter.h).
 *
 * Every expression keeps the JAX step's operand order, so that compiled without
 * floating-point contraction (-ffp-contract=off) it rounds the same way XLA does. Two
 * rewrites XLA makes are mirrored: a division by a literal constant, and a vector divided
 * by a scalar, become a multiplication by the float32 reciprocal. Terms that are exactly
 * zero in the JAX step are left out (x + 0 = x). XLA on an FMA-capable CPU also contracts
 * a*b + c into fused multiply-adds, which the C (built with -ffp-contract=off) does not:
 * the remaining differences are those roundings and the last bits of exp (the low-pass
 * coefficients, computed only when dt or the correction interval changes) and atan2
 * (roll/pitch/yaw getter only).
 *
 * Multi-rate (ACS_CORRECT_EVERY = N, core.step): an update between corrections does the
 * gyro path (saturation, low-pass, calibration, propagation, renormalisation) and adds the
 * accelerometer to the interval sums; every N-th also runs the accelerometer and
 * magnetometer paths and the Kalman corrections. Average cost per update = propagation
 * + correction / N.
 * The step itself has no trigonometry: TRIAD alignment, 4th-order small-angle quaternion
 * exponentials, rational smooth steps for the gates. The only libm function used is sqrtf
 * (correctly rounded on every IEEE 754 target); exp and atan2 come from acs_math.c so that
 * all targets agree bit for bit.
 *
 * Part of acs_jax (MIT).
 */
#include "acs_filter.h"

#include <math.h>

#include "acs_math.h"
#include "acs_params.h"

/* ------------------------------------------------------------------ float helpers */

/* With a hardware FPU, inlining the small helpers into the update lets the compiler keep
 * everything in FP registers (M4F: 762 -> 640 instructions per update); on soft-float
 * targets the arithmetic is library calls anyway and inlining only costs flash. */
#if defined(__ARM_FP) || !defined(__arm__)
#define ACS_INLINE inline
#else
#define ACS_INLINE
#endif

/* jnp.clip(x, -max, max) for a positive float32 bound given by its bits: on the bits, so
 * that it costs a few integer instructions on every target (NaN maps to +-max). */
static float clip_sym(float x, uint32_t max_bits)
{
    uint32_t u = acs_bits_of(x);
    if ((u & 0x7fffffffu) > max_bits) {
        u = (u & 0x80000000u) | max_bits;
    }
    return acs_from_bits(u);
}

/* a 3-vector clipped to [-max, max] per axis (core._saturate): `in` itself when nothing
 * is clipped (always, for a real sensor), else `buf` holding the clipped copy */
static ACS_INLINE const float *sat3(const float *in, float max, float buf[3])
{
#if defined(__ARM_FP) || !defined(__arm__)
    /* hardware float: one cheap test covers the unsaturated case exactly: if any
     * |x_i| > max then fl(sum x_i^2) >= fl(max^2), so "<" proves every |x_i| <= max */
    float n2 = (in[0] * in[0] + in[1] * in[1]) + in[2] * in[2];
    if (n2 < max * max) {
        return in;
    }
#else
    /* soft float: the same test on the bits (|x| <= max <=> (bits & 0x7fffffff) <= bits(max)) */
    const uint32_t mb = acs_bits_of(max);
    if ((acs_bits_of(in[0]) & 0x7fffffffu) <= mb && (acs_bits_of(in[1]) & 0x7fffffffu) <= mb
        && (acs_bits_of(in[2]) & 0x7fffffffu) <= mb) {
        return in;
    }
#endif
    buf[0] = clip_sym(in[0], acs_bits_of(max));
    buf[1] = clip_sym(in[1], acs_bits_of(max));
    buf[2] = clip_sym(in[2], acs_bits_of(max));
    return buf;
}

/* ------------------------------------------------------------------ vector helpers */

static float dot3(const float a[3], const float b[3])
{
    return (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2];
}

static void cross3(const float a[3], const float b[3], float out[3])
{
    float c0 = a[1] * b[2] - a[2] * b[1];
    float c1 = a[2] * b[0] - a[0] * b[2];
    float c2 = a[0] * b[1] - a[1] * b[0];
    out[0] = c0;
    out[1] = c1;
    out[2] = c2;
}

/* sqrt(|v|^2 + 1e-12): the filter's guarded norm */
static float norm3_eps(const float v[3])
{
    return sqrtf(dot3(v, v) + 1e-12f);
}

/* s(z) = 1/2 + (z/2) / (1 + |z|): core.smooth_step, every gate */
static float smooth_step(float z)
{
    return 0.5f + (0.5f * z) / (1.0f + fabsf(z));
}

/* h(z) = u^2 (3 - 2u), u = clip((z + 1)/2, 0, 1): core.hermite_step, the rest detector */
static float hermite_step(float z)
{
    float u = 0.5f * (z + 1.0f);
    u = u < 0.0f ? 0.0f : (u > 1.0f ? 1.0f : u);
    return (u * u) * (3.0f - 2.0f * u);
}

/* the gyro factor of the rest weight, h(k (1 - |w - b| / threshold)) (core.step's rest_gyr) */
static float rest_gyr_factor(float ox, float oy, float oz)
{
    return hermite_step(ACS_REST_SHARPNESS * (1.0f - sqrtf(((ox * ox + oy * oy) + oz * oz) + 1e-12f)
                                                     / ACS_REST_GYR_THRESHOLD));
}

/* q / |q|; the zero quaternion maps to the identity (rotation.quat_normalize) */
static ACS_INLINE void quat_normalize(float q[4])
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
#define C8 0x1p-3f          /* f32(1/8) */
#define C384 0x1.555556p-9f /* f32(1/384) */
#define C48 0x1.555556p-6f  /* f32(1/48) */
#define C3840 0x1.111112p-12f /* f32(1/3840) */

static void exp_small_ws(float a2, float *w, float *s)
{
    float a4 = a2 * a2;
    *w = (1.0f - a2 * C8) + a4 * C384;
    *s = (0.5f - a2 * C48) + a4 * C3840;
}

/* R(q) v = (v + w t) + u x t, t = 2 u x v, u = (x, y, z) (rotation.quat_rotate) */
static ACS_INLINE void quat_rotate(const float q[4], const float v[3], float out[3])
{
    float t0 = 2.0f * (q[2] * v[2] - q[3] * v[1]);
    float t1 = 2.0f * (q[3] * v[0] - q[1] * v[2]);
    float t2 = 2.0f * (q[1] * v[1] - q[2] * v[0]);
    out[0] = (v[0] + q[0] * t0) + (q[2] * t2 - q[3] * t1);
    out[1] = (v[1] + q[0] * t1) + (q[3] * t0 - q[1] * t2);
    out[2] = (v[2] + q[0] * t2) + (q[1] * t1 - q[2] * t0);
}

/* atan2 that is 0 at (0, 0) (rotation.safe_atan2) */
static float safe_atan2(float y, float x)
{
    return acs_atan2f(y, x);
}

/* |(a, b)| with 0 below 1e-30 (rotation.safe_norm) */
static float safe_norm2(float a, float b)
{
    float n2 = a * a + b * b;
    return n2 > 1e-30f ? sqrtf(n2) : 0.0f;
}

/* ------------------------------------------------------------------ coarse alignment */

/* alignment._unit: v / sqrt(max(|v|^2, 1e-20)) (XLA: v * (1 / sqrt)) */
static void unit3(const float v[3], float out[3])
{
    float n2 = dot3(v, v);
    float n = 1.0f / sqrtf(n2 > 1e-20f ? n2 : 1e-20f);
    out[0] = v[0] * n;
    out[1] = v[1] * n;
    out[2] = v[2] * n;
}

/* alignment.align_quat (TRIAD, no trigonometry): up = f/|f|, east = unit(m x up) (or the
 * body x axis made horizontal), north = up x east; rows e, n, u -> rotation.matrix_to_quat
 * (Shepperd, the largest of tr, m00, m11, m22 picks the formula). m = 0: no magnetometer. */
static void align_quat(const float f[3], const float *m, float q[4])
{
    float up[3], e[3], n[3], c[4], best;
    float m00, m01, m02, m10, m11, m12, m20, m21, m22, tr;
    int idx = 0;
    if (dot3(f, f) > 1e-20f) {
        unit3(f, up);
    } else {
        up[0] = 0.0f;
        up[1] = 0.0f;
        up[2] = 1.0f;
    }
    e[0] = 1.0f - up[0] * up[0]; /* x - up_x up */
    e[1] = 0.0f - up[0] * up[1];
    e[2] = 0.0f - up[0] * up[2];
    if (!(dot3(e, e) > 1e-12f)) { /* pitch +-90 deg: y x up */
        e[0] = up[2];
        e[1] = 0.0f;
        e[2] = -up[0];
    }
    if (m) {
        float e9[3], mm = dot3(m, m);
        cross3(m, up, e9);
        if (dot3(e9, e9) > 1e-12f * (mm > 1e-30f ? mm : 1e-30f)) {
            e[0] = e9[0];
            e[1] = e9[1];
            e[2] = e9[2];
        }
    }
    unit3(e, e);
    cross3(up, e, n);
    m00 = e[0]; m01 = e[1]; m02 = e[2];
    m10 = n[0]; m11 = n[1]; m12 = n[2];
    m20 = up[0]; m21 = up[1]; m22 = up[2];
    tr = (m00 + m11) + m22;
    best = tr; /* argmax of (tr, m00, m11, m22): the first maximum */
    if (m00 > best) { idx = 1; best = m00; }
    if (m11 > best) { idx = 2; best = m11; }
    if (m22 > best) { idx = 3; }
    switch (idx) {
    case 0:
        c[0] = 1.0f + tr; c[1] = m21 - m12; c[2] = m02 - m20; c[3] = m10 - m01;
        break;
    case 1:
        c[0] = m21 - m12; c[1] = ((1.0f + m00) - m11) - m22; c[2] = m01 + m10; c[3] = m02 + m20;
        break;
    case 2:
        c[0] = m02 - m20; c[1] = m01 + m10; c[2] = ((1.0f - m00) + m11) - m22; c[3] = m12 + m21;
        break;
    default:
        c[0] = m10 - m01; c[1] = m02 + m20; c[2] = m12 + m21; c[3] = ((1.0f - m00) - m11) + m22;
        break;
    }
    quat_normalize(c);
    if (c[0] < 0.0f) {
        c[0] = -c[0]; c[1] = -c[1]; c[2] = -c[2]; c[3] = -c[3];
    }
    q[0] = c[0]; q[1] = c[1]; q[2] = c[2]; q[3] = c[3];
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

/* ------------------------------------------------------------------ per-dt cache */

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

/* The accelerometer and magnetometer paths of core.step, run on correction samples (and on
 * every sample while aligning): low-pass at the correction rate (alphas of dt_c, cached by
 * its bits), then temperature + calibration. am: the interval mean of the accelerometer. */
static ACS_INLINE void slow_inputs(acs_state *s, const float am[3], const float *mag, int use_mag, float temp,
                        float dt_c, int first, float a[3], float m[3])
{
    float mb[3];
    const float *mi;
    const uint32_t key = acs_bits_of(dt_c);
    int i;
    if (use_mag) {
        mi = sat3(mag, ACS_MAG_MAX, mb);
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

/* ------------------------------------------------------------------ public API */

/* the multi-rate interval sums back to zero (start, end of alignment) */
static void clear_interval(acs_state *s)
{
    int i;
    s->n_since = 0;
    s->dt_since = 0.0f;
    s->rest_acc = 0.0f;
    for (i = 0; i < 3; ++i) {
        s->phi[i] = 0.0f;
        s->acc_sum[i] = 0.0f;
        s->acc_x[i] = 0.0f;
    }
}

static void reset(acs_state *s, int use_mag)
{
    int i;
    s->q[0] = 1.0f;
    s->q[1] = 0.0f;
    s->q[2] = 0.0f;
    s->q[3] = 0.0f;
    s->p_tilt = ACS_INIT_TILT_VAR;
    s->p_yaw = ACS_INIT_YAW_VAR;
    s->p_bias = ACS_INIT_BIAS_VAR;
    for (i = 0; i < 3; ++i) {
        s->bias[i] = 0.0f;
        s->lp_gyr[i] = 0.0f;
        s->lp_acc[i] = 0.0f;
        s->lp_mag[i] = 0.0f;
        s->align_acc[i] = 0.0f;
        s->align_mag[i] = 0.0f;
    }
    s->acc_earth[0] = 0.0f;
    s->acc_earth[1] = 0.0f;
    s->acc_earth[2] = ACS_GRAVITY;
    s->acc_earth_rate[0] = 0.0f;
    s->acc_earth_rate[1] = 0.0f;
    s->acc_earth_rate[2] = 0.0f;
    s->mag_norm_ref = 0.0f;
    s->mag_dip_ref = 0.0f;
    s->t = 0.0f;
    s->align_n = 0.0f;
    clear_interval(s);
    s->aligned = 0;
    s->started = 0;
    s->use_mag = (unsigned char)(use_mag != 0);
    s->cache_ok = 0;
    s->c_key = 0;
    s->cache2_ok = 0;
    s->c2_key = 0;
    s->phase = 0;
}

void acs_init(acs_state *s, int use_mag)
{
    reset(s, use_mag);
}

void acs_init_q(acs_state *s, const float q0[4], int use_mag)
{
    int i;
    float n2, big = 0.0f;
    reset(s, use_mag);
    for (i = 0; i < 4; ++i) {
        float a = q0[i] < 0.0f ? -q0[i] : q0[i];
        s->q[i] = q0[i];
        big = a > big ? a : big;
    }
    n2 = ((q0[0] * q0[0] + q0[1] * q0[1]) + q0[2] * q0[2]) + q0[3] * q0[3];
    if (!(n2 > 1e-30f && n2 < 1e30f) && big > 0.0f && big - big == 0.0f) {
        for (i = 0; i < 4; ++i) { /* |q0|^2 would under- or overflow: rescale first */
            s->q[i] = s->q[i] / big;
        }
    }
    quat_normalize(s->q); /* as core.init: quat_normalize(q0) for any ordinary q0 */
    s->aligned = 1;
}

/* core.correction_interval: max(round(correct_every), 1) */
#define ACS_CORRECT_EVERY_N (ACS_CORRECT_EVERY < 1.5f ? 1ul : (unsigned long)(ACS_CORRECT_EVERY + 0.5f))

/* core.step clips rest_hold to [0, 1] */
#define REST_HOLD (ACS_REST_HOLD < 0.0f ? 0.0f : (ACS_REST_HOLD > 1.0f ? 1.0f : ACS_REST_HOLD))

/* The filtered branch of core.step (state already aligned), in scalars so that the
 * compiler keeps everything in registers. Every sample: the gyro propagation and the
 * interval sums of the accelerometer. Every ACS_CORRECT_EVERY-th sample also: the
 * accelerometer and magnetometer paths and the Kalman corrections, for the time since the
 * previous correction. There, one rotation matrix, of the propagated (unnormalised)
 * attitude, serves the accelerometer, the magnetometer and the bias feedback; both
 * corrections are applied in one product, followed by the step's only normalisation.
 * gyr: corrected gyro; acc: saturated raw accelerometer; mag: raw magnetometer. */
static void filter_step(acs_state *s, const float *gyr, const float *acc, const float *mag, int use_mag,
                        float temp, int first, int do_corr /* the schedule's clock wrapped */)
{
    const float dt = s->c_dt;
    const float gx = gyr[0], gy = gyr[1], gz = gyr[2]; /* copies: the inputs may point into *s */
    const float bx = s->bias[0], by = s->bias[1], bz = s->bias[2];
    const unsigned long n_since = s->n_since + 1u; /* samples in this interval */
    const float dt_c = s->dt_since + dt; /* time since the last correction */
    float pw, px, py, pz, r00, r01, r02, r10, r11, r12, r20, r21, r22;
    float ox, oy, oz, rx, ry, rz, w, sc, nrm, tx, ty, tz = 0.0f, e0, e1, e2, f0, f1, f2;
    float p_tilt, p_yaw, p_bias, r_t, k_t, rest, k_b, dw, dx, dy, dz, inv_dt, e_h, inv_n, dev;
    float phx, phy, phz, sx, sy, sz, cx, cy, cz, ax, ay, az, rest_g = 0.0f;
    float q[4], am[3], a[3], m[3];

    /* ---- propagation: q_p = q (x) exp_small((w - b) h dt), not normalised; the hold h uses
     * the rest weight's gyro factor of this sample and its accelerometer factor of the last
     * correction (h = 1 exactly without rest_hold) */
    ox = gx - bx;
    oy = gy - by;
    oz = gz - bz;
    if (REST_HOLD > 0.0f) { /* rest weight: gyro factor now x accelerometer factor of the last correction */
        rest_g = rest_gyr_factor(ox, oy, oz);
        w = 1.0f - REST_HOLD * (rest_g * s->rest_acc);
        w = w * dt;
    } else {
        w = dt;
    }
    rx = ox * w;
    ry = oy * w;
    rz = oz * w;
    w = (rx * rx + ry * ry) + rz * rz;
    if (w > 1.0f) { /* core._limit_angle: at most 1 rad per step (never, for real sensors) */
        sc = 1.0f / sqrtf(w);
        rx = rx * sc;
        ry = ry * sc;
        rz = rz * sc;
        w = (rx * rx + ry * ry) + rz * rz;
    } /* else |r|^2 is w already: the same expression of the same values */
    exp_small_ws(w, &w, &sc);
    dx = sc * rx;
    dy = sc * ry;
    dz = sc * rz;
    {
        const float *c = s->q;
        pw = ((c[0] * w - c[1] * dx) - c[2] * dy) - c[3] * dz;
        px = ((c[0] * dx + c[1] * w) + c[2] * dz) - c[3] * dy;
        py = ((c[0] * dy - c[1] * dz) + c[2] * w) + c[3] * dx;
        pz = ((c[0] * dz + c[1] * dy) - c[2] * dx) + c[3] * w;
    }

    /* ---- interval sums: phi = rotation since the last correction, S_a = sum a,
     * S_x = sum phi x a (core.step: mean = (S_a + (S_x - phi x S_a)) / n) */
    ax = acc[0];
    ay = acc[1];
    az = acc[2];
    phx = s->phi[0] + rx;
    phy = s->phi[1] + ry;
    phz = s->phi[2] + rz;
    sx = s->acc_sum[0] + ax;
    sy = s->acc_sum[1] + ay;
    sz = s->acc_sum[2] + az;
    cx = s->acc_x[0] + (phy * az - phz * ay);
    cy = s->acc_x[1] + (phz * ax - phx * az);
    cz = s->acc_x[2] + (phx * ay - phy * ax);
    if (!do_corr) { /* between corrections: the propagation, renormalised (core._renormalize) */
        float k;
        if (first) { /* a start from q0: the first sample initialises the low-passes */
            am[0] = ax;
            am[1] = ay;
            am[2] = az;
            slow_inputs(s, am, mag, use_mag, temp, dt_c, 1, a, m);
        }
        s->n_since = n_since;
        s->dt_since = dt_c;
        s->phi[0] = phx;
        s->phi[1] = phy;
        s->phi[2] = phz;
        s->acc_sum[0] = sx;
        s->acc_sum[1] = sy;
        s->acc_sum[2] = sz;
        s->acc_x[0] = cx;
        s->acc_x[1] = cy;
        s->acc_x[2] = cz;
        k = 1.5f - 0.5f * (((pw * pw + px * px) + py * py) + pz * pz);
        s->q[0] = pw * k;
        s->q[1] = px * k;
        s->q[2] = py * k;
        s->q[3] = pz * k;
        return;
    }
    inv_n = 1.0f / (float)n_since;
    am[0] = (sx + (cx - (phy * sz - phz * sy))) * inv_n;
    am[1] = (sy + (cy - (phz * sx - phx * sz))) * inv_n;
    am[2] = (sz + (cz - (phx * sy - phy * sx))) * inv_n;
    slow_inputs(s, am, mag, use_mag, temp, dt_c, first, a, m);
    ax = a[0];
    ay = a[1];
    az = a[2];
    clear_interval(s);

    /* ---- rest weight of this correction (its accelerometer factor is held until the next) */
    if (!(REST_HOLD > 0.0f)) {
        rest_g = rest_gyr_factor(ox, oy, oz);
    }
    dev = fabsf(sqrtf(((ax * ax + ay * ay) + az * az) + 1e-12f) - ACS_GRAVITY);
    s->rest_acc = hermite_step(ACS_REST_SHARPNESS * (1.0f - dev / ACS_REST_ACC_THRESHOLD));
    rest = rest_g * s->rest_acc;

    {   /* R(q_p), core._matrix */
        const float xx = px * px, yy = py * py, zz = pz * pz;
        const float xy = px * py, xz = px * pz, yz = py * pz;
        const float wx = pw * px, wy = pw * py, wz = pw * pz;
        r00 = 1.0f - 2.0f * (yy + zz);
        r01 = 2.0f * (xy - wz);
        r02 = 2.0f * (xz + wy);
        r10 = 2.0f * (xy + wz);
        r11 = 1.0f - 2.0f * (xx + zz);
        r12 = 2.0f * (yz - wx);
        r20 = 2.0f * (xz - wy);
        r21 = 2.0f * (yz + wx);
        r22 = 1.0f - 2.0f * (xx + yy);
    }
    /* coefficients of this correction (core.correction_coefficients of dt_c) */
    inv_dt = dt_c > 0.0f ? 1.0f / dt_c : INFINITY; /* dt = 0: R = inf, zero Kalman gain */
    e_h = dt_c < ACS_ACC_LP_EARTH_HMAX ? dt_c : ACS_ACC_LP_EARTH_HMAX; /* jnp.minimum */
    p_tilt = s->p_tilt + ACS_GYR_NOISE2 * dt_c;
    p_yaw = s->p_yaw + ACS_GYR_NOISE2 * dt_c;
    p_bias = s->p_bias + ACS_BIAS_NOISE2 * dt_c;

    /* ---- roll/pitch Kalman update */
    f0 = (r00 * ax + r01 * ay) + r02 * az;
    f1 = (r10 * ax + r11 * ay) + r12 * az;
    f2 = (r20 * ax + r21 * ay) + r22 * az;
    {   /* earth-frame 2nd-order low-pass: v += w2 h (f - e) - 2 zeta w h v; e += h v */
        float *v = s->acc_earth_rate;
        const float *e = s->acc_earth;
        const float e_w2 = ACS_ACC_LP_EARTH_W2 * e_h, e_z = ACS_ACC_LP_EARTH_Z2 * e_h;
        v[0] = v[0] + (e_w2 * (f0 - e[0]) - e_z * v[0]);
        v[1] = v[1] + (e_w2 * (f1 - e[1]) - e_z * v[1]);
        v[2] = v[2] + (e_w2 * (f2 - e[2]) - e_z * v[2]);
        e0 = e[0] + e_h * v[0];
        e1 = e[1] + e_h * v[1];
        e2 = e[2] + e_h * v[2];
    }
    nrm = 1.0f / sqrtf(((e0 * e0 + e1 * e1) + e2 * e2) + 1e-12f);
    r_t = (ACS_ACC_NOISE2 * inv_dt)
          * (1.0f + ACS_ACC_GATE_GAIN * smooth_step(ACS_ACC_GATE_SHARPNESS * (dev - ACS_ACC_GATE_THRESHOLD)));
    k_t = p_tilt / (p_tilt + r_t);
    tx = k_t * (e1 * nrm); /* theta_t = k_t (u_y, -u_x, 0) */
    ty = -k_t * (e0 * nrm);
    p_tilt = (1.0f - k_t) * p_tilt;
    s->acc_earth[0] = e0 + ty * e2; /* core._tilt: v + theta_t x v */
    s->acc_earth[1] = e1 - tx * e2;
    s->acc_earth[2] = (e2 + tx * e1) - ty * e0;
    {
        float *v = s->acc_earth_rate;
        const float v0 = v[0], v1 = v[1], v2 = v[2];
        v[0] = v0 + ty * v2;
        v[1] = v1 - tx * v2;
        v[2] = (v2 + tx * v1) - ty * v0;
    }

    /* ---- yaw Kalman update */
    if (s->use_mag) {
        const float mx = m[0], my = m[1], mz = m[2];
        float n0, n1, n2, delta_y, m_norm, sdip, n_ref0, s_ref0, r_n, r_d, mgate, r_y, k_y, gam;
        n0 = (r00 * mx + r01 * my) + r02 * mz;
        n1 = (r10 * mx + r11 * my) + r12 * mz;
        n2 = (r20 * mx + r21 * my) + r22 * mz;
        f0 = n0 + ty * n2; /* the field after the tilt correction (core._tilt) */
        f1 = n1 - tx * n2;
        f2 = (n2 + tx * n1) - ty * n0;
        delta_y = f0 / sqrtf((f0 * f0 + f1 * f1) + 1e-12f);
        m_norm = sqrtf(((mx * mx + my * my) + mz * mz) + 1e-12f);
        sdip = -f2 / m_norm;
        if (s->mag_norm_ref <= 0.0f) { /* started from q0: first reading is the reference */
            n_ref0 = m_norm;
            s_ref0 = sdip;
        } else {
            n_ref0 = s->mag_norm_ref;
            s_ref0 = s->mag_dip_ref;
        }
        r_n = fabsf(m_norm / (n_ref0 > 1e-6f ? n_ref0 : 1e-6f) - 1.0f);
        r_d = fabsf(sdip - s_ref0);
        mgate = smooth_step(ACS_MAG_NORM_SHARPNESS * (r_n - ACS_MAG_NORM_THRESHOLD))
                + smooth_step(ACS_MAG_DIP_SHARPNESS * (r_d - ACS_MAG_DIP_THRESHOLD));
        r_y = (ACS_MAG_NOISE2 * inv_dt) * (1.0f + ACS_MAG_GATE_GAIN * mgate);
        k_y = p_yaw / (p_yaw + r_y);
        tz = k_y * delta_y;
        p_yaw = (1.0f - k_y) * p_yaw;
        gam = dt_c / ACS_MAG_REF_TAU;
        gam = gam > 0.0f ? gam : 0.0f; /* jnp.clip = min(max(g, 0), 1) */
        gam = gam < 1.0f ? gam : 1.0f;
        gam = gam * (1.0f - 0.5f * mgate);
        s->mag_norm_ref = n_ref0 + gam * (m_norm - n_ref0);
        s->mag_dip_ref = s_ref0 + gam * (sdip - s_ref0);
    }

    /* ---- both corrections: q = normalize(exp_small(theta) (x) q_p), theta = (tx, ty, tz) */
    exp_small_ws((tx * tx + ty * ty) + tz * tz, &dw, &sc);
    dx = sc * tx;
    dy = sc * ty;
    dz = sc * tz;
    q[0] = ((dw * pw - dx * px) - dy * py) - dz * pz;
    q[1] = ((dw * px + dx * pw) + dy * pz) - dz * py;
    q[2] = ((dw * py - dx * pz) + dy * pw) + dz * px;
    q[3] = ((dw * pz + dx * py) - dy * px) + dz * pw;
    quat_normalize(q);

    /* ---- gyro bias */
    k_b = rest * p_bias / (p_bias + ACS_BIAS_REST_NOISE2 * inv_dt);
    /* R(q_p)^T theta (core._mtv) */
    f0 = (r00 * tx + r10 * ty) + r20 * tz;
    f1 = (r01 * tx + r11 * ty) + r21 * tz;
    f2 = (r02 * tx + r12 * ty) + r22 * tz;
    s->bias[0] = (bx + k_b * (gx - bx)) - ACS_BIAS_MOTION_GAIN * f0;
    s->bias[1] = (by + k_b * (gy - by)) - ACS_BIAS_MOTION_GAIN * f1;
    s->bias[2] = (bz + k_b * (gz - bz)) - ACS_BIAS_MOTION_GAIN * f2;
    s->p_bias = (1.0f - k_b) * p_bias;
    s->p_tilt = p_tilt;
    s->p_yaw = p_yaw;
    s->q[0] = q[0];
    s->q[1] = q[1];
    s->q[2] = q[2];
    s->q[3] = q[3];
}

/* core._mag_refs at the end of alignment, and the alignment-phase branches of core.step */
static void align_step(acs_state *s, const float a[3], const float m[3])
{
    const int use_mag = s->use_mag;
    int i;
    if (s->t >= ACS_ALIGN_SETTLE_S) { /* averaging window */
        for (i = 0; i < 3; ++i) {
            s->align_acc[i] = s->align_acc[i] + a[i];
            s->align_mag[i] = s->align_mag[i] + m[i];
        }
        s->align_n = s->align_n + 1.0f;
    }
    if (s->align_n > 0.0f) { /* one alignment per sample: of the running means ... */
        float am[3], mm[3];
        float n = 1.0f / (s->align_n > 1.0f ? s->align_n : 1.0f); /* as XLA: times 1 / n */
        for (i = 0; i < 3; ++i) {
            am[i] = s->align_acc[i] * n;
            mm[i] = s->align_mag[i] * n;
        }
        align_quat(am, use_mag ? mm : 0, s->q);
        if (s->t >= ACS_ALIGN_END_S) { /* done: attitude from the means, references from it */
            float me[3];
            s->p_tilt = ACS_INIT_TILT_VAR;
            s->p_yaw = ACS_INIT_YAW_VAR;
            quat_rotate(s->q, am, s->acc_earth);
            s->acc_earth_rate[0] = 0.0f;
            s->acc_earth_rate[1] = 0.0f;
            s->acc_earth_rate[2] = 0.0f;
            quat_rotate(s->q, mm, me);
            s->mag_norm_ref = norm3_eps(mm);
            s->mag_dip_ref = -me[2] / s->mag_norm_ref;
            clear_interval(s);
            s->aligned = 1;
        }
    } else { /* ... else of the current sample (the output while aligning) */
        align_quat(a, use_mag ? m : 0, s->q);
    }
}

void acs_update(acs_state *s, const float gyr[3], const float acc[3], const float mag[3],
                float temp, float dt)
{
    float gb[3], ab[3], a[3], m[3];
    const float *gi, *ai, *g;
    const int first = !s->started;
    const int use_mag = s->use_mag && mag;
    const uint32_t key = acs_bits_of(dt);
    int wrap;

    /* ---- input saturation (core._saturate): finite inputs never overflow float32 */
    gi = sat3(gyr, ACS_GYR_MAX, gb);
    ai = sat3(acc, ACS_ACC_MAX, ab);
    if (!s->cache_ok || key != s->c_key) {
        update_cache(s, key, dt);
    }
    dt = s->c_dt;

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
    temp = temp > ACS_TEMP_MIN ? temp : ACS_TEMP_MIN;
    temp = temp < ACS_TEMP_MAX ? temp : ACS_TEMP_MAX;
    correct3(gyr_minv, gyr_b, GYR_TB, GYR_TS, s->lp_gyr, temp, gb);
    g = gb;
#else
    g = s->lp_gyr;
#endif

    s->t = first ? 0.0f : s->t + dt;
    s->started = 1;
    /* the correction schedule's clock: every sample, corrections when it wraps (core.step) */
    wrap = s->phase + 1u >= (unsigned long)ACS_CORRECT_EVERY_N;
    s->phase = wrap ? 0u : s->phase + 1u;
    if (s->aligned) {
        filter_step(s, g, ai, mag, use_mag, temp, first, wrap);
    } else { /* while aligning, the accelerometer and magnetometer paths run at every sample */
        slow_inputs(s, ai, mag, use_mag, temp, dt, first, a, m);
        align_step(s, a, m);
    }
}

void acs_get_quat(const acs_state *s, float q[4])
{
    int i;
    for (i = 0; i < 4; ++i) {
        q[i] = s->q[i];
    }
}

void acs_get_rpy(const acs_state *s, float rpy[3])
{
    /* rotation.quat_to_rpy */
    float w = s->q[0], x = s->q[1], y = s->q[2], z = s->q[3];
    float r00 = 1.0f - 2.0f * (y * y + z * z);
    float r10 = 2.0f * (x * y + w * z);
    float r20 = 2.0f * (x * z - w * y);
    float r21 = 2.0f * (y * z + w * x);
    float r22 = 1.0f - 2.0f * (x * x + y * y);
    rpy[0] = safe_atan2(r21, r22);
    rpy[1] = safe_atan2(-r20, safe_norm2(r00, r10));
    rpy[2] = safe_atan2(r10, r00);
}

void acs_run(acs_state *s, unsigned long n, const float *gyr, const float *acc,
             const float *mag, const float *temp, const float *dt, float *q_out, float *rpy_out)
{
    unsigned long k;
    for (k = 0; k < n; ++k) {
        acs_update(s, gyr + 3 * k, acc + 3 * k, mag ? mag + 3 * k : 0, temp ? temp[k] : 25.0f, dt[k]);
        acs_get_quat(s, q_out + 4 * k);
        if (rpy_out) {
            acs_get_rpy(s, rpy_out + 3 * k);
        }
    }
}
