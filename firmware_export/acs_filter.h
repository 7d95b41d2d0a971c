/*
 * acs_filter.h - the acs_jax attitude filter in C99, float32, no dynamic memory.
 *
 * The public API. acs_update composes the parts, in the order of one step of
 * acs_jax/filter/core.py:
 *
 *   acs_inputs     saturation, the NaN rule -> gyro low-pass -> temperature + calibration
 *   acs_align      coarse alignment (start-up only)
 *   acs_propagate  gyro propagation, interval sums (every sample)
 *   acs_inputs     accelerometer/magnetometer low-pass + calibration  } every correct_every-th
 *   acs_correct    rest weight, tilt, heading and bias updates        } sample
 *
 * Settings (acs_settings.h: the schedule, use_mag, the sensor ranges) are given at init; the learned
 * constants come from the generated acs_params.h (`acs-jax export-firmware`).
 * Units: gyr rad/s, acc m/s^2 (specific force, +g up at rest), mag uT, temp degC, dt s.
 * Attitude: body->ENU quaternion (w, x, y, z); roll/pitch/yaw in rad, R = Rz(yaw) Ry(pitch) Rx(roll).
 * A sample with a NaN or Inf input (mag counts whenever given) is missing: the state (and
 * so the output) is held; only the correction schedule's clock runs on.
 *
 * Usage:
 *     acs_state s;
 *     acs_init(&s, NULL);                     (NULL: acs_settings_default())
 *     for each sample: acs_update(&s, gyr, acc, mag, temp, dt);
 *     acs_get_quat(&s, q); acs_get_rpy(&s, rpy);
 *
 * Part of acs_jax (MIT).
 */
#ifndef ACS_FILTER_H
#define ACS_FILTER_H

#include "acs_settings.h"
#include "acs_state.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Start with coarse alignment. settings: NULL for the exported defaults. */
void acs_init(acs_state *s, const acs_settings *settings);

/* Start already aligned at the body->ENU quaternion q0 (normalised here). */
void acs_init_q(acs_state *s, const float q0[4], const acs_settings *settings);

/* One sample. gyr rad/s, acc m/s^2, mag uT (ignored without use_mag; may then be NULL),
 * temp degC, dt s (time since the previous sample). Any NaN/Inf input: the sample is
 * skipped (the state held; only the correction schedule's clock advances). */
void acs_update(acs_state *s, const float gyr[3], const float acc[3], const float mag[3],
                float temp, float dt);

/* The last sample's clipped readings (acs_settings.h: the sensor ranges): 1 gyro +
 * 2 accelerometer + 4 magnetometer; 0 without a range, and for a missing sample. */
int acs_get_clipped(const acs_state *s);

/* Attitude: quaternion (w, x, y, z), body->ENU. */
void acs_get_quat(const acs_state *s, float q[4]);

/* Attitude: roll, pitch, yaw in rad (ENU, z-y'-x''). */
void acs_get_rpy(const acs_state *s, float rpy[3]);

/* Convenience loop for hosts and tests: n samples from arrays (gyr, acc, mag: n x 3
 * row-major, mag may be NULL; temp (NULL: 25 degC), dt: n); writes q_out (n x 4) and, if
 * not NULL, rpy_out (n x 3). */
void acs_run(acs_state *s, unsigned long n, const float *gyr, const float *acc,
             const float *mag, const float *temp, const float *dt, float *q_out, float *rpy_out);

#ifdef __cplusplus
}
#endif

#endif /* ACS_FILTER_H */
