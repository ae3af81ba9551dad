/* plant_internal.h -- the arithmetic of one RK4 stage of the simulated
 * plant, shared by plant.c (fr_plant_step, one plant) and batch.c (several
 * lanes side by side), so that both do exactly the same operations in the
 * same order (tests/study/test_sweep.py holds them equal bit for bit).
 * Private to the C core; RT (no allocation, no lock). */
#ifndef FURUTA_PLANT_INTERNAL_H
#define FURUTA_PLANT_INTERNAL_H

#include <math.h>

#include "furuta.h"

/* sin and cos of q + d from those of q, for the small steps of one RK4
 * substep.  For |d| <= 0.005 rad the Taylor series to d^5 and d^6 (the
 * first terms left out, d^7/7! and d^8/8!, are below 3e-18 of sin d and
 * 1e-23): multiplications only, a short dependency chain.  Up to 0.1 rad
 * the series to d^9 and d^10 (left out: d^11/11! < 3e-18 of sin d, d^12/12!
 * < 3e-21): within 0.52 ulp of sin and cos, equal to glibc's in all but
 * 0.2 % of arguments (there one ulp apart).  That is a pendulum up to
 * 100 rad/s at one RK4 substep per 1 ms tick (the environments', where
 * sincos was a fifth of a swinging tick), 1000 rad/s at 10.  Larger steps
 * take libm's. */
static inline void fr_plant_rotate(double s, double c, double d, double *so, double *co)
{
    double sd, cd, a = fabs(d);
    if (a <= 0.005) {
        double d2 = d * d;
        sd = d * (1.0 + d2 * (-1.0 / 6 + d2 * (1.0 / 120)));
        cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24 + d2 * (-1.0 / 720)));
    } else if (a <= 0.1) {
        double d2 = d * d;
        sd = d + d * d2 * (-1.0 / 6 + d2 * (1.0 / 120 + d2 * (-1.0 / 5040 + d2 * (1.0 / 362880))));
        cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24 + d2 * (-1.0 / 720 + d2 * (1.0 / 40320 +
                                                        d2 * (-1.0 / 3628800)))));
    } else {
        sd = sin(d);
        cd = cos(d);
    }
    *so = s * cd + c * sd;
    *co = c * cd - s * sd;
}

/* dx/dt for x = [q1 q2 dq1 dq2] with s, c = sin q2, cos q2, under the arm
 * torque tau plus the arm's external push (the pendulum's push is plant.c's) */
static inline void fr_plant_deriv_arm(const fr_plant *pl, const double x[4], double s,
                                      double c, double tau, double dx[4])
{
    double fz[2], gz[2];
    fr_model_fz_gz_sc(&pl->p.model, s, c, x + 2, fz, gz);
    double u = tau + pl->dist_tau[0];
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = fz[0] + gz[0] * u;
    dx[3] = fz[1] + gz[1] * u;
}

/* the amplifier: saturation at +-tm, and it cannot output NaN */
static inline double fr_plant_clamp_tau(double tau, double tm)
{
    if (tau > tm)
        tau = tm;
    else if (tau < -tm)
        tau = -tm;
    else if (!(tau == tau))
        tau = 0.0;
    return tau;
}

#endif
