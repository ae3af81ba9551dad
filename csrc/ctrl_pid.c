/* ctrl_pid.c -- tau_pid, eq. (53): tau = -K_PD x - K_I xi, with
 * x = [e1 e2 de1 de2] and xi the integral of e (eq. 52) by forward Euler:
 * xi_k = xi_{k-1} + T e_{k-1}, xi_0 = 0 (docs/conventions.md); after a late tick
 * T is the time that really passed since the previous sample (in->dt_s). */
#include "controller.h"

void fr_pid_reset(fr_pid_state *s, double T)
{
    s->xi[0] = s->xi[1] = 0.0;
    s->e_prev[0] = s->e_prev[1] = 0.0;
    s->T = T;
    s->primed = 0;
}

double fr_pid_step(const fr_pid_gains *g, fr_pid_state *s,
                   const fr_ctrl_in *in)
{
    double e[2] = {in->qd1 - in->q[0], 0.0 - in->q[1]};
    double de[2] = {in->dqd1 - in->dq[0], 0.0 - in->dq[1]};

    if (s->primed) { /* e_prev held since the previous sample: dt_s of it */
        double dt = in->dt_s > 0.0 ? in->dt_s : s->T;
        s->xi[0] += dt * s->e_prev[0];
        s->xi[1] += dt * s->e_prev[1];
    }
    s->primed = 1;
    s->e_prev[0] = e[0];
    s->e_prev[1] = e[1];

    return -(g->k_pd[0] * e[0] + g->k_pd[1] * e[1] + g->k_pd[2] * de[0] +
             g->k_pd[3] * de[1]) -
           (g->k_i[0] * s->xi[0] + g->k_i[1] * s->xi[1]);
}

/* ---- the kind's operations (controller.h) ---- */
static int pid_check(const fr_ctrl_params *c)
{
    return fr_all_finite(c->pid.k_pd, 4) && fr_all_finite(c->pid.k_i, 2) ? FR_OK : FR_EINVAL;
}

static void pid_reset(const fr_ctrl_params *c, fr_ctrl_state *s, double T)
{
    (void)c;
    fr_pid_reset(&s->pid, T);
}

static double pid_step(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                       const fr_ctrl_in *in, double *y)
{
    (void)p, (void)y;
    return fr_pid_step(&c->pid, &s->pid, in);
}

static const fr_ctrl_ops pid_ops = {FR_CTRL_PID, 0, pid_check, pid_reset, pid_step};
FR_CTRL_REGISTER(pid_ops);
