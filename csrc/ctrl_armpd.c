/* ctrl_armpd.c -- a plain arm PD for identification experiments with the
 * pendulum hanging: tau = kp (q_d1 - q1) + kd (dq_d1 - dq1).  The pendulum
 * is left to swing; the excitation is the reference (FR_REF_MULTISINE).
 * No model is used, so a wrong model cannot bias the excitation. */
#include "controller.h"

double fr_armpd_step(const fr_armpd_gains *g, const fr_ctrl_in *in)
{
    return g->kp * (in->qd1 - in->q[0]) + g->kd * (in->dqd1 - in->dq[0]);
}

/* ---- the kind's operations (controller.h): a "hanging" kind ---- */
static int armpd_check(const fr_ctrl_params *c)
{
    return fr_all_finite(&c->armpd.kp, 1) && fr_all_finite(&c->armpd.kd, 1) &&
                   c->armpd.kp >= 0.0 && c->armpd.kd >= 0.0
               ? FR_OK
               : FR_EINVAL;
}

static double armpd_step(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                         const fr_ctrl_in *in, double *y)
{
    (void)p, (void)s, (void)y;
    return fr_armpd_step(&c->armpd, in);
}

static const fr_ctrl_ops armpd_ops = {FR_CTRL_ARMPD, 1, armpd_check, NULL, armpd_step};
FR_CTRL_REGISTER(armpd_ops);
