/*
 * acs_settings.h - the structural settings of the filter, given once at acs_init.
 *
 * The C twin of acs_jax.filter.config.FilterConfig (what changes the shape of the
 * computation, never tuned by gradient descent). The learned constants stay compile-time
 * constants in the generated acs_params.h; the defaults of these settings are there too
 * (ACS_DEFAULT_CORRECT_EVERY, ACS_DEFAULT_USE_MAG, ACS_DEFAULT_SAMPLE_RATE_HZ,
 * ACS_DEFAULT_CORRECTION_HZ, ACS_DEFAULT_GYR_RANGE, ... from the exported [config]), and
 * acs_settings_default() returns them.
 *
 *     acs_settings cfg;
 *     acs_settings_default(&cfg);
 *     cfg.correct_every = 1;           (correct at every sample)
 *     acs_init(&s, &cfg);
 *
 * Part of acs_jax (MIT).
 */
#ifndef ACS_SETTINGS_H
#define ACS_SETTINGS_H

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    /* [samples] N >= 1 (0 counts as 1). The accelerometer and magnetometer paths and the
     * tilt, heading and bias corrections run on every N-th sample (a clock from the first
     * sample), for the time since the previous correction; the gyro is integrated at every
     * sample. 1 is the per-sample filter. Cost per update: the propagation plus 1/N of a
     * correction. Default ACS_DEFAULT_CORRECT_EVERY (12 unless the exported config says
     * otherwise). */
    unsigned long correct_every;
    /* [-] 1: 9-axis (heading from the magnetometer); 0: 6-axis (roll/pitch absolute, yaw
     * from the gyro alone; mag is never read). Default ACS_DEFAULT_USE_MAG (1). */
    int use_mag;
    /* [Hz] The schedule set in time (FilterConfig.correction_hz): when correct_every is 0
     * and both are > 0, acs_init takes N = max(1, round(sample_rate_hz / correction_hz)),
     * the exact quotient of the two float32 values rounded half to even (Python's round,
     * as FilterConfig.for_rate), at most 2^24. correct_every >= 1 wins; correct_every 0
     * without both rates is N = 1. Defaults ACS_DEFAULT_SAMPLE_RATE_HZ (the exported
     * nominal rate) and ACS_DEFAULT_CORRECTION_HZ (0 unless the exported config sets it). */
    float sample_rate_hz;
    float correction_hz;
    /* [rad/s, m/s^2, uT] per-axis measurement ranges (FilterConfig.gyr_range, acc_range,
     * mag_range); 0 = unknown (no clipping test, no cost). A reading with any axis at
     * |x| >= ACS_CLIP_FRACTION * range (0.999; the product rounded to float32 at init) is
     * clipped: a clipped gyro adds (ACS_GYR_CLIP_STD * gyr_range * dt)^2 to the tilt and
     * heading variances and restarts the earth-frame low-pass at the next correction, a
     * clipped accelerometer sample skips the next tilt update (and zeroes the rest
     * weight), a clipped magnetometer at a correction sample skips the heading update
     * (references frozen). acs_get_clipped() reports the last sample's readings.
     * Defaults ACS_DEFAULT_GYR_RANGE, ... (0 unless the exported config sets them). */
    float gyr_range;
    float acc_range;
    float mag_range;
} acs_settings;

/* The exported defaults (acs_params.h). Defined in acs_filter.c. */
void acs_settings_default(acs_settings *settings);

#ifdef __cplusplus
}
#endif

#endif /* ACS_SETTINGS_H */
