/* bench.c -- tight C loops for tools/bench_core.py: the cost of one
 * controller step and of one plant tick without the cffi call overhead.
 * Setup-side only (never called by the loop). */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <time.h>

#include "furuta.h"

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e9 * (double)ts.tv_sec + (double)ts.tv_nsec;
}

double fr_bench_ctrl(const fr_params *p, const fr_ctrl_params *c,
                     const fr_ctrl_in *in, uint64_t n, double *sink)
{
    fr_ctrl_state s;
    fr_ctrl_reset(c, &s, 1e-3);
    fr_ctrl_in x = *in;
    double acc = 0.0, y;
    double t0 = now_ns();
    for (uint64_t i = 0; i < n; i++) {
        x.q[1] = in->q[1] + 1e-9 * (double)(i & 1023); /* defeat hoisting */
        acc += fr_ctrl_step(p, c, &s, &x, &y);
    }
    double dt = now_ns() - t0;
    *sink = acc;
    return dt / (double)n;
}

double fr_bench_plant(fr_plant *pl, double tau, double T, uint64_t n)
{
    double t0 = now_ns();
    for (uint64_t i = 0; i < n; i++)
        fr_plant_step(pl, (i & 1) ? tau : -tau, T);
    return (now_ns() - t0) / (double)n;
}

double fr_bench_swingup(const fr_params *p, const fr_swingup_params *s,
                        const double q[2], const double dq[2], uint64_t n,
                        double *sink)
{
    double x[2] = {q[0], q[1]}, w[2] = {dq[0], dq[1]}, acc = 0.0, v;
    fr_swingup_state st;
    fr_swingup_reset(&st);
    double t0 = now_ns();
    for (uint64_t i = 0; i < n; i++) {
        x[1] = q[1] + 1e-9 * (double)(i & 1023); /* defeat hoisting */
        w[1] = (i & 64) ? dq[1] : -dq[1];        /* turning points too */
        acc += fr_swingup_step(p, s, &st, FR_SU_PUMP, x, w, &v);
    }
    double dt = now_ns() - t0;
    *sink = acc;
    return dt / (double)n;
}
