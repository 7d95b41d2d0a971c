/*
 * acs_correct.c - rest weight, tilt, heading and bias updates (see acs_correct.h).
 *
 * Every expression keeps the JAX step's operand order (acs_filter.c explains why).
 *
 * Part of acs_jax (MIT).
 */
#include "acs_correct.h"

#include <math.h>

#include "acs_math.h"
#include "acs_params.h"

float acs_rest_gyr(const float omega[3])
{
    const float ox = omega[0], oy = omega[1], oz = omega[2];
    return acs_hermite_step(ACS_REST_SHARPNESS * (1.0f - sqrtf(((ox * ox + oy * oy) + oz * oz) + 1e-12f)
                                                         / ACS_REST_GYR_THRESHOLD));
}

float acs_rest_acc(float dev)
{
    return acs_hermite_step(ACS_REST_SHARPNESS * (1.0f - dev / ACS_REST_ACC_THRESHOLD));
}

/* R(q) for an (unnormalised, within 1e-9 of unit) quaternion, row-major (core._matrix) */
static void matrix(const float q[4], float r[9])
{
    const float pw = q[0], px = q[1], py = q[2], pz = q[3];
    const float xx = px * px, yy = py * py, zz = pz * pz;
    const float xy = px * py, xz = px * pz, yz = py * pz;
    const float wx = pw * px, wy = pw * py, wz = pw * pz;
    r[0] = 1.0f - 2.0f * (yy + zz);
    r[1] = 2.0f * (xy - wz);
    r[2] = 2.0f * (xz + wy);
    r[3] = 2.0f * (xy + wz);
    r[4] = 1.0f - 2.0f * (xx + zz);
    r[5] = 2.0f * (yz - wx);
    r[6] = 2.0f * (xz - wy);
    r[7] = 2.0f * (yz + wx);
    r[8] = 1.0f - 2.0f * (xx + yy);
}

/* ---- roll/pitch Kalman update: the earth-frame low-pass of R a (turned with the
 * correction), theta_t = (tx, ty, 0); returns the new tilt variance */
static float tilt_update(acs_state *s, const float r[9], const float a[3], float dev, float dt_c, float inv_dt,
                         float p_tilt, float *tx_out, float *ty_out)
{
    const float ax = a[0], ay = a[1], az = a[2];
    const float e_h = dt_c < ACS_ACC_LP_EARTH_HMAX ? dt_c : ACS_ACC_LP_EARTH_HMAX; /* jnp.minimum */
    float f0, f1, f2, e0, e1, e2, nrm, gate, r_t, k_t, tx, ty;
    f0 = (r[0] * ax + r[1] * ay) + r[2] * az;
    f1 = (r[3] * ax + r[4] * ay) + r[5] * az;
    f2 = (r[6] * ax + r[7] * ay) + r[8] * az;
    if (s->gyr_clip) { /* a clipped gyro in the interval: the low-pass history was seen
                        * through a wrong attitude; restart it from this measurement */
        s->acc_earth[0] = f0;
        s->acc_earth[1] = f1;
        s->acc_earth[2] = f2;
        s->acc_earth_rate[0] = 0.0f;
        s->acc_earth_rate[1] = 0.0f;
        s->acc_earth_rate[2] = 0.0f;
    }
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
    gate = acs_smooth_step(ACS_ACC_GATE_SHARPNESS * (dev - ACS_ACC_GATE_THRESHOLD));
    s->acc_gate = gate;
    r_t = (ACS_ACC_NOISE2 * inv_dt) * (1.0f + ACS_ACC_GATE_GAIN * gate);
    k_t = s->acc_clip ? 0.0f : p_tilt / (p_tilt + r_t); /* a clipped accelerometer sample: no update */
    tx = k_t * (e1 * nrm); /* theta_t = k_t (u_y, -u_x, 0) */
    ty = -k_t * (e0 * nrm);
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
    *tx_out = tx;
    *ty_out = ty;
    return (1.0f - k_t) * p_tilt;
}

/* ---- yaw Kalman update on the tilt-corrected field, with disturbance gates (norm, dip,
 * heading innovation) and the new-field time-out (correct.heading_update); returns
 * theta_z, updates *p_yaw (in: predicted), the magnetic references and the candidate.
 * skip (a clipped magnetometer): gain 0, references, candidate and timer kept. */
static float field_gate_n(float m_norm, float n_ref)
{
    const float r_n = fabsf(m_norm / (n_ref > 1e-6f ? n_ref : 1e-6f) - 1.0f);
    return acs_deviation_gate(r_n, ACS_MAG_NORM_SHARPNESS, ACS_MAG_NORM_THRESHOLD);
}

static float field_gate_d(float sdip, float s_ref)
{
    const float r_d = fabsf(sdip - s_ref);
    return acs_deviation_gate(r_d, ACS_MAG_DIP_SHARPNESS, ACS_MAG_DIP_THRESHOLD);
}

static float clip01(float x)
{
    x = x > 0.0f ? x : 0.0f; /* jnp.clip = min(max(x, 0), 1) */
    return x < 1.0f ? x : 1.0f;
}

static float heading_update(acs_state *s, const float r[9], const float m[3], float tx, float ty, float dt_c,
                            float inv_dt, float *p_yaw, int skip)
{
    const float mx = m[0], my = m[1], mz = m[2];
    float n0, n1, n2, f0, f1, f2, delta_y, m_norm, sdip, n_ref0, s_ref0, c_n0, c_d0, g_n, g_d, g_i, c_n, c_d;
    float g_sum, steady, disturbed, new_t, accept, gate, r_y, k_y, gam, gc, n_ref, s_ref;
    n0 = (r[0] * mx + r[1] * my) + r[2] * mz;
    n1 = (r[3] * mx + r[4] * my) + r[5] * mz;
    n2 = (r[6] * mx + r[7] * my) + r[8] * mz;
    f0 = n0 + ty * n2; /* the field after the tilt correction (ops.tilt_vec) */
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
    if (s->mag_cand_norm <= 0.0f) { /* ... and the candidate */
        c_n0 = m_norm;
        c_d0 = sdip;
    } else {
        c_n0 = s->mag_cand_norm;
        c_d0 = s->mag_cand_dip;
    }
    g_n = field_gate_n(m_norm, n_ref0);
    g_d = field_gate_d(sdip, s_ref0);
    /* the heading innovation beyond 3 sigma of the heading estimate: a field turned in the
     * horizontal plane disagrees with the gyro-propagated heading */
    g_i = acs_deviation_gate(fabsf(delta_y), ACS_MAG_INNOV_SHARPNESS, ACS_MAG_INNOV_THRESHOLD + 3.0f * sqrtf(*p_yaw));
    if (s->gyr_clip) { /* after a clipped gyro the propagated heading is the suspect one */
        g_i = 0.0f;
    }
    /* new-field time-out: the timer runs while the field is disturbed but steady (the
     * candidate agrees with the reading); past mag_new_time the field is accepted */
    c_n = field_gate_n(m_norm, c_n0);
    c_d = field_gate_d(sdip, c_d0);
    steady = c_n + c_d;
    steady = 1.0f - (steady < 1.0f ? steady : 1.0f);
    g_sum = (g_n + g_d) + g_i;
    disturbed = g_sum < 1.0f ? g_sum : 1.0f;
    new_t = disturbed * steady > 0.5f ? s->mag_new_t + dt_c : 0.0f; /* runs while disturbed and steady, else 0 */
    accept = acs_hermite_step(2.0f * clip01(new_t / ACS_MAG_NEW_TIME - 1.0f) - 1.0f);
    gate = g_sum * (1.0f - accept);
    s->mag_gate = gate;
    r_y = (ACS_MAG_NOISE2 * inv_dt) * (1.0f + ACS_MAG_GATE_GAIN * gate);
    if (skip) {
        k_y = 0.0f;
        gam = 0.0f;
        gc = 0.0f;
        accept = 0.0f;
        new_t = s->mag_new_t;
    } else {
        k_y = *p_yaw / (*p_yaw + r_y);
        gam = clip01(dt_c / ACS_MAG_REF_TAU) * (1.0f - 0.5f * (gate < 2.0f ? gate : 2.0f));
        gc = clip01(dt_c / ACS_MAG_CAND_TAU);
    }
    *p_yaw = (1.0f - k_y) * *p_yaw;
    n_ref = n_ref0 + gam * (m_norm - n_ref0);
    s_ref = s_ref0 + gam * (sdip - s_ref0);
    s->mag_norm_ref = n_ref + accept * (c_n0 - n_ref);
    s->mag_dip_ref = s_ref + accept * (c_d0 - s_ref);
    s->mag_cand_norm = c_n0 + gc * (m_norm - c_n0);
    s->mag_cand_dip = c_d0 + gc * (sdip - c_d0);
    s->mag_new_t = new_t;
    return k_y * delta_y;
}

/* ---- gyro bias: rest-phase Kalman update towards the measured rate, and the integral
 * term from the correction angle in motion; returns the new bias variance */
static float bias_update(acs_state *s, const float r[9], const float g[3], float rest, float p_bias, float inv_dt,
                         float tx, float ty, float tz)
{
    const float bx = s->bias[0], by = s->bias[1], bz = s->bias[2];
    const float k_b = rest * p_bias / (p_bias + ACS_BIAS_REST_NOISE2 * inv_dt);
    /* R(q_p)^T theta (core._mtv) */
    const float f0 = (r[0] * tx + r[3] * ty) + r[6] * tz;
    const float f1 = (r[1] * tx + r[4] * ty) + r[7] * tz;
    const float f2 = (r[2] * tx + r[5] * ty) + r[8] * tz;
    s->bias[0] = (bx + k_b * (g[0] - bx)) - ACS_BIAS_MOTION_GAIN * f0;
    s->bias[1] = (by + k_b * (g[1] - by)) - ACS_BIAS_MOTION_GAIN * f1;
    s->bias[2] = (bz + k_b * (g[2] - bz)) - ACS_BIAS_MOTION_GAIN * f2;
    return (1.0f - k_b) * p_bias;
}

void acs_correct(acs_state *restrict s, const acs_propagation *restrict p, const float g[restrict 3],
                 const float a[restrict 3], const float m[restrict 3])
{
    const float dt_c = p->dt_c;
    const float *qp = p->q;
    float r[9], q[4];
    float dev, rest, inv_dt, p_tilt, p_yaw, p_bias, tx, ty, tz = 0.0f, dw, sc, dx, dy, dz;

    /* ---- rest weight of this correction (its accelerometer factor is held until the next) */
    dev = fabsf(sqrtf(((a[0] * a[0] + a[1] * a[1]) + a[2] * a[2]) + 1e-12f) - ACS_GRAVITY);
    s->rest_acc = s->acc_clip ? 0.0f : acs_rest_acc(dev); /* a clipped accelerometer: not at rest */
    rest = (ACS_HOLD > 0.0f ? p->rest_gyr : acs_rest_gyr(p->omega)) * s->rest_acc;

    matrix(qp, r);
    /* coefficients of this correction (core.correction_coefficients of dt_c) */
    inv_dt = dt_c > 0.0f ? 1.0f / dt_c : INFINITY; /* dt = 0: R = inf, zero Kalman gain */
    p_tilt = s->p_tilt + ACS_GYR_NOISE2 * dt_c;
    p_yaw = s->p_yaw + ACS_GYR_NOISE2 * dt_c;
    p_bias = s->p_bias + ACS_BIAS_NOISE2 * dt_c;

    p_tilt = tilt_update(s, r, a, dev, dt_c, inv_dt, p_tilt, &tx, &ty);
    if (s->use_mag) {
        tz = heading_update(s, r, m, tx, ty, dt_c, inv_dt, &p_yaw, s->mag_clip);
    } else {
        s->mag_gate = 0.0f;
    }
    s->acc_clip = 0; /* the interval's flags are spent */
    s->gyr_clip = 0;
    s->mag_clip = 0;

    /* ---- both corrections: q = normalize(exp_small(theta) (x) q_p), theta = (tx, ty, tz) */
    acs_exp_small_ws((tx * tx + ty * ty) + tz * tz, &dw, &sc);
    dx = sc * tx;
    dy = sc * ty;
    dz = sc * tz;
    q[0] = ((dw * qp[0] - dx * qp[1]) - dy * qp[2]) - dz * qp[3];
    q[1] = ((dw * qp[1] + dx * qp[0]) + dy * qp[3]) - dz * qp[2];
    q[2] = ((dw * qp[2] - dx * qp[3]) + dy * qp[0]) + dz * qp[1];
    q[3] = ((dw * qp[3] + dx * qp[2]) - dy * qp[1]) + dz * qp[0];
    acs_quat_normalize(q);

    /* the bias feedback takes the heading correction only as far as the field is trusted
     * (correct.correct: theta_b = (tx, ty, (1 - min(gate, 1)) tz)) */
    s->p_bias = bias_update(s, r, g, rest, p_bias, inv_dt, tx, ty,
                            s->use_mag ? tz * (1.0f - (s->mag_gate < 1.0f ? s->mag_gate : 1.0f)) : tz);
    s->p_tilt = p_tilt;
    s->p_yaw = p_yaw;
    s->q[0] = q[0];
    s->q[1] = q[1];
    s->q[2] = q[2];
    s->q[3] = q[3];
}
