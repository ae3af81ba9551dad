/* ctrl_none.c -- FR_CTRL_NONE: zero torque (a loop that only measures). */
#include "controller.h"

static int none_check(const fr_ctrl_params *c)
{
    (void)c;
    return FR_OK;
}

static double none_step(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                        const fr_ctrl_in *in, double *y)
{
    (void)p, (void)c, (void)s, (void)in, (void)y;
    return 0.0;
}

static const fr_ctrl_ops none_ops = {FR_CTRL_NONE, 0, none_check, NULL, none_step};
FR_CTRL_REGISTER(none_ops);
