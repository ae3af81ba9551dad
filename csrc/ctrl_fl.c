/* ctrl_fl.c -- tau_fl, the feedback-linearisation tracking controller,
 * eqs. (9)-(11).  Valid while g_z1 + g_z2 != 0, i.e. |q2| < arccos(theta4/
 * theta3) (eq. 14); the safety limits keep q2 inside that region. */
#include "controller.h"

double fr_fl_step(const fr_params *p, const fr_fl_gains *g,
                  const fr_ctrl_in *in, double *y)
{
    double fz[2], gz[2];
    fr_model_fz_gz(p, in->q, in->dq, fz, gz);

    double e1 = in->qd1 - in->q[0];
    double e2 = 0.0 - in->q[1];          /* q_d2 = 0: pendulum upright */
    double de1 = in->dqd1 - in->dq[0];
    double de2 = 0.0 - in->dq[1];

    double yy = g->delta1 * e1 + g->delta2 * e2 + de1 + de2;      /* (9) */
    if (y)
        *y = yy;
    double num = -g->delta1 * de1 - g->delta2 * de2 - in->ddqd1 + fz[0] +
                 fz[1] - g->kp * yy;
    return num / (-(gz[0] + gz[1]));                               /* (11) */
}

/* ---- the kind's operations (controller.h) ---- */
static int fl_check(const fr_ctrl_params *c)
{
    return fr_all_finite(&c->fl.kp, 1) && fr_all_finite(&c->fl.delta1, 1) &&
                   fr_all_finite(&c->fl.delta2, 1)
               ? FR_OK
               : FR_EINVAL;
}

static double fl_step(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                      const fr_ctrl_in *in, double *y)
{
    (void)s;
    return fr_fl_step(p, &c->fl, in, y);
}

static const fr_ctrl_ops fl_ops = {FR_CTRL_FL, 0, fl_check, NULL, fl_step};
FR_CTRL_REGISTER(fl_ops);
