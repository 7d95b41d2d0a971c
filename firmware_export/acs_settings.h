/*
 * acs_settings.h - the structural settings of the filter, given once at acs_init.
 *
 * The C twin of acs_jax.filter.config.FilterConfig (what changes the shape of the
 * computation, never tuned by gradient descent). The learned constants stay compile-time
 * constants in the generated acs_params.h; the defaults of these settings are there too
 * (ACS_DEFAULT_CORRECT_EVERY, ACS_DEFAULT_USE_MAG, from the exported [config]), and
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
} acs_settings;

/* The exported defaults (acs_params.h). Defined in acs_filter.c. */
void acs_settings_default(acs_settings *settings);

#ifdef __cplusplus
}
#endif

#endif /* ACS_SETTINGS_H */
