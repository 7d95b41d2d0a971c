/*
 * acs_state.h - the filter state: the one C description of it.
 *
 * Mirrors acs_jax.filter.state.State field for field (its flat names, state.flat_names(),
 * same units), plus the settings and the caches of the values that depend on dt only. The host binding's ctypes copy
 * (acs_jax.export.host.StateStruct) is checked field by field (name, offset, size)
 * against this struct by tests/test_firmware_export.py, and its size at every CFilter load.
 *
 * Part of acs_jax (MIT).
 */
#ifndef ACS_STATE_H
#define ACS_STATE_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    float q[4];          /* body->ENU quaternion */
    float p_tilt;        /* tilt error variance, rad^2 */
    float p_yaw;         /* heading error variance, rad^2 */
    float bias[3];       /* gyro bias, rad/s */
    float p_bias;        /* bias variance, (rad/s)^2 */
    float lp_gyr[3];     /* low-pass states */
    float lp_acc[3];
    float lp_mag[3];
    float acc_earth[3];  /* earth-frame low-passed specific force, m/s^2 */
    float acc_earth_rate[3]; /* its derivative (2nd-order low-pass state), m/s^3 */
    float mag_norm_ref;  /* reference field norm, uT */
    float mag_dip_ref;   /* reference sin(dip) */
    float mag_cand_norm; /* candidate (recent) field norm, uT (0: not yet set) */
    float mag_cand_dip;  /* candidate sin(dip) */
    float mag_new_t;     /* time the field has been disturbed and steady, s */
    float t;             /* time since start, s */
    float align_acc[3];  /* alignment sums */
    float align_mag[3];
    float align_n;
    float align_gyr[3];  /* alignment sum of the calibrated gyro: the start-up bias, rad/s */
    /* multi-rate: corrections when the sample clock wraps at correct_every */
    unsigned long phase;   /* samples since start, modulo correct_every */
    unsigned long n_since; /* aligned samples since the last correction (or alignment) */
    float dt_since;      /* time since the last correction, s */
    float phi[3];        /* rotation since the last correction, rad */
    float acc_sum[3];    /* sum of acc since the last correction, m/s^2 */
    float acc_x[3];      /* sum of phi x acc since the last correction */
    float mag_sum[3];    /* sum of mag since the last correction, uT (when mag is given) */
    float phi_sum[3];    /* sum of phi since the last correction, rad */
    float rest_acc;      /* accelerometer factor of the rest weight at the last correction */
    float acc_gate;      /* the last correction's R multipliers - 1 (diagnostics): tilt, [0, 1] */
    float mag_gate;      /* heading, [0, 2] */
    unsigned long correct_every; /* settings (acs_settings.h), fixed at init */
    float gyr_clip_thr;  /* clipping thresholds ACS_CLIP_FRACTION * range (0: no range) */
    float acc_clip_thr;
    float mag_clip_thr;
    float gyr_clip_k;    /* ACS_GYR_CLIP_STD * gyr_range, rad/s */
    unsigned char use_mag;
    unsigned char clip_on;  /* any range set */
    unsigned char acc_clip; /* 1: an accelerometer sample of the interval was clipped */
    unsigned char gyr_clip; /* 1: a gyro sample of the interval was clipped */
    unsigned char mag_clip; /* 1: a magnetometer sample of the interval was clipped */
    unsigned char clipped;  /* the last sample's readings: 1 gyro + 2 accelerometer + 4 magnetometer */
    unsigned char aligned;
    unsigned char started;
    unsigned char cache_ok;
    /* values that depend on dt only (core.coefficients), recomputed when dt changes */
    uint32_t c_key;      /* bits of the raw dt they belong to (always a finite dt) */
    float c_dt;          /* dt clipped to [0, DT_MAX] */
    float c_a_gyr;       /* gyro low-pass alpha 1 - exp(-2 pi fc dt) */
    /* the same for the time since the last correction, dt_c (accelerometer, magnetometer) */
    uint32_t c2_key;     /* bits of the dt_c they belong to */
    float c_a_acc;       /* low-pass alphas 1 - exp(-2 pi fc dt_c) */
    float c_a_mag;
    unsigned char cache2_ok;
} acs_state;

#ifdef __cplusplus
}
#endif

#endif /* ACS_STATE_H */
