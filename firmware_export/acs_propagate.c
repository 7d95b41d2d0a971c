/*
 * acs_propagate.c - gyro propagation and the interval sums (see acs_propagate.h).
 *
 * Part of acs_jax (MIT).
 */
#include "acs_propagate.h"

#include <math.h>

#include "acs_correct.h"
#include "acs_math.h"

/* restrict (here only: top-level qualifiers of parameters do not change the function's
 * type): p never aliases the state, so the state's fields stay in registers */
void acs_propagate(acs_state *restrict s, const float g[restrict 3], const float a[restrict 3],
                   acs_propagation *restrict p)
{
    const float dt = s->c_dt;
    float ox, oy, oz, rx, ry, rz, w, sc, dx, dy, dz, phx, phy, phz;

    /* ---- q_p = q (x) exp_small((w - b) h dt), not normalised; the hold h uses the rest
     * weight's gyro factor of this sample and its accelerometer factor of the last
     * correction (h = 1 exactly without rest_hold) */
    ox = g[0] - s->bias[0];
    oy = g[1] - s->bias[1];
    oz = g[2] - s->bias[2];
    p->omega[0] = ox;
    p->omega[1] = oy;
    p->omega[2] = oz;
    if (ACS_HOLD > 0.0f) {
        const float rest_g = acs_rest_gyr(p->omega);
        p->rest_gyr = rest_g;
        w = 1.0f - ACS_HOLD * (rest_g * s->rest_acc);
        w = w * dt;
    } else {
        p->rest_gyr = 0.0f;
        w = dt;
    }
    rx = ox * w;
    ry = oy * w;
    rz = oz * w;
    w = (rx * rx + ry * ry) + rz * rz;
    if (w > 1.0f) { /* core._limit_angle: at most 1 rad per step (never, for real sensors) */
        sc = 1.0f / sqrtf(w);
        rx = rx * sc;
        ry = ry * sc;
        rz = rz * sc;
        w = (rx * rx + ry * ry) + rz * rz;
    } /* else |r|^2 is w already: the same expression of the same values */
    acs_exp_small_ws(w, &w, &sc);
    dx = sc * rx;
    dy = sc * ry;
    dz = sc * rz;
    {
        const float *c = s->q;
        p->q[0] = ((c[0] * w - c[1] * dx) - c[2] * dy) - c[3] * dz;
        p->q[1] = ((c[0] * dx + c[1] * w) + c[2] * dz) - c[3] * dy;
        p->q[2] = ((c[0] * dy - c[1] * dz) + c[2] * w) + c[3] * dx;
        p->q[3] = ((c[0] * dz + c[1] * dy) - c[2] * dx) + c[3] * w;
    }

    /* ---- interval sums: phi = rotation since the last correction, S_a = sum a,
     * S_x = sum phi x a (in place: a correction reads and then clears them) */
    phx = s->phi[0] + rx;
    phy = s->phi[1] + ry;
    phz = s->phi[2] + rz;
    s->phi[0] = phx;
    s->phi[1] = phy;
    s->phi[2] = phz;
    s->acc_sum[0] = s->acc_sum[0] + a[0];
    s->acc_sum[1] = s->acc_sum[1] + a[1];
    s->acc_sum[2] = s->acc_sum[2] + a[2];
    s->acc_x[0] = s->acc_x[0] + (phy * a[2] - phz * a[1]);
    s->acc_x[1] = s->acc_x[1] + (phz * a[0] - phx * a[2]);
    s->acc_x[2] = s->acc_x[2] + (phx * a[1] - phy * a[0]);
    s->phi_sum[0] = s->phi_sum[0] + phx; /* S_phi, for the magnetometer's mean */
    s->phi_sum[1] = s->phi_sum[1] + phy;
    s->phi_sum[2] = s->phi_sum[2] + phz;
    s->n_since = s->n_since + 1u;
    p->dt_c = s->dt_since + dt;
    s->dt_since = p->dt_c;
}

void acs_renormalize(acs_state *restrict s, const float qp[restrict 4])
{
    const float k = 1.5f - 0.5f * (((qp[0] * qp[0] + qp[1] * qp[1]) + qp[2] * qp[2]) + qp[3] * qp[3]);
    s->q[0] = qp[0] * k;
    s->q[1] = qp[1] * k;
    s->q[2] = qp[2] * k;
    s->q[3] = qp[3] * k;
}

void acs_interval_mean(const acs_state *restrict s, float am[restrict 3], float *restrict mm)
{
    const float *ph = s->phi, *sa = s->acc_sum, *sx = s->acc_x;
    const float inv_n = 1.0f / (float)s->n_since;
    am[0] = (sa[0] + (sx[0] - (ph[1] * sa[2] - ph[2] * sa[1]))) * inv_n;
    am[1] = (sa[1] + (sx[1] - (ph[2] * sa[0] - ph[0] * sa[2]))) * inv_n;
    am[2] = (sa[2] + (sx[2] - (ph[0] * sa[1] - ph[1] * sa[0]))) * inv_n;
    if (mm) { /* m_bar - (phi - S_phi / n) x m_bar, m_bar = S_m / n (propagate.py) */
        const float b0 = s->mag_sum[0] * inv_n, b1 = s->mag_sum[1] * inv_n, b2 = s->mag_sum[2] * inv_n;
        const float d0 = ph[0] - s->phi_sum[0] * inv_n, d1 = ph[1] - s->phi_sum[1] * inv_n,
                    d2 = ph[2] - s->phi_sum[2] * inv_n;
        mm[0] = b0 - (d1 * b2 - d2 * b1);
        mm[1] = b1 - (d2 * b0 - d0 * b2);
        mm[2] = b2 - (d0 * b1 - d1 * b0);
    }
}

void acs_interval_clear(acs_state *s)
{
    int i;
    s->n_since = 0;
    s->dt_since = 0.0f;
    s->rest_acc = 0.0f;
    for (i = 0; i < 3; ++i) {
        s->phi[i] = 0.0f;
        s->acc_sum[i] = 0.0f;
        s->acc_x[i] = 0.0f;
        s->mag_sum[i] = 0.0f;
        s->phi_sum[i] = 0.0f;
    }
}
