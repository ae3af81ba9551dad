/* velocity.c -- the velocity estimate from measured positions, eq. (60). */
#include <math.h>

#include "furuta.h"

static const double FR_PI = 3.14159265358979323846;

int fr_vel_init(fr_vel_state *s, const fr_vel_params *p, double T)
{
    s->primed = 0;
    s->q_prev[0] = s->q_prev[1] = 0.0;
    s->dq[0] = s->dq[1] = 0.0;
    return fr_vel_configure(s, p, T);
}

int fr_vel_configure(fr_vel_state *s, const fr_vel_params *p, double T)
{
    if (!(T > 0.0) || !isfinite(T))
        return FR_EINVAL;
    s->T = T;
    switch (p->method) {
    case FR_VEL_DIFFERENCE:
        s->a = 0.0; /* no filtering: the paper's backward difference */
        return FR_OK;
    case FR_VEL_FILTERED:
        if (!(p->cutoff_hz > 0.0) || !isfinite(p->cutoff_hz))
            return FR_EINVAL;
        s->a = exp(-2.0 * FR_PI * p->cutoff_hz * T);
        return FR_OK;
    default:
        return FR_EINVAL;
    }
}

void fr_vel_step(fr_vel_state *s, const double q_m[2], double dq[2])
{
    fr_vel_step_n(s, q_m, 1, dq);
}

void fr_vel_step_n(fr_vel_state *s, const double q_m[2], uint64_t periods,
                   double dq[2])
{
    if (!periods)
        periods = 1;
    double dt = s->T * (double)periods;
    /* the filter over n periods: pole a^n, the exact discretisation over nT */
    double a = periods == 1 ? s->a : pow(s->a, (double)periods);
    /* q_{-1} := q_0, so the first estimate is zero; the same after a
     * non-finite reading, so that one bad sample does not poison the
     * estimate forever */
    if (!s->primed || !isfinite(s->q_prev[0]) || !isfinite(s->q_prev[1]) ||
        !isfinite(s->dq[0]) || !isfinite(s->dq[1])) {
        s->dq[0] = s->dq[1] = 0.0;
        s->q_prev[0] = q_m[0];
        s->q_prev[1] = q_m[1];
        s->primed = 1;
    }
    for (int i = 0; i < 2; i++) {
        /* the step wrapped into (-pi, pi]: a wrapped angle (q2 of the rig)
         * crossing +-pi is a small step, not a 2 pi one; no joint moves
         * pi in one period */
        double d = q_m[i] - s->q_prev[i];
        if (d > FR_PI || d <= -FR_PI)
            d -= 2.0 * FR_PI * floor((d + FR_PI) / (2.0 * FR_PI));
        double raw = d / dt;
        s->dq[i] = a * s->dq[i] + (1.0 - a) * raw;
        s->q_prev[i] = q_m[i];
        dq[i] = s->dq[i];
    }
}
