/* velocity.c -- the velocity estimate from measured positions, eq. (60),
 * its filtered form, and the dispatch to the Kalman filter (kalman.c). */
#include <math.h>

#include "furuta.h"

static const double FR_PI = 3.14159265358979323846;

int fr_vel_init(fr_vel_state *s, const fr_vel_params *p, double T)
{
    s->primed = 0;
    s->q_prev[0] = s->q_prev[1] = 0.0;
    s->dq[0] = s->dq[1] = 0.0;
    s->method = -1;
    s->model = FR_KMODEL_ACCELERATION;
    s->u[0] = s->u[1] = 0.0;
    for (int j = 0; j < 2; j++)
        for (int i = 0; i < 3; i++)
            s->K[j][i] = s->x[j][i] = 0.0;
    return fr_vel_configure(s, p, T);
}

int fr_vel_configure(fr_vel_state *s, const fr_vel_params *p, double T)
{
    if (!(T > 0.0) || !isfinite(T))
        return FR_EINVAL;
    switch (p->method) {
    case FR_VEL_DIFFERENCE:
        s->a = 0.0; /* no filtering: the paper's backward difference */
        break;
    case FR_VEL_FILTERED:
        if (!(p->cutoff_hz > 0.0) || !isfinite(p->cutoff_hz))
            return FR_EINVAL;
        s->a = exp(-2.0 * FR_PI * p->cutoff_hz * T);
        break;
    case FR_VEL_KALMAN:
        if (!fr_kalman_check(p->kalman_gain[0]) ||
            !fr_kalman_check(p->kalman_gain[1]) ||
            (p->kalman_position != FR_KPOS_MEASURED &&
             p->kalman_position != FR_KPOS_FILTERED) ||
            (p->kalman_model != FR_KMODEL_ACCELERATION &&
             p->kalman_model != FR_KMODEL_PLANT))
            return FR_EINVAL;
        if (p->kalman_model == FR_KMODEL_PLANT &&
            (p->kalman_gain[0][2] != 0.0 || p->kalman_gain[1][2] != 0.0))
            return FR_EINVAL; /* the plant's acceleration is not estimated */
        for (int j = 0; j < 2; j++) {
            for (int i = 0; i < 3; i++)
                s->K[j][i] = p->kalman_gain[j][i];
            /* the plant model's next acceleration (made after the last
             * tick's write) stays through a change of gain; a switch to the
             * plant model predicts once without one */
            if (s->method != FR_VEL_KALMAN || s->model != FR_KMODEL_PLANT)
                s->u[j] = 0.0;
            /* switched to the Kalman filter with a history: it starts from
             * the last reading and estimate (a gain change alone keeps its
             * state) */
            if (s->method != FR_VEL_KALMAN) {
                s->x[j][0] = s->q_prev[j];
                s->x[j][1] = s->dq[j];
                s->x[j][2] = 0.0;
            }
        }
        break;
    default:
        return FR_EINVAL;
    }
    s->T = T;
    s->method = p->method;
    s->model = p->method == FR_VEL_KALMAN ? p->kalman_model : FR_KMODEL_ACCELERATION;
    return FR_OK;
}

void fr_vel_step(fr_vel_state *s, const double q_m[2], double dq[2])
{
    fr_vel_step_n(s, q_m, 1, dq);
}

void fr_vel_step_n(fr_vel_state *s, const double q_m[2], uint64_t periods,
                   double dq[2])
{
    double q_f[2];
    fr_vel_step_q(s, q_m, periods, dq, q_f);
}

void fr_vel_step_q(fr_vel_state *s, const double q_m[2], uint64_t periods,
                   double dq[2], double q_f[2])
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
        for (int j = 0; j < 2; j++) { /* the Kalman state as well */
            s->x[j][0] = q_m[j];
            s->x[j][1] = s->x[j][2] = 0.0;
            s->u[j] = 0.0; /* nothing predicted onto the first sample */
        }
    }
    if (s->method == FR_VEL_KALMAN) {
        for (int j = 0; j < 2; j++) {
            if (!isfinite(s->x[j][0]) || !isfinite(s->x[j][1]) ||
                !isfinite(s->x[j][2])) {
                s->x[j][0] = s->q_prev[j]; /* reseeded, as the difference is */
                s->x[j][1] = s->x[j][2] = 0.0;
                s->u[j] = 0.0;
            }
            fr_kalman_step(s, j, q_m[j], periods);
            s->q_prev[j] = q_m[j];
            s->dq[j] = s->x[j][1];
            dq[j] = s->x[j][1];
            q_f[j] = s->x[j][0];
        }
        return;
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
        q_f[i] = q_m[i];
    }
}
