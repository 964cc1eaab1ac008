/* Board self-test: run every exported test vector through rajs_policy_forward and compare the float32
 * bits and return code with the golden reference's. Exit status 0 only if all match. */
#include <stdio.h>
#include <stdint.h>
#include <string.h>
#include RAJS_PREFIX_H
#include RAJS_TESTVEC_H

static float from_bits(uint32_t u)
{
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

int main(void)
{
    long r, mismatches = 0;
    int j;
    for (r = 0; r < RAJS_POLICY_TV_COUNT; ++r) {
        float in[RAJS_POLICY_IN_DIM], out[RAJS_POLICY_OUT_DIM];
        int rc;
        for (j = 0; j < RAJS_POLICY_IN_DIM; ++j) {
            in[j] = from_bits(rajs_policy_tv_in[r * RAJS_POLICY_IN_DIM + j]);
        }
        rc = rajs_policy_forward(in, out);
        for (j = 0; j < RAJS_POLICY_OUT_DIM; ++j) {
            uint32_t got;
            memcpy(&got, &out[j], sizeof got);
            if (got != rajs_policy_tv_out[r * RAJS_POLICY_OUT_DIM + j] || rc != rajs_policy_tv_rc[r]) {
                if (mismatches < 10) {
                    printf("vector %ld output %d: got 0x%08lx rc %d, expected 0x%08lx rc %d\n", r, j,
                           (unsigned long)got, rc, (unsigned long)rajs_policy_tv_out[r * RAJS_POLICY_OUT_DIM + j],
                           rajs_policy_tv_rc[r]);
                }
                ++mismatches;
            }
        }
    }
    printf("rajs selftest: %ld vectors, %ld mismatching outputs\n", (long)RAJS_POLICY_TV_COUNT, mismatches);
    return mismatches == 0 ? 0 : 1;
}
