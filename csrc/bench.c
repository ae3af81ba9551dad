/* bench.c -- tight C loops for tools/bench_core.py: the cost of one
 * controller step and of one plant tick without the cffi call overhead.
 * Setup-side only (never called by the loop). */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <math.h>
#include <time.h>

#include "bench.h"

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

double fr_bench_vel(const fr_vel_params *p, const fr_params *model, double T,
                    uint64_t n, double *sink)
{
    fr_vel_state s;
    if (fr_vel_init(&s, p, T) != FR_OK)
        return NAN;
    /* a sine through a 1000-count encoder, precomputed outside the timing */
    enum { NQ = 1024 };
    double qs[NQ][2];
    const double d = 2.0 * 3.14159265358979323846 / 1000.0;
    for (int i = 0; i < NQ; i++) {
        double t = (double)i * T;
        qs[i][0] = d * floor(sin(2.5 * t) / d + 0.5);
        qs[i][1] = d * floor(0.1 * sin(5.0 * t) / d + 0.5);
    }
    double dq[2] = {0.0, 0.0}, qf[2], acc = 0.0;
    double t0 = now_ns();
    for (uint64_t i = 0; i < n; i++) {
        fr_vel_model_input(&s, model, 0.01 * dq[1]);
        fr_vel_step_q(&s, qs[i & (NQ - 1)], 1, dq, qf);
        acc += dq[0] + qf[1];
    }
    double dt = now_ns() - t0;
    *sink = acc;
    return dt / (double)n;
}

double fr_bench_swingup(const fr_params *p, const fr_swingup_params *s,
                        const double q[2], const double dq[2], uint64_t n,
                        double *sink)
{
    double x[2] = {q[0], q[1]}, w[2] = {dq[0], dq[1]}, acc = 0.0, v;
    fr_swingup_state st = {0};
    fr_swingup_reset(&st);
    double t0 = now_ns();
    for (uint64_t i = 0; i < n; i++) {
        /* a triangle of 1 rad in 1 mrad steps: the energy estimate's
         * approaches and turning points, and no hoisting */
        uint64_t k = i & 2047;
        x[1] = q[1] + 1e-3 * (double)(k < 1024 ? k : 2047 - k);
        w[1] = k < 1024 ? dq[1] : -dq[1];
        acc += fr_swingup_step(p, s, &st, FR_SU_PUMP, x, w, &v);
    }
    double dt = now_ns() - t0;
    *sink = acc;
    return dt / (double)n;
}
