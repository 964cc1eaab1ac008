/* Latency of rajs_policy_forward: median of N timed calls (default 10000) on a plausible input. */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "rajs_policy.h"

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    long i, n = argc > 1 ? atol(argv[1]) : 10000;
    double *t;
    float in[RAJS_POLICY_IN_DIM] = {0}, out[RAJS_POLICY_OUT_DIM];
    volatile float sink = 0.0f;
    if (n < 1) {
        return 2;
    }
    t = malloc(sizeof(double) * (size_t)n);
    if (!t) {
        return 2;
    }
    in[1] = 1000.0f;
    for (i = 0; i < n; ++i) {
        double t0 = now_s();
        in[0] = (float)(i % 100);
        (void)rajs_policy_forward(in, out);
        t[i] = now_s() - t0;
        sink += out[0];
    }
    qsort(t, (size_t)n, sizeof(double), cmp);
    printf("rajs_policy_forward: median %.3f us, min %.3f us over %ld calls\n", t[n / 2] * 1e6, t[0] * 1e6, n);
    free(t);
    return 0;
}
