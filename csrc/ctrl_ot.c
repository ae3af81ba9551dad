/* ctrl_ot.c -- tau_ot, the output-tracking controller with friction
 * compensation, eq. (56), output Z = r* q1 + h sin q2 (eq. 55).
 *
 * Re-deriving (56) from (1) (eliminate ddq2 with the pendulum row, solve
 * Z'' for ddq1, substitute into the arm row) gives exactly the printed law
 * with theta4 in the denominator of G(q2), and N(q2) the coefficient of
 * Z''.  The paper writes theta2 there because it imposes theta2 = theta4
 * (eq. 54) to follow its ref. [41].  FR_OT_PRINTED keeps theta2 (the
 * paper's controller); FR_OT_EXACT uses theta4 (the exact linearisation). */
#include <math.h>

#include "controller.h"

#define TH(i) (p->theta[(i) - 1])

double fr_ot_g_denominator(const fr_params *p, const fr_ot_gains *g, double q2)
{
    double c = cos(q2);
    double th = g->variant == FR_OT_EXACT ? TH(4) : TH(2);
    return TH(3) * g->h * c * c - th * g->r_star;
}

double fr_ot_step(const fr_params *p, const fr_ot_gains *g,
                  const fr_ctrl_in *in)
{
    double q1 = in->q[0], q2 = in->q[1];
    double dq1 = in->dq[0], dq2 = in->dq[1];
    double s = sin(q2), c = cos(q2);
    double r = g->r_star, h = g->h, be = p->beta;

    double a = TH(1) + TH(2) * s * s;
    double G = (a * h - TH(3) * r) / fr_ot_g_denominator(p, g, q2);
    double N = (a - G * TH(3) * c * c) / r;

    double Z = r * q1 + h * s;
    double dZ = r * dq1 + h * c * dq2;
    double Zd = r * in->qd1, dZd = r * in->dqd1, ddZd = r * in->ddqd1;
    double v = ddZd + g->k1 * dZd + g->k2 * Zd - g->k3 * dq2;

    return TH(2) * G * s * c * c * dq1 * dq1 + TH(5) * G * s * c -
           G * c * TH(7) * dq2 - G * c * TH(9) * tanh(be * dq2) +
           TH(6) * dq1 + TH(8) * tanh(be * dq1) +
           (N * h - TH(3)) * s * dq2 * dq2 + TH(2) * sin(2.0 * q2) * dq1 * dq2 -
           g->k1 * N * dZ - g->k2 * N * Z + N * v;
}

/* ---- the kind's operations (controller.h) ---- */
static int ot_check(const fr_ctrl_params *c)
{
    if (c->ot.variant != FR_OT_PRINTED && c->ot.variant != FR_OT_EXACT)
        return FR_EINVAL;
    if (!(c->ot.r_star != 0.0) || !isfinite(c->ot.r_star) || !isfinite(c->ot.h) ||
        !isfinite(c->ot.k1) || !isfinite(c->ot.k2) || !isfinite(c->ot.k3))
        return FR_EINVAL;
    return FR_OK;
}

static double ot_step(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                      const fr_ctrl_in *in, double *y)
{
    (void)s, (void)y;
    return fr_ot_step(p, &c->ot, in);
}

static const fr_ctrl_ops ot_ops = {FR_CTRL_OT, 0, ot_check, NULL, ot_step};
FR_CTRL_REGISTER(ot_ops);
