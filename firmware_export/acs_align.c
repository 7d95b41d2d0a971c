/*
 * acs_align.c - coarse alignment (see acs_align.h).
 *
 * Part of acs_jax (MIT).
 */
#include "acs_align.h"

#include <math.h>

#include "acs_math.h"
#include "acs_params.h"
#include "acs_propagate.h"

/* alignment._unit: v / sqrt(max(|v|^2, 1e-20)) (XLA: v * (1 / sqrt)) */
static void unit3(const float v[3], float out[3])
{
    float n2 = acs_dot3(v, v);
    float n = 1.0f / sqrtf(n2 > 1e-20f ? n2 : 1e-20f);
    out[0] = v[0] * n;
    out[1] = v[1] * n;
    out[2] = v[2] * n;
}

/* alignment.align_quat; rows e, n, u -> rotation.matrix_to_quat (Shepperd, the largest of
 * tr, m00, m11, m22 picks the formula) */
void acs_align_quat(const float f[3], const float *m, float q[4])
{
    float up[3], e[3], n[3], c[4], best;
    float m00, m01, m02, m10, m11, m12, m20, m21, m22, tr;
    int idx = 0;
    if (acs_dot3(f, f) > 1e-20f) {
        unit3(f, up);
    } else {
        up[0] = 0.0f;
        up[1] = 0.0f;
        up[2] = 1.0f;
    }
    e[0] = 1.0f - up[0] * up[0]; /* x - up_x up */
    e[1] = 0.0f - up[0] * up[1];
    e[2] = 0.0f - up[0] * up[2];
    if (!(acs_dot3(e, e) > 1e-12f)) { /* pitch +-90 deg: y x up */
        e[0] = up[2];
        e[1] = 0.0f;
        e[2] = -up[0];
    }
    if (m) {
        float e9[3], mm = acs_dot3(m, m);
        acs_cross3(m, up, e9);
        if (acs_dot3(e9, e9) > 1e-12f * (mm > 1e-30f ? mm : 1e-30f)) {
            e[0] = e9[0];
            e[1] = e9[1];
            e[2] = e9[2];
        }
    }
    unit3(e, e);
    acs_cross3(up, e, n);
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
    acs_quat_normalize(c);
    if (c[0] < 0.0f) {
        c[0] = -c[0]; c[1] = -c[1]; c[2] = -c[2]; c[3] = -c[3];
    }
    q[0] = c[0]; q[1] = c[1]; q[2] = c[2]; q[3] = c[3];
}

void acs_align_step(acs_state *s, const float g[3], const float a[3], const float m[3])
{
    const int use_mag = s->use_mag;
    int i;
    if (s->t >= ACS_ALIGN_SETTLE_S) { /* averaging window */
        for (i = 0; i < 3; ++i) {
            s->align_acc[i] = s->align_acc[i] + a[i];
            s->align_mag[i] = s->align_mag[i] + m[i];
            s->align_gyr[i] = s->align_gyr[i] + g[i];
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
        acs_align_quat(am, use_mag ? mm : 0, s->q);
        if (s->t >= ACS_ALIGN_END_S) { /* done: attitude from the means, references from it */
            float me[3];
            /* the start-up gyro bias: the static window's mean rate, one Kalman update per axis
             * with variance gyr_noise^2 / T (alignment.align_update) */
            float tw = s->t - ACS_ALIGN_SETTLE_S;
            float r0 = ACS_GYR_NOISE2 / (tw > 1e-6f ? tw : 1e-6f);
            float k0 = s->p_bias / (s->p_bias + r0);
            for (i = 0; i < 3; ++i) {
                s->bias[i] = s->bias[i] + k0 * (s->align_gyr[i] * n - s->bias[i]);
            }
            s->p_bias = (1.0f - k0) * s->p_bias;
            s->p_tilt = ACS_INIT_TILT_VAR;
            s->p_yaw = ACS_INIT_YAW_VAR;
            acs_quat_rotate(s->q, am, s->acc_earth);
            s->acc_earth_rate[0] = 0.0f;
            s->acc_earth_rate[1] = 0.0f;
            s->acc_earth_rate[2] = 0.0f;
            acs_quat_rotate(s->q, mm, me);
            s->mag_norm_ref = acs_norm3_eps(mm);
            s->mag_dip_ref = -me[2] / s->mag_norm_ref;
            s->mag_cand_norm = s->mag_norm_ref; /* the candidate starts at the references */
            s->mag_cand_dip = s->mag_dip_ref;
            s->mag_new_t = 0.0f;
            s->acc_gate = 0.0f;
            s->mag_gate = 0.0f;
            s->acc_clip = 0;
            s->gyr_clip = 0;
            s->mag_clip = 0;
            acs_interval_clear(s);
            s->aligned = 1;
        }
    } else { /* ... else of the current sample (the output while aligning) */
        acs_align_quat(a, use_mag ? m : 0, s->q);
    }
}
