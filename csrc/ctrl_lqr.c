/* ctrl_lqr.c -- the discrete LQR around upright with the arm's reference
 * feedforward: tau = -K e + u_ff (furuta.h).  K is designed at
 * configuration (furuta_rt/controllers/lqr.py); this is the tick's part. */
#include <math.h>

#include "controller.h"

double fr_lqr_step(const fr_params *p, const fr_lqr_gains *g,
                   const fr_ctrl_in *in)
{
    double e0 = in->q[0] - in->qd1, e1 = in->q[1] - g->xr[0] * in->ddqd1;
    double e2 = in->dq[0] - in->dqd1, e3 = in->dq[1] - g->xr[1] * in->dqd1;
    double ff = g->ff[0] * in->ddqd1 + g->ff[1] * in->dqd1;
    if (g->ff[2] != 0.0)
        ff += g->ff[2] * tanh(p->beta * in->dqd1);
    return ff - (g->K[0] * e0 + g->K[1] * e1 + g->K[2] * e2 + g->K[3] * e3);
}

/* ---- the kind's operations (controller.h) ---- */
static int lqr_check(const fr_ctrl_params *c)
{
    const fr_lqr_gains *g = &c->lqr;
    return fr_all_finite(g->K, 4) && fr_all_finite(g->ff, 3) && fr_all_finite(g->xr, 2)
               ? FR_OK
               : FR_EINVAL;
}

static double lqr_step(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                       const fr_ctrl_in *in, double *y)
{
    (void)s, (void)y;
    return fr_lqr_step(p, &c->lqr, in);
}

static const fr_ctrl_ops lqr_ops = {FR_CTRL_LQR, 0, lqr_check, NULL, lqr_step};
FR_CTRL_REGISTER(lqr_ops);
