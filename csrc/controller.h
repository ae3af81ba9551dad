/* controller.h -- a controller kind's operations table (setup contract, not
 * part of the cffi cdef).
 *
 * Each kind's C file (ctrl_<kind>.c) defines one fr_ctrl_ops and registers it
 * with FR_CTRL_REGISTER; controller.c finds a kind's table by its FR_CTRL_*
 * number among the registered ones (a linker set: the section fr_ctrl_ops,
 * whose bounds the linker provides as __start_/__stop_fr_ctrl_ops).  Adding a
 * kind edits no switch: its C file, its gains and FR_CTRL_* in furuta.h, and
 * its Python unit (docs/design.md, "Adding a controller").                  */
#ifndef FR_CONTROLLER_H
#define FR_CONTROLLER_H

#include <math.h>

#include "furuta.h"

typedef struct {
    int kind;     /* FR_CTRL_* */
    int hanging;  /* 1: runs with the pendulum hanging (fr_ctrl_hanging) */
    /* FR_OK if the kind's gains in c are usable, else FR_EINVAL.        any */
    int (*check)(const fr_ctrl_params *c);
    /* at engage and at a parameter set: the kind's state from zero; NULL
     * when it has none.                                                   RT */
    void (*reset)(const fr_ctrl_params *c, fr_ctrl_state *s, double T);
    /* the commanded torque; *y is NaN on entry (a kind with an output, as
     * eq. (9) of tau_fl, writes it).                                       RT */
    double (*step)(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                   const fr_ctrl_in *in, double *y);
} fr_ctrl_ops;

#define FR_CTRL_REGISTER(ops)                                                  \
    static const fr_ctrl_ops *const fr_ctrl_reg_##ops                          \
        __attribute__((used, section("fr_ctrl_ops"))) = &(ops)

/* the registered table of a kind, NULL if none.                         RT */
const fr_ctrl_ops *fr_ctrl_ops_of(int kind);

static inline int fr_all_finite(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

#endif
