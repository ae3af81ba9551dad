/* ctrl_armpd.c -- a plain arm PD for identification experiments with the
 * pendulum hanging: tau = kp (q_d1 - q1) + kd (dq_d1 - dq1).  The pendulum
 * is left to swing; the excitation is the reference (FR_REF_MULTISINE).
 * No model is used, so a wrong model cannot bias the excitation. */
#include "furuta.h"

double fr_armpd_step(const fr_armpd_gains *g, const fr_ctrl_in *in)
{
    return g->kp * (in->qd1 - in->q[0]) + g->kd * (in->dqd1 - in->dq[0]);
}
