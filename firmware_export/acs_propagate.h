/*
 * acs_propagate.h - gyro propagation, renormalisation and the multi-rate interval sums
 * (acs_jax.filter.propagate).
 *
 * Every sample, from the calibrated gyro g and the bias b:
 *     r = (g - b) h dt  (h = 1 - rest_hold w at rest, else 1; |r| limited to 1 rad),
 *     q_p = q (x) exp_small(r)  (4th-order small-angle exponential, not normalised),
 *     phi += r,  S_a += a,  S_x += phi x a,  S_phi += phi  (and S_m += m in acs_inputs_fast).
 * Between corrections q <- q_p (3 - |q_p|^2)/2 (one Newton step to unit norm); at a
 * correction the accelerometer and the magnetometer enter as their interval means in the
 * body frame of that sample, (S_a + (S_x - phi x S_a)) / n and m_bar - (phi - S_phi/n) x m_bar
 * (m_bar = S_m / n), and acs_correct starts from q_p.
 *
 * Part of acs_jax (MIT).
 */
#ifndef ACS_PROPAGATE_H
#define ACS_PROPAGATE_H

#include "acs_params.h"
#include "acs_state.h"

#ifdef __cplusplus
extern "C" {
#endif

/* core.step clips rest_hold to [0, 1] (a compile-time constant: 0 compiles the hold out) */
#define ACS_HOLD (ACS_REST_HOLD < 0.0f ? 0.0f : (ACS_REST_HOLD > 1.0f ? 1.0f : ACS_REST_HOLD))

/* One sample's propagation: what the correction needs besides the state. */
typedef struct {
    float q[4];          /* q_p, the propagated attitude (unnormalised, within 1e-9 of unit) */
    float omega[3];      /* g - b, rad/s */
    float rest_gyr;      /* gyro factor of the rest weight (computed here only when ACS_HOLD > 0) */
    float dt_c;          /* time since the last correction, this sample included, s */
} acs_propagation;

/* Propagate s->q by the calibrated gyro g over s->c_dt into p (s->q itself is not
 * changed), and add this sample to the interval sums of *s (a: its accelerometer; the
 * magnetometer's sum S_m is added by acs_inputs_fast). */
void acs_propagate(acs_state *s, const float g[3], const float a[3], acs_propagation *p);

/* Between corrections: q = q_p (3 - |q_p|^2)/2 (core._renormalize). */
void acs_renormalize(acs_state *s, const float qp[4]);

/* The interval means of the accelerometer (am) and, when mm is not NULL, of the
 * magnetometer in the body frame of the last sample. */
void acs_interval_mean(const acs_state *s, float am[3], float *mm);

/* The interval sums (and the held rest factor) back to zero: start, alignment, correction. */
void acs_interval_clear(acs_state *s);

#ifdef __cplusplus
}
#endif

#endif /* ACS_PROPAGATE_H */
