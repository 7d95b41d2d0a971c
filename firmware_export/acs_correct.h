/*
 * acs_correct.h - the correction of one multi-rate interval (acs_jax.filter.core.step,
 * "rest weight", "roll/pitch Kalman update", "yaw Kalman update", "gyro bias").
 *
 * For the time dt_c since the previous correction and R = R(q_p) of the propagated
 * attitude (one matrix serves all three updates):
 *   rest weight  w = h(k (1 - |g - b| / w_0)) h(k (1 - d / d_0)),  d = | |a| - g |
 *   tilt         2nd-order earth-frame low-pass of R a (step min(dt_c, h_max)), u its
 *                direction; R_t = sigma_a^2/dt_c (1 + G_a s(k_a (d - d_a)));
 *                K = p_t / (p_t + R_t), theta_t = K (u_y, -u_x, 0)
 *   heading      m_e = R m + theta_t x R m; delta = m_e,x / |(m_e,x, m_e,y)|; R_psi rises
 *                with the norm, dip and innovation gates (released once a disturbed but
 *                steady field has lasted mag_new_time); the references follow undisturbed
 *                readings, a candidate follows every reading
 *   attitude     q = normalize(exp_small(theta) (x) q_p),  theta = (theta_t, K_psi delta)
 *   bias         b <- b + w K_b (g - b) - k_b R^T theta_b, theta_b = (theta_t, (1 - min(gate_psi, 1)) K_psi delta)
 * (s, h: the smooth and Hermite steps of acs_math.h.)
 *
 * Part of acs_jax (MIT).
 */
#ifndef ACS_CORRECT_H
#define ACS_CORRECT_H

#include "acs_propagate.h"
#include "acs_state.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The gyro factor of the rest weight, h(k (1 - |omega| / threshold)) (core.step's rest_gyr). */
float acs_rest_gyr(const float omega[3]);

/* The accelerometer factor of the rest weight, h(k (1 - dev / threshold)), dev = | |a| - g |. */
float acs_rest_acc(float dev);

/* One correction: from the propagation p (q_p, omega, dt_c), the calibrated gyro g and the
 * low-passed, calibrated accelerometer interval mean a and magnetometer m (read only with
 * s->use_mag), update q, the variances, the earth-frame low-pass, the magnetic references,
 * the rest factor and the bias. The interval sums must already be cleared. */
void acs_correct(acs_state *s, const acs_propagation *p, const float g[3], const float a[3], const float m[3]);

#ifdef __cplusplus
}
#endif

#endif /* ACS_CORRECT_H */
