/*
 * size_main.c - the smallest program that uses the whole filter API (for flash/RAM
 * figures of a linked image): inputs come from volatile memory so nothing folds away.
 */
#include "acs_filter.h"

volatile float acs_in[11];
volatile float acs_out[7];

int main(void)
{
    static acs_state s;
    float g[3], a[3], m[3], q[4], rpy[3];
    int i, k;
    acs_init(&s, 0); /* the exported default settings */
    for (k = 0; k < 4; ++k) {
        for (i = 0; i < 3; ++i) {
            g[i] = acs_in[i];
            a[i] = acs_in[3 + i];
            m[i] = acs_in[6 + i];
        }
        acs_update(&s, g, a, m, acs_in[9], acs_in[10]);
    }
    acs_get_quat(&s, q);
    acs_get_rpy(&s, rpy);
    for (i = 0; i < 4; ++i) {
        acs_out[i] = q[i];
    }
    for (i = 0; i < 3; ++i) {
        acs_out[4 + i] = rpy[i];
    }
    return 0;
}
