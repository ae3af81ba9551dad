/* controller.c -- the controller selected by kind: its operations table
 * (controller.h), found among those the kinds' files registered.  No switch
 * over the kinds: each kind's law, check and state live in its own file.
 *
 * One thing here applies to every kind alike: the torque written from
 * outside the tick, c->external_tau_nm, is added to whatever the kind
 * commands (furuta.h; csrc/vecenv.c writes an agent's action there, the
 * config never does).  It is a wrapper around every kind's step, not a kind
 * of its own: the kind's check, reset, hanging flag and output y stay the
 * kind's (docs/design.md, "The external torque").                        */
#include <math.h>
#include <stddef.h>

#include "controller.h"

/* the linker set of the registered tables (controller.h) */
extern const fr_ctrl_ops *const __start_fr_ctrl_ops[];
extern const fr_ctrl_ops *const __stop_fr_ctrl_ops[];

const fr_ctrl_ops *fr_ctrl_ops_of(int kind)
{
    for (const fr_ctrl_ops *const *o = __start_fr_ctrl_ops; o < __stop_fr_ctrl_ops; o++)
        if ((*o)->kind == kind)
            return *o;
    return NULL;
}

int fr_ctrl_known(int kind)
{
    return fr_ctrl_ops_of(kind) != NULL;
}

int fr_ctrl_check(const fr_ctrl_params *c)
{
    const fr_ctrl_ops *o = fr_ctrl_ops_of(c->kind);
    if (!o || !isfinite(c->external_tau_nm))
        return FR_EINVAL;
    return o->check(c);
}

int fr_ctrl_hanging(int kind)
{
    const fr_ctrl_ops *o = fr_ctrl_ops_of(kind);
    return o ? o->hanging : 0;
}

void fr_ctrl_reset(const fr_ctrl_params *c, fr_ctrl_state *s, double T)
{
    const fr_ctrl_ops *o = fr_ctrl_ops_of(c->kind);
    if (o && o->reset)
        o->reset(c, s, T);
}

double fr_ctrl_step(const fr_params *p, const fr_ctrl_params *c,
                    fr_ctrl_state *s, const fr_ctrl_in *in, double *y)
{
    *y = NAN;
    s->solve.ns = 0; /* only a kind that solves writes them (fr_ctrl_solve) */
    s->solve.iters = 0;
    s->solve.fell_back = 0;
    s->trip = 0; /* a kind's own trip (FR_CTRL_EXTERNAL's stale action) */
    const fr_ctrl_ops *o = fr_ctrl_ops_of(c->kind);
    /* an unknown kind commands nothing, the external torque included */
    return o ? o->step(p, c, s, in, y) + c->external_tau_nm : 0.0;
}
