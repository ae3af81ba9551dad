/* plant.c -- the simulated Furuta pendulum: the model of model.c integrated
 * by fixed-step RK4, torque held over the control period (zero-order hold)
 * and saturated, encoders quantised.  Knows nothing of clocks or I/O. */
#include <math.h>

#include "furuta.h"
#include "plant_internal.h"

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

/* dx/dt for x = [q1 q2 dq1 dq2] with s, c = sin q2, cos q2 */
static void deriv(const fr_plant *pl, const double x[4], double s, double c, double tau,
                  double dx[4])
{
    fr_plant_deriv_arm(pl, x, s, c, tau, dx);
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
    tau = fr_plant_clamp_tau(tau, pl->p.tau_max_nm);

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
        fr_plant_rotate(s, c, xt[1] - x[1], &st, &ct);
        deriv(pl, xt, st, ct, tau, k2);
        for (int i = 0; i < 4; i++)
            xt[i] = x[i] + h2 * k2[i];
        fr_plant_rotate(s, c, xt[1] - x[1], &st, &ct);
        deriv(pl, xt, st, ct, tau, k3);
        for (int i = 0; i < 4; i++)
            xt[i] = x[i] + h * k3[i];
        fr_plant_rotate(s, c, xt[1] - x[1], &st, &ct);
        deriv(pl, xt, st, ct, tau, k4);
        double q2 = x[1];
        for (int i = 0; i < 4; i++)
            x[i] += h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        fr_plant_rotate(s, c, x[1] - q2, &st, &ct);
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
