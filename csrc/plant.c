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

/* dx/dt for x = [q1 q2 dq1 dq2]: the arm gets tau + disturbance, the
 * pendulum only its disturbance (u = [tau 0]^T in eq. 1). */
static void deriv(const fr_plant *pl, const double x[4], double tau,
                  double dx[4])
{
    double ddq_arm[2];
    fr_model_accel(&pl->p.model, x, x + 2, tau + pl->dist_tau[0], ddq_arm);
    dx[0] = x[2];
    dx[1] = x[3];
    dx[2] = ddq_arm[0];
    dx[3] = ddq_arm[1];
    if (pl->dist_tau[1] != 0.0) {
        /* a torque on the pendulum joint: M^-1 [0 d]^T = d [-M12, M11]/det */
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
    double h = T / n;
    double *x = pl->x;
    for (int s = 0; s < n; s++) {
        double k1[4], k2[4], k3[4], k4[4], xt[4];
        deriv(pl, x, tau, k1);
        for (int i = 0; i < 4; i++)
            xt[i] = x[i] + 0.5 * h * k1[i];
        deriv(pl, xt, tau, k2);
        for (int i = 0; i < 4; i++)
            xt[i] = x[i] + 0.5 * h * k2[i];
        deriv(pl, xt, tau, k3);
        for (int i = 0; i < 4; i++)
            xt[i] = x[i] + h * k3[i];
        deriv(pl, xt, tau, k4);
        for (int i = 0; i < 4; i++)
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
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
