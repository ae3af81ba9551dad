/*
 * bench.h -- the contract of bench.c: the C core's figures for
 * tools/bench_core.py (setup side).
 *
 * Between FR_CDEF_BEGIN and FR_CDEF_END this is also a cffi cdef
 * (furuta_rt/_build.py): plain declarations only.
 */
#ifndef FURUTA_BENCH_H
#define FURUTA_BENCH_H

#include "furuta.h"

/* FR_CDEF_BEGIN */

/* ---- benchmarks (bench.c), for tools/bench_core.py ---------------------------
 * ns per call of n calls in a tight C loop.                         setup */
double fr_bench_ctrl(const fr_params *p, const fr_ctrl_params *c,
                     const fr_ctrl_in *in, uint64_t n, double *sink);
double fr_bench_plant(fr_plant *pl, double tau, double T, uint64_t n);
/* ns per velocity estimate (both joints, with fr_vel_model_input as the
 * tick calls it) of n estimates on a moving, quantised position.    setup */
double fr_bench_vel(const fr_vel_params *p, const fr_params *model, double T,
                    uint64_t n, double *sink);
double fr_bench_swingup(const fr_params *p, const fr_swingup_params *s,
                        const double q[2], const double dq[2], uint64_t n,
                        double *sink);

/* FR_CDEF_END */

#endif /* FURUTA_BENCH_H */
