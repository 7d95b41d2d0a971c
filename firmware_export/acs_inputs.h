/*
 * acs_inputs.h - the signal chain in front of the filter (core._saturate, the low-passes,
 * calibration.model's temperature + matrix correction) and the NaN rule.
 *
 * Every sample: the gyro and accelerometer are saturated, the dt coefficients are looked
 * up, the gyro is low-passed and calibrated (acs_inputs_fast). On correction samples (and
 * at every sample while aligning) the accelerometer and magnetometer interval means
 * are low-passed at the correction rate and calibrated (acs_inputs_slow).
 *
 * Clipped readings (issue 16, D9; only with a sensor range in acs_settings): a reading
 * with any |axis| >= ACS_CLIP_FRACTION * range is clipped (s->clipped: 1 gyro + 2 acc +
 * 4 mag); a clipped gyro adds (ACS_GYR_CLIP_STD * gyr_range * dt)^2 to p_tilt and p_yaw
 * before the step, and the interval flags s->gyr_clip / s->acc_clip / s->mag_clip are raised for the
 * next correction (acs_correct).
 *
 * NaN rule (issue D6, the same in the JAX): a sample with any non-finite input (gyr, acc,
 * mag whenever it is given, temp, dt) is missing: acs_inputs_fast reports it before it changes the
 * state, and acs_update then holds the state (only the correction clock runs on).
 *
 * Part of acs_jax (MIT).
 */
#ifndef ACS_INPUTS_H
#define ACS_INPUTS_H

#include "acs_state.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The per-sample inputs. Returns 0 (NULL), touching nothing, when the sample is missing
 * (a non-finite gyr, acc, mag (when not NULL, used or not), temp or dt); else the
 * saturated accelerometer (acc itself, or abuf holding the clipped copy), with: the dt
 * cache of *s current (s->c_dt the clipped dt), the gyro low-pass advanced (initialised
 * on the first sample), g = the calibrated gyro, *temp clipped to the calibration's range,
 * the saturated magnetometer (when given) added to the interval sum, and, with a sensor range,
 * the clipped code, variances and interval flags updated. */
const float *acs_inputs_fast(acs_state *s, const float gyr[3], const float acc[3], const float *mag, float *temp,
                             float dt, int first, float g[3], float abuf[3]);

/* The accelerometer and magnetometer paths: am (the accelerometer, or its interval mean)
 * and mag (saturated here; zeros without use_mag) low-passed with the alphas of dt_c
 * (cached by its bits; first: initialised), then calibrated into a and m. */
void acs_inputs_slow(acs_state *s, const float am[3], const float *mag, int use_mag, float temp, float dt_c,
                     int first, float a[3], float m[3]);

#ifdef __cplusplus
}
#endif

#endif /* ACS_INPUTS_H */
