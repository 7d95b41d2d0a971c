/*
 * acs_filter.c - the public API: settings, init, acs_update composing the parts (see
 * acs_filter.h), getters.
 *
 * Every part keeps the JAX step's operand order, so that compiled without floating-point
 * contraction (-ffp-contract=off) it rounds the same way XLA does. Two rewrites XLA makes
 * are mirrored: a division by a literal constant, and a vector divided by a scalar, become
 * a multiplication by the float32 reciprocal. Terms that are exactly zero in the JAX step
 * are left out (x + 0 = x). XLA on an FMA-capable CPU also contracts a*b + c into fused
 * multiply-adds, which the C (built with -ffp-contract=off) does not: the remaining
 * differences are those roundings and the last bits of exp (the low-pass coefficients,
 * computed only when dt or the correction interval changes) and atan2 (roll/pitch/yaw
 * getter only).
 *
 * Multi-rate (settings.correct_every = N, core.step): an update between corrections does
 * the gyro path (acs_inputs_fast, acs_propagate) and adds the accelerometer and magnetometer to the interval
 * sums; every N-th also runs the accelerometer and magnetometer paths (acs_inputs_slow)
 * and the corrections (acs_correct). Average cost per update = propagation + correction / N.
 * The step itself has no trigonometry: TRIAD alignment, 4th-order small-angle quaternion
 * exponentials, rational smooth steps for the gates. The only libm function used is sqrtf
 * (correctly rounded on every IEEE 754 target); exp and atan2 come from acs_math.c so that
 * all targets agree bit for bit.
 *
 * Part of acs_jax (MIT).
 */
#include "acs_filter.h"

#include <math.h>
#include <stdint.h>

#include "acs_align.h"
#include "acs_correct.h"
#include "acs_inputs.h"
#include "acs_math.h"
#include "acs_params.h"
#include "acs_propagate.h"

void acs_settings_default(acs_settings *settings)
{
    settings->correct_every = ACS_DEFAULT_CORRECT_EVERY;
    settings->use_mag = ACS_DEFAULT_USE_MAG;
    settings->sample_rate_hz = ACS_DEFAULT_SAMPLE_RATE_HZ;
    settings->correction_hz = ACS_DEFAULT_CORRECTION_HZ;
    settings->gyr_range = ACS_DEFAULT_GYR_RANGE;
    settings->acc_range = ACS_DEFAULT_ACC_RANGE;
    settings->mag_range = ACS_DEFAULT_MAG_RANGE;
}

#define ACS_N_MAX 16777216ul /* FilterConfig: correct_every <= 2^24 */

/* (integer mantissa, exponent) of a positive finite float32: x = m 2^e, 2^23 <= m < 2^24 */
static uint64_t mant_exp(float x, int *e)
{
    const uint32_t u = acs_bits_of(x);
    uint64_t m = u & 0x7fffffu;
    int ex = (int)((u >> 23) & 0xffu);
    if (ex) {
        m |= 0x800000u;
    } else { /* subnormal: normalise */
        ex = 1;
        while (!(m & 0x800000u)) {
            m <<= 1;
            --ex;
        }
    }
    *e = ex;
    return m;
}

/* N = max(1, round(rate / hz)) of the exact quotient of two positive finite float32,
 * rounded half to even (Python's round: FilterConfig.for_rate, whose float64 quotient of
 * float32 values is never rounded onto or across a half), at most 2^24. Integer
 * shift-and-subtract division: exact, and no division routine on any target. */
static unsigned long schedule_n(float rate, float hz)
{
    int ea, eb, k, bit;
    const uint64_t ma = mant_exp(rate, &ea), mb = mant_exp(hz, &eb);
    uint64_t num, den, r, q = 0;
    k = ea - eb; /* rate / hz = (ma / mb) 2^k, ma / mb in (1/2, 2) */
    if (k > 24) {
        return ACS_N_MAX;
    }
    if (k < -2) { /* below 1/4: rounds to 0 */
        return 1ul;
    }
    num = ma << (k + 2); /* rate / hz = num / den, num < 2^51 */
    den = mb << 2;
    r = num;
    for (bit = 26; bit >= 0; --bit) { /* num / den < 2^26 */
        if ((den << bit) <= r) {
            r -= den << bit;
            q |= (uint64_t)1 << bit;
        }
    }
    if (2u * r > den || (2u * r == den && (q & 1u))) {
        ++q;
    }
    return q < 1u ? 1ul : (q > ACS_N_MAX ? ACS_N_MAX : (unsigned long)q);
}

/* the correction interval of the settings (acs_settings.h: correct_every wins, else the
 * schedule in time, else 1) */
static unsigned long settings_n(const acs_settings *c)
{
    if (c->correct_every >= 1u) {
        return c->correct_every;
    }
    if (c->sample_rate_hz > 0.0f && c->correction_hz > 0.0f && c->sample_rate_hz - c->sample_rate_hz == 0.0f
        && c->correction_hz - c->correction_hz == 0.0f) {
        return schedule_n(c->sample_rate_hz, c->correction_hz);
    }
    return 1ul;
}

/* a range's clipping threshold ACS_CLIP_FRACTION * range (ops.clip_flags); +inf (never)
 * without a range, or beyond the input saturation bound: the JAX tests the saturated
 * reading min(|x|, max), which reaches such a threshold never, and any other exactly
 * when |x| does */
static float clip_thr(float range, float max)
{
    const float thr = range > 0.0f && range - range == 0.0f ? ACS_CLIP_FRACTION * range : INFINITY;
    return thr <= max ? thr : INFINITY;
}

static void reset(acs_state *s, const acs_settings *settings)
{
    acs_settings d;
    int i;
    if (!settings) {
        acs_settings_default(&d);
        settings = &d;
    }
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
        s->align_gyr[i] = 0.0f;
    }
    s->acc_earth[0] = 0.0f;
    s->acc_earth[1] = 0.0f;
    s->acc_earth[2] = ACS_GRAVITY;
    s->acc_earth_rate[0] = 0.0f;
    s->acc_earth_rate[1] = 0.0f;
    s->acc_earth_rate[2] = 0.0f;
    s->mag_norm_ref = 0.0f;
    s->mag_dip_ref = 0.0f;
    s->mag_cand_norm = 0.0f;
    s->mag_cand_dip = 0.0f;
    s->mag_new_t = 0.0f;
    s->acc_gate = 0.0f;
    s->mag_gate = 0.0f;
    s->t = 0.0f;
    s->align_n = 0.0f;
    acs_interval_clear(s);
    s->phase = 0;
    s->correct_every = settings_n(settings);
    s->use_mag = (unsigned char)(settings->use_mag != 0);
    s->gyr_clip_thr = clip_thr(settings->gyr_range, ACS_GYR_MAX);
    s->acc_clip_thr = clip_thr(settings->acc_range, ACS_ACC_MAX);
    s->mag_clip_thr = clip_thr(settings->mag_range, ACS_MAG_MAX);
    s->gyr_clip_k = s->gyr_clip_thr < INFINITY ? ACS_GYR_CLIP_STD * settings->gyr_range : 0.0f;
    s->clip_on = (unsigned char)(s->gyr_clip_thr < INFINITY || s->acc_clip_thr < INFINITY
                                 || s->mag_clip_thr < INFINITY);
    s->acc_clip = 0;
    s->gyr_clip = 0;
    s->mag_clip = 0;
    s->clipped = 0;
    s->aligned = 0;
    s->started = 0;
    s->cache_ok = 0;
    s->c_key = 0;
    s->c_dt = 0.0f;
    s->c_a_gyr = 0.0f;
    s->c2_key = 0;
    s->c_a_acc = 0.0f;
    s->c_a_mag = 0.0f;
    s->cache2_ok = 0;
}

void acs_init(acs_state *s, const acs_settings *settings)
{
    reset(s, settings);
}

void acs_init_q(acs_state *s, const float q0[4], const acs_settings *settings)
{
    int i;
    float n2, big = 0.0f;
    reset(s, settings);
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
    acs_quat_normalize(s->q); /* as core.init: quat_normalize(q0) for any ordinary q0 */
    s->aligned = 1;
}

void acs_update(acs_state *s, const float gyr[3], const float acc[3], const float mag[3],
                float temp, float dt)
{
    float g[3], ab[3], ac[3], mc[3];
    const float *a;
    const int first = !s->started;
    const int use_mag = s->use_mag && mag;
    /* the correction schedule's clock: every sample, valid or missing; corrections when it
     * wraps (core.step) */
    const int wrap = s->phase + 1u >= s->correct_every;
    a = acs_inputs_fast(s, gyr, acc, mag, &temp, dt, first, g, ab);
    s->phase = wrap ? 0u : s->phase + 1u;
    if (!a) { /* a missing sample (NaN/Inf input): the state is held */
        s->clipped = 0;
        return;
    }
    s->t = first ? 0.0f : s->t + s->c_dt;
    s->started = 1;
    if (s->aligned) {
        acs_propagation p;
        acs_propagate(s, g, a, &p);
        if (!wrap) { /* between corrections: the propagation, renormalised */
            if (first) { /* a start from q0: the first sample initialises the low-passes */
                acs_inputs_slow(s, a, mag, use_mag, temp, p.dt_c, 1, ac, mc);
            }
            acs_renormalize(s, p.q);
        } else {
            float am[3], mm[3];
            acs_interval_mean(s, am, use_mag ? mm : 0);
            acs_inputs_slow(s, am, use_mag ? mm : mag, use_mag, temp, p.dt_c, first, ac, mc);
            acs_interval_clear(s);
            acs_correct(s, &p, g, ac, mc);
        }
    } else { /* while aligning, the accelerometer and magnetometer paths run at every sample */
        acs_inputs_slow(s, a, mag, use_mag, temp, s->c_dt, first, ac, mc);
        acs_align_step(s, g, ac, mc);
    }
}

int acs_get_clipped(const acs_state *s)
{
    return (int)s->clipped;
}

void acs_get_quat(const acs_state *s, float q[4])
{
    int i;
    for (i = 0; i < 4; ++i) {
        q[i] = s->q[i];
    }
}

/* |(a, b)| with 0 below 1e-30 (rotation.safe_norm) */
static float safe_norm2(float a, float b)
{
    float n2 = a * a + b * b;
    return n2 > 1e-30f ? sqrtf(n2) : 0.0f;
}

void acs_get_rpy(const acs_state *s, float rpy[3])
{
    /* rotation.quat_to_rpy; acs_atan2f is 0 at (0, 0) (rotation.safe_atan2) */
    float w = s->q[0], x = s->q[1], y = s->q[2], z = s->q[3];
    float r00 = 1.0f - 2.0f * (y * y + z * z);
    float r10 = 2.0f * (x * y + w * z);
    float r20 = 2.0f * (x * z - w * y);
    float r21 = 2.0f * (y * z + w * x);
    float r22 = 1.0f - 2.0f * (x * x + y * y);
    rpy[0] = acs_atan2f(r21, r22);
    rpy[1] = acs_atan2f(-r20, safe_norm2(r00, r10));
    rpy[2] = acs_atan2f(r10, r00);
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
