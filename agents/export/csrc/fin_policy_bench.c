/*
 * fin_policy_bench.c - host timing of an exported policy (not part of the export: the policy sources do no I/O).
 * Compiled into the host shared library beside fin_policy.c (or, with FIN_BENCH_Q8, fin_policy_q8.c).
 */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#ifdef FIN_BENCH_Q8
#include "fin_policy_q8.h"
#define FIN_BENCH_STEP fin_policy_q8_step
#define FIN_BENCH_ACT_DIM FIN_POLICY_Q8_ACT_DIM
#else
#include "fin_policy.h"
#define FIN_BENCH_STEP fin_policy_step
#define FIN_BENCH_ACT_DIM FIN_POLICY_ACT_DIM
#endif

double fin_bench_us_per_step(const float *obs, int calls);

/* Microseconds per fin_policy_step call, averaged over `calls` calls on the same observation. */
double fin_bench_us_per_step(const float *obs, int calls) {
    float action[FIN_BENCH_ACT_DIM];
    volatile float sink = 0.0f;
    struct timespec start;
    struct timespec end;
    int i;
    clock_gettime(CLOCK_MONOTONIC, &start);
    for (i = 0; i < calls; ++i) {
        FIN_BENCH_STEP(obs, action);
        sink += action[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &end);
    (void)sink;
    return ((double)(end.tv_sec - start.tv_sec) * 1e6 + (double)(end.tv_nsec - start.tv_nsec) * 1e-3) / calls;
}
