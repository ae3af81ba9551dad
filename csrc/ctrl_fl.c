/* ctrl_fl.c -- tau_fl, the feedback-linearisation tracking controller,
 * eqs. (9)-(11).  Valid while g_z1 + g_z2 != 0, i.e. |q2| < arccos(theta4/
 * theta3) (eq. 14); the safety limits keep q2 inside that region. */
#include "furuta.h"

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
