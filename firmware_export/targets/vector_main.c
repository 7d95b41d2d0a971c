/*
 * vector_main.c - runs the exported filter over a recorded test vector on a target.
 *
 * Default build: prints every output quaternion as four float32 bit patterns in hex
 * (one line per sample) through semihosting, for bit comparison with the host build.
 * -DACS_COUNT: starts aligned at the vector's q0 (with ACS_VEC_ALIGN: with alignment),
 * calls acs_marker_begin()/_end() around each update and prints nothing (for instruction
 * counting in QEMU). Settings: the exported defaults, use_mag = ACS_VEC_USE_MAG and, if
 * defined, correct_every = ACS_VEC_CORRECT_EVERY.
 */
#include <stdint.h>
#include <string.h>

#include "acs_filter.h"
#include "semihost.h"
#include "vector_data.h" /* ACS_VEC_N, ACS_VEC_USE_MAG, acs_vec[ACS_VEC_N * 11], acs_vec_q0[4] */

#if defined(ACS_COUNT) && !defined(ACS_VEC_ALIGN)
#define START_ALIGNED 1
#else
#define START_ALIGNED 0
#endif

/* noinline, noclone and distinct bodies (an assembler comment each), so that neither
 * inlining nor identical-code folding (-flto) merges or removes the two markers */
void acs_marker_begin(void) __attribute__((noinline, noclone, used));
void acs_marker_end(void) __attribute__((noinline, noclone, used));
void acs_marker_begin(void)
{
    __asm__ volatile("@ acs_marker_begin" ::: "memory");
}
void acs_marker_end(void)
{
    __asm__ volatile("@ acs_marker_end" ::: "memory");
}

static float word(unsigned long i)
{
    float f;
    uint32_t u = acs_vec[i];
    memcpy(&f, &u, sizeof f);
    return f;
}

#ifndef ACS_COUNT
static void hex8(uint32_t u, char *out)
{
    static const char digits[] = "0123456789abcdef";
    int i;
    for (i = 7; i >= 0; --i) {
        out[i] = digits[u & 0xFu];
        u >>= 4;
    }
}
#endif

int main(void)
{
    static acs_state s;
    acs_settings cfg;
    unsigned long k;
    float g[3], a[3], m[3], q[4];
    char line[40];
    int i;

    acs_settings_default(&cfg);
    cfg.use_mag = ACS_VEC_USE_MAG;
#ifdef ACS_VEC_CORRECT_EVERY
    cfg.correct_every = ACS_VEC_CORRECT_EVERY;
#endif
#if START_ALIGNED
    acs_init_q(&s, acs_vec_q0, &cfg);
#else
    (void)acs_vec_q0;
    acs_init(&s, &cfg);
#endif
    for (k = 0; k < ACS_VEC_N; ++k) {
        const unsigned long b = 11 * k;
        for (i = 0; i < 3; ++i) {
            g[i] = word(b + i);
            a[i] = word(b + 3 + i);
            m[i] = word(b + 6 + i);
        }
#ifdef ACS_COUNT
        acs_marker_begin();
        acs_update(&s, g, a, m, word(b + 9), word(b + 10));
        acs_marker_end();
#else
        acs_update(&s, g, a, m, word(b + 9), word(b + 10));
        acs_get_quat(&s, q);
        for (i = 0; i < 4; ++i) {
            uint32_t u;
            memcpy(&u, &q[i], sizeof u);
            hex8(u, line + 9 * i);
            line[9 * i + 8] = i < 3 ? ' ' : '\n';
        }
        line[36] = '\0';
        sh_write0(line);
#endif
    }
    (void)q;
    (void)line;
    return 0;
}
