/*
 * acs_filter.h - the acs_jax attitude filter in C99, float32, no dynamic memory.
 *
 * The same computation, in the same order, as one step of acs_jax/filter/core.py:
 *
 *   saturation -> low-pass -> temperature compensation -> calibration -> coarse alignment
 *   -> gyro propagation (every sample)
 *   -> roll/pitch Kalman update (accelerometer, mean over the interval)
 *   -> yaw Kalman update (magnetometer) -> gyro-bias update (every ACS_CORRECT_EVERY samples)
 *
 * Frozen parameters come from the generated acs_params.h (`acs-jax export-firmware`).
 * Units: gyr rad/s, acc m/s^2 (specific force, +g up at rest), mag uT, temp degC, dt s.
 * Attitude: body->ENU quaternion (w, x, y, z); roll/pitch/yaw in rad, R = Rz(yaw) Ry(pitch) Rx(roll).
 *
 * Usage:
 *     acs_state s;
 *     acs_init(&s, 1);                        (1: use the magnetometer)
 *     for each sample: acs_update(&s, gyr, acc, mag, temp, dt);
 *     acs_get_quat(&s, q); acs_get_rpy(&s, rpy);
 *
 * Part of acs_jax (MIT).
 */
#ifndef ACS_FILTER_H
#define ACS_FILTER_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Filter state (mirrors acs_jax.filter.core.State) plus a per-dt cache. */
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
    float t;             /* time since start, s */
    float align_acc[3];  /* alignment sums */
    float align_mag[3];
    float align_n;
    /* multi-rate: corrections when the sample clock wraps at ACS_CORRECT_EVERY */
    unsigned long phase;   /* samples since start, modulo ACS_CORRECT_EVERY */
    unsigned long n_since; /* aligned samples since the last correction (or alignment) */
    float dt_since;      /* time since the last correction, s */
    float phi[3];        /* rotation since the last correction, rad */
    float acc_sum[3];    /* sum of acc since the last correction, m/s^2 */
    float acc_x[3];      /* sum of phi x acc since the last correction */
    float rest_acc;      /* accelerometer factor of the rest weight at the last correction */
    unsigned char aligned;
    unsigned char started;
    unsigned char use_mag;
    unsigned char cache_ok;
    /* values that depend on dt only (core.coefficients), recomputed when dt changes */
    uint32_t c_key;                             /* bits of the raw dt they belong to */
    float c_dt;                                 /* dt clipped to [0, DT_MAX] */
    float c_a_gyr;                              /* gyro low-pass alpha 1 - exp(-2 pi fc dt) */
    /* the same for the time since the last correction, dt_c (accelerometer, magnetometer) */
    uint32_t c2_key;                            /* bits of the dt_c they belong to */
    unsigned char cache2_ok;
    float c_a_acc, c_a_mag;                     /* low-pass alphas 1 - exp(-2 pi fc dt_c) */
} acs_state;

/* Start with coarse alignment (use_mag: 0 = roll/pitch only, yaw from the gyro). */
void acs_init(acs_state *s, int use_mag);

/* Start already aligned at the body->ENU quaternion q0 (normalised here). */
void acs_init_q(acs_state *s, const float q0[4], int use_mag);

/* One sample. gyr rad/s, acc m/s^2, mag uT (ignored without use_mag), temp degC, dt s. */
void acs_update(acs_state *s, const float gyr[3], const float acc[3], const float mag[3],
                float temp, float dt);

/* Attitude: quaternion (w, x, y, z), body->ENU. */
void acs_get_quat(const acs_state *s, float q[4]);

/* Attitude: roll, pitch, yaw in rad (ENU, z-y'-x''). */
void acs_get_rpy(const acs_state *s, float rpy[3]);

/* Convenience loop for hosts and tests: n samples from arrays (gyr, acc, mag: n x 3
 * row-major; temp, dt: n); writes q_out (n x 4) and, if not NULL, rpy_out (n x 3). */
void acs_run(acs_state *s, unsigned long n, const float *gyr, const float *acc,
             const float *mag, const float *temp, const float *dt, float *q_out, float *rpy_out);

#ifdef __cplusplus
}
#endif

#endif /* ACS_FILTER_H */
