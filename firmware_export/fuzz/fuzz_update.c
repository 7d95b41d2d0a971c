/*
 * fuzz_update.c - libFuzzer harness: any sequence of inputs keeps the filter's quaternion
 * finite and unit, and roll/pitch/yaw finite; a sample with a NaN/Inf input leaves the
 * state exactly as it was, except the correction clock (the NaN rule, acs_inputs.h).
 *
 * Input bytes: 1 flag byte (bit 0: use the magnetometer, bit 1: start from q0 = the next
 * 16 bytes, bit 2: keep NaN/Inf inputs, else they are replaced by 0; bits 3-7: correct_every
 * - 1), then samples of 11 float32 (gyr[3] acc[3] mag[3] temp dt), used as is, from
 * denormals to +-3.4e38.
 *
 * Build:  clang -std=c99 -O1 -g -fsanitize=fuzzer,address,undefined -ffp-contract=off \
 *           -I <export dir> fuzz_update.c <export dir>/acs_*.c -lm
 * Run:    ./fuzz_update -max_total_time=20
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "acs_filter.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static float read_float(const uint8_t *p, int keep_nonfinite)
{
    float f;
    memcpy(&f, p, sizeof f);
    return (keep_nonfinite || isfinite(f)) ? f : 0.0f;
}

static void check(const acs_state *s)
{
    float q[4], rpy[3];
    double n2;
    int i;
    acs_get_quat(s, q);
    acs_get_rpy(s, rpy);
    n2 = 0.0;
    for (i = 0; i < 4; ++i) {
        if (!isfinite(q[i])) {
            abort();
        }
        n2 += (double)q[i] * (double)q[i];
    }
    if (fabs(sqrt(n2) - 1.0) > 1e-5) {
        abort();
    }
    for (i = 0; i < 3; ++i) {
        if (!isfinite(rpy[i])) {
            abort();
        }
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    acs_state s;
    acs_settings cfg;
    size_t off = 1;
    int flags, keep;
    if (size < 1) {
        return 0;
    }
    flags = data[0];
    keep = (flags & 4) != 0;
    acs_settings_default(&cfg);
    cfg.use_mag = flags & 1;
    cfg.correct_every = 1u + ((unsigned)flags >> 3);
    if ((flags & 2) && size >= 17) {
        float q0[4];
        int i;
        for (i = 0; i < 4; ++i) {
            q0[i] = read_float(data + 1 + 4 * i, 0);
        }
        acs_init_q(&s, q0, &cfg);
        off = 17;
    } else {
        acs_init(&s, &cfg);
    }
    check(&s);
    while (off + 44 <= size) {
        float v[11];
        int i, finite = 1;
        for (i = 0; i < 11; ++i) {
            v[i] = read_float(data + off + 4 * i, keep);
            if (!isfinite(v[i])) {
                finite = 0; /* a missing sample (mag counts whenever given) */
            }
        }
        if (finite) {
            acs_update(&s, v, v + 3, v + 6, v[9], v[10]);
        } else { /* held: the state after equals the state before, but for the clock */
            acs_state before;
            memcpy(&before, &s, sizeof s); /* bytes, padding included */
            acs_update(&s, v, v + 3, v + 6, v[9], v[10]);
            before.phase = s.phase;
            if (memcmp(&before, &s, sizeof s) != 0) {
                abort();
            }
        }
        check(&s);
        off += 44;
    }
    return 0;
}
