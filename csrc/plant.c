/* plant.c -- the simulated Furuta pendulum: the model of model.c integrated
 * by fixed-step RK4, torque held over the control period (zero-order hold)
 * and saturated, encoders quantised.  Knows nothing of clocks or I/O. */
#include <math.h>

#include "furuta.h"

static const double FR_2PI = 6.28318530717958647692;

int fr_plant_init(fr_plant *pl, const fr_plant_params *p)
{
    if (p->substeps < 1 || p->counts_per_rev < 0 || !(p->tau_max_nm > 0.0))
        return FR_EINVAL;
    for (int i = 0; i < 4; i++)
        if (!isfinite(p->x0[i]))
            return FR_EINVAL;
    pl->p = *p;
    for (int i = 0; i < 4; i++)
        pl->x[i] = p->x0[i];
    pl->t = 0.0;
    pl->dist_tau[0] = pl->dist_tau[1] = 0.0;
    return FR_OK;
}

/* sin and cos of q + d from those of q, for the small steps of one RK4
 * substep.  For |d| <= 0.005 rad the Taylor series to d^5 and d^6 (the
 * first terms left out, d^7/7! and d^8/8!, are below 3e-18 of sin d and
 * 1e-23): multiplications only, a short dependency chain.  Larger steps
 * (a pendulum beyond 50-100 rad/s at 10 substeps per ms) take libm's. */
static inline void rotate(double s, double c, double d, double *so, double *co)
{
    double sd, cd;
    if (fabs(d) > 0.005) {
        sd = sin(d);
        cd = cos(d);
    } else {
        double d2 = d * d;
        sd = d * (1.0 + d2 * (-1.0 / 6 + d2 * (1.0 / 120)));
        cd = 1.0 + d2 * (-0.5 + d2 * (1.0 / 24 + d2 * (-1.0 / 720)));
    }
    *so = s * cd + c * sd;
    *co = c * cd - s * sd;
}

/* dx/dt for x = [q1 q2 dq1 dq2] with s, c = sin q2, cos q2 */
static void deriv(const fr_plant *pl, const double x[4], double s, double c, double tau,
                  double dx[4])
{
    double fz[2], gz[2];
    fr_model_fz_gz_sc(&pl->p.model, s, c, x + 2, fz, gz);
    double u = tau + pl->dist_tau[0];
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = fz[0] + gz[0] * u;
    dx[3] = fz[1] + gz[1] * u;
    if (pl->dist_tau[1] != 0.0) {
        /* a torque on the pendulum joint: M^-1 [0 d]^T = d [-M12, M11]/det
         * (test pushes only: M from model.c, sin and cos again) */
        double M[4];
        fr_model_M(&pl->p.model, x, M);
        double inv_det = 1.0 / (M[0] * M[3] - M[1] * M[2]);
        dx[2] += -M[1] * inv_det * pl->dist_tau[1];
        dx[3] += M[0] * inv_det * pl->dist_tau[1];
    }
}

void fr_plant_step(fr_plant *pl, double tau, double T)
{
    double tm = pl->p.tau_max_nm;
    if (tau > tm)
        tau = tm;
    else if (tau < -tm)
        tau = -tm;
    else if (!(tau == tau))
        tau = 0.0; /* the amplifier cannot output NaN */

    int n = pl->p.substeps;
    double h = T / n, h2 = 0.5 * h, h6 = h / 6.0;
    double *x = pl->x;
    /* sin and cos of q2 once per tick; within it, each stage's from the
     * substep's start by the angle-addition formulas (it saves 39 of 40
     * sincos per tick; the tests hold the plant to numpy's RK4) */
    double s = sin(x[1]), c = cos(x[1]);
    for (int k = 0; k < n; k++) {
        double k1[4], k2[4], k3[4], k4[4], xt[4], st, ct;
        deriv(pl, x, s, c, tau, k1);
        for (int i = 0; i < 4; i++)
            xt[i] = x[i] + h2 * k1[i];
        rotate(s, c, xt[1] - x[1], &st, &ct);
        deriv(pl, xt, st, ct, tau, k2);
        for (int i = 0; i < 4; i++)
            xt[i] = x[i] + h2 * k2[i];
        rotate(s, c, xt[1] - x[1], &st, &ct);
        deriv(pl, xt, st, ct, tau, k3);
        for (int i = 0; i < 4; i++)
            xt[i] = x[i] + h * k3[i];
        rotate(s, c, xt[1] - x[1], &st, &ct);
        deriv(pl, xt, st, ct, tau, k4);
        double q2 = x[1];
        for (int i = 0; i < 4; i++)
            x[i] += h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        rotate(s, c, x[1] - q2, &st, &ct);
        s = st;
        c = ct;
    }
    pl->t += T;
}

double fr_quantize(double q, int counts_per_rev)
{
    if (counts_per_rev <= 0)
        return q;
    double d = FR_2PI / counts_per_rev;
    return d * floor(q / d + 0.5);
}

void fr_plant_measure(const fr_plant *pl, double q_m[2])
{
    q_m[0] = fr_quantize(pl->x[0], pl->p.counts_per_rev);
    q_m[1] = fr_quantize(pl->x[1], pl->p.counts_per_rev);
}
