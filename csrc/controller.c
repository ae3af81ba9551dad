/* controller.c -- the controller selected by kind from the config. */
#include <math.h>

#include "furuta.h"

static int all_finite(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

static int check_kind(const fr_ctrl_params *c, int kind);

int fr_ctrl_check(const fr_ctrl_params *c)
{
    if (c->kind == FR_EXTERNAL_CTRL)
        return c->external_base != FR_EXTERNAL_CTRL && check_kind(c, c->external_base) == FR_OK
                   ? FR_OK
                   : FR_EINVAL;
    return check_kind(c, c->kind);
}

static int check_kind(const fr_ctrl_params *c, int kind)
{
    switch (kind) {
    case FR_CTRL_NONE:
        return FR_OK;
    case FR_CTRL_FL:
        return all_finite(&c->fl.kp, 1) && all_finite(&c->fl.delta1, 1) &&
                       all_finite(&c->fl.delta2, 1)
                   ? FR_OK
                   : FR_EINVAL;
    case FR_CTRL_PID:
        return all_finite(c->pid.k_pd, 4) && all_finite(c->pid.k_i, 2)
                   ? FR_OK
                   : FR_EINVAL;
    case FR_CTRL_OT:
        if (c->ot.variant != FR_OT_PRINTED && c->ot.variant != FR_OT_EXACT)
            return FR_EINVAL;
        if (!(c->ot.r_star != 0.0) || !isfinite(c->ot.r_star) ||
            !isfinite(c->ot.h) || !isfinite(c->ot.k1) ||
            !isfinite(c->ot.k2) || !isfinite(c->ot.k3))
            return FR_EINVAL;
        return FR_OK;
    case FR_CTRL_ARMPD:
        return all_finite(&c->armpd.kp, 1) && all_finite(&c->armpd.kd, 1) &&
                       c->armpd.kp >= 0.0 && c->armpd.kd >= 0.0
                   ? FR_OK
                   : FR_EINVAL;
    default:
        return FR_EINVAL;
    }
}

int fr_ctrl_hanging(int kind)
{
    return kind == FR_CTRL_ARMPD;
}

void fr_ctrl_reset(const fr_ctrl_params *c, fr_ctrl_state *s, double T)
{
    (void)c;
    fr_pid_reset(&s->pid, T);
}

static double step_kind(const fr_params *p, const fr_ctrl_params *c, int kind,
                        fr_ctrl_state *s, const fr_ctrl_in *in, double *y);

double fr_ctrl_step(const fr_params *p, const fr_ctrl_params *c,
                    fr_ctrl_state *s, const fr_ctrl_in *in, double *y)
{
    *y = NAN;
    if (c->kind == FR_EXTERNAL_CTRL)
        return c->external_tau_nm + step_kind(p, c, c->external_base, s, in, y);
    return step_kind(p, c, c->kind, s, in, y);
}

static double step_kind(const fr_params *p, const fr_ctrl_params *c, int kind,
                        fr_ctrl_state *s, const fr_ctrl_in *in, double *y)
{
    switch (kind) {
    case FR_CTRL_FL:
        return fr_fl_step(p, &c->fl, in, y);
    case FR_CTRL_PID:
        return fr_pid_step(&c->pid, &s->pid, in);
    case FR_CTRL_OT:
        return fr_ot_step(p, &c->ot, in);
    case FR_CTRL_ARMPD:
        return fr_armpd_step(&c->armpd, in);
    default:
        return 0.0;
    }
}
