/*
 * acs_binding.c - tiny host-only helpers for the Python (ctypes) binding.
 * Not part of the firmware; compiled only into the host shared library.
 */
#include <math.h>

#include "acs_filter.h"
#include "acs_math.h"

unsigned long acs_state_sizeof(void);
unsigned long acs_state_sizeof(void)
{
    return (unsigned long)sizeof(acs_state);
}

/* n updates cycling over `period` input samples; returns the number of outputs that were
 * non-finite or off unit norm by more than tol, and the extreme norms seen. */
unsigned long acs_long_run(acs_state *s, unsigned long n, unsigned long period, const float *gyr,
                           const float *acc, const float *mag, const float *dt, float tol,
                           double *min_norm, double *max_norm);
unsigned long acs_long_run(acs_state *s, unsigned long n, unsigned long period, const float *gyr,
                           const float *acc, const float *mag, const float *dt, float tol,
                           double *min_norm, double *max_norm)
{
    unsigned long k, bad = 0;
    float q[4], rpy[3];
    *min_norm = 1e300;
    *max_norm = 0.0;
    for (k = 0; k < n; ++k) {
        unsigned long j = k % period;
        double n2, nr;
        acs_update(s, gyr + 3 * j, acc + 3 * j, mag + 3 * j, 25.0f, dt[j]);
        acs_get_quat(s, q);
        acs_get_rpy(s, rpy);
        n2 = (double)q[0] * (double)q[0] + (double)q[1] * (double)q[1] + (double)q[2] * (double)q[2]
             + (double)q[3] * (double)q[3];
        nr = n2 > 0.0 ? sqrt(n2) : 0.0;
        if (!(nr >= 1.0 - (double)tol && nr <= 1.0 + (double)tol) || rpy[0] != rpy[0] || rpy[1] != rpy[1]
            || rpy[2] != rpy[2]) {
            ++bad;
        }
        *min_norm = nr < *min_norm ? nr : *min_norm;
        *max_norm = nr > *max_norm ? nr : *max_norm;
    }
    return bad;
}

/* acs_run, and every sample's clipped code (acs_get_clipped) into clipped_out (n) */
void acs_run_clipped(acs_state *s, unsigned long n, const float *gyr, const float *acc, const float *mag,
                     const float *temp, const float *dt, float *q_out, float *rpy_out, unsigned char *clipped_out);
void acs_run_clipped(acs_state *s, unsigned long n, const float *gyr, const float *acc, const float *mag,
                     const float *temp, const float *dt, float *q_out, float *rpy_out, unsigned char *clipped_out)
{
    unsigned long k;
    for (k = 0; k < n; ++k) {
        acs_update(s, gyr + 3 * k, acc + 3 * k, mag ? mag + 3 * k : 0, temp ? temp[k] : 25.0f, dt[k]);
        acs_get_quat(s, q_out + 4 * k);
        if (rpy_out) {
            acs_get_rpy(s, rpy_out + 3 * k);
        }
        clipped_out[k] = (unsigned char)acs_get_clipped(s);
    }
}
