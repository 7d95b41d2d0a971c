/*
 * acs_align.h - coarse alignment at start-up (acs_jax.filter.alignment, and the alignment
 * branch of acs_jax.filter.core.step).
 *
 * Until ACS_ALIGN_END_S (= align_settle_s + align_avg_s) has passed, the calibrated
 * accelerometer and magnetometer are summed from ACS_ALIGN_SETTLE_S on; every sample the
 * attitude is the TRIAD alignment of the running means (of the current sample before the
 * averaging window opens). At the end the tilt and heading variances restart, the
 * earth-frame low-pass starts at the mean specific force, the magnetic references at
 * the mean field's norm and dip, and the gyro bias takes the window's mean calibrated rate
 * as one Kalman measurement (variance gyr_noise^2 / T): the window is static by the same
 * assumption that gives roll and pitch, so a turn-on bias is known before the first motion.
 *
 * Part of acs_jax (MIT).
 */
#ifndef ACS_ALIGN_H
#define ACS_ALIGN_H

#include "acs_state.h"

#ifdef __cplusplus
extern "C" {
#endif

/* TRIAD, no trigonometry: up = f/|f|, east = unit(m x up) (or the body x axis made
 * horizontal), north = up x east -> body->ENU quaternion with w >= 0. m = 0 (NULL): no
 * magnetometer (yaw from the body x axis). */
void acs_align_quat(const float f[3], const float *m, float q[4]);

/* One alignment sample: g, a, m the calibrated, low-passed gyro, accelerometer and
 * magnetometer (s->t already advanced). Sets s->aligned at the end of the window. */
void acs_align_step(acs_state *s, const float g[3], const float a[3], const float m[3]);

#ifdef __cplusplus
}
#endif

#endif /* ACS_ALIGN_H */
