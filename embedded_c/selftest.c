/* Board self-test: first check that the FPU computes IEEE-754 float32 as the golden reference does
 * (subnormals kept, not flushed to zero on results or inputs; round to nearest even), then run every
 * exported test vector through rajs_policy_forward and compare the float32 bits and return code with
 * the golden reference's. Exit status 0 only if all match: a board with flush-to-zero, denormals-are-zero
 * or another rounding mode fails here instead of flying different bits.
 *
 * -DRAJS_SELFTEST_SET_FTZ turns flush-to-zero on first (aarch64 FPCR.FZ, x86 MXCSR FTZ|DAZ): only the
 * project's tests use it, to show that the check catches that mode. */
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

static uint32_t to_bits(float f)
{
    uint32_t u;
    memcpy(&u, &f, sizeof u);
    return u;
}

#if defined(RAJS_SELFTEST_SET_FTZ)
static void set_ftz(void)
{
#if defined(__aarch64__)
    unsigned long fpcr;
    __asm__ volatile("mrs %0, fpcr" : "=r"(fpcr));
    fpcr |= 1ul << 24;                                   /* FZ */
    __asm__ volatile("msr fpcr, %0" : : "r"(fpcr));
#elif defined(__x86_64__) || defined(__i386__)
    unsigned int csr;
    __asm__ volatile("stmxcsr %0" : "=m"(csr));
    csr |= 0x8040u;                                      /* FTZ | DAZ */
    __asm__ volatile("ldmxcsr %0" : : "m"(csr));
#else
#error "RAJS_SELFTEST_SET_FTZ: no flush-to-zero switch known for this target"
#endif
}
#endif

/* FPU mode vectors: each result depends on subnormal handling or on the rounding mode. volatile keeps
 * the compiler from folding them at build time (the point is what the board's FPU does). */
static int fpu_check(void)
{
    static const struct { uint32_t a, b, want; char op; const char *what; } v[] = {
        {0x00800000u, 0x3f000000u, 0x00400000u, '*', "2^-126 * 0.5 = 2^-127 (a subnormal result; 0 under flush-to-zero)"},
        {0x00000001u, 0x00000001u, 0x00000002u, '+', "2^-149 + 2^-149 = 2^-148 (subnormal inputs; 0 under denormals-are-zero)"},
        {0x00000800u, 0x71800000u, 0x2c800000u, '*', "2^-138 * 2^100 = 2^-38 (a subnormal input scaled up)"},
        {0x3f800000u, 0x33800000u, 0x3f800000u, '+', "1 + 2^-24 = 1 (round to nearest, ties to even)"},
        {0x3f800000u, 0x33800001u, 0x3f800001u, '+', "1 + (2^-24 + ulp) = 1 + 2^-23 (round to nearest)"},
        {0x00800001u, 0x00800000u, 0x00000001u, '-', "(2^-126 + 2^-149) - 2^-126 = 2^-149 (gradual underflow)"},
    };
    int k, bad = 0;
    for (k = 0; k < (int)(sizeof v / sizeof v[0]); ++k) {
        volatile float a = from_bits(v[k].a), b = from_bits(v[k].b);
        float r = v[k].op == '*' ? a * b : (v[k].op == '+' ? a + b : a - b);
        if (to_bits(r) != v[k].want) {
            printf("FPU check failed: %s: got 0x%08lx, expected 0x%08lx\n", v[k].what, (unsigned long)to_bits(r),
                   (unsigned long)v[k].want);
            ++bad;
        }
    }
    return bad;
}

int main(void)
{
    long r, mismatches = 0;
    int j, fpu_bad;
#if defined(RAJS_SELFTEST_SET_FTZ)
    set_ftz();
#endif
    fpu_bad = fpu_check();
    if (fpu_bad) {
        printf("rajs selftest: FPU is not in IEEE-754 mode (%d of 6 mode vectors wrong): flush-to-zero, "
               "denormals-are-zero or a rounding mode other than nearest-even; the policy would not compute "
               "the verified bits\n", fpu_bad);
        return 1;
    }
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
