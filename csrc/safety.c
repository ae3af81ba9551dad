/* safety.c -- the hard limits (see safety.h). */
#include <math.h>

#include "safety.h"

int fr_safety_check_params(const fr_safety_params *s)
{
    const double *v[] = {&s->q1_limit_rad,    &s->q2_limit_rad,
                         &s->dq1_limit_rad_s, &s->dq2_limit_rad_s,
                         &s->jump_limit_rad,  &s->tau_max_nm,
                         &s->stuck_limit_rad};
    for (unsigned i = 0; i < sizeof v / sizeof v[0]; i++)
        if (!isfinite(*v[i]) || *v[i] < 0.0)
            return FR_EINVAL;
    if (!(s->tau_max_nm > 0.0))
        return FR_EINVAL;
    return FR_OK;
}

static int beyond(double x, double limit)
{
    return limit > 0.0 && fabs(x) > limit;
}

uint32_t fr_safety_check_inputs(const fr_safety_params *s, const double q_m[2],
                                const double *q_prev, const double dq[2], int check_q2)
{
    if (!isfinite(q_m[0]) || !isfinite(q_m[1]) || !isfinite(dq[0]) ||
        !isfinite(dq[1]))
        return FR_TRIP_NONFINITE;
    /* the step wrapped into (-pi, pi], as the velocity estimate takes it:
     * a wrapped q2 crossing +-pi (a pendulum swinging through the bottom)
     * is a small step, not a 2 pi jump */
    if (q_prev && (beyond(fr_wrap_pi(q_m[0] - q_prev[0]), s->jump_limit_rad) ||
                   beyond(fr_wrap_pi(q_m[1] - q_prev[1]), s->jump_limit_rad)))
        return FR_TRIP_JUMP;
    if (check_q2 && beyond(q_m[1], s->q2_limit_rad))
        return FR_TRIP_Q2;
    if (beyond(q_m[0], s->q1_limit_rad))
        return FR_TRIP_Q1;
    if (beyond(dq[0], s->dq1_limit_rad_s))
        return FR_TRIP_DQ1;
    if (beyond(dq[1], s->dq2_limit_rad_s))
        return FR_TRIP_DQ2;
    return FR_TRIP_NONE;
}

uint32_t fr_safety_check_timing(const fr_safety_params *s,
                                uint32_t consecutive_missed,
                                uint64_t ticks_since_heartbeat)
{
    if (s->max_consecutive_overruns &&
        consecutive_missed >= s->max_consecutive_overruns)
        return FR_TRIP_OVERRUN;
    if (s->heartbeat_timeout_ticks &&
        ticks_since_heartbeat > s->heartbeat_timeout_ticks)
        return FR_TRIP_HEARTBEAT;
    return FR_TRIP_NONE;
}

uint32_t fr_safety_limit_tau(const fr_safety_params *s, double *tau,
                             int *clamped)
{
    *clamped = 0;
    if (!isfinite(*tau)) {
        *tau = 0.0;
        return FR_TRIP_NONFINITE;
    }
    if (*tau > s->tau_max_nm) {
        *tau = s->tau_max_nm;
        *clamped = 1;
    } else if (*tau < -s->tau_max_nm) {
        *tau = -s->tau_max_nm;
        *clamped = 1;
    }
    return FR_TRIP_NONE;
}

const char *fr_trip_name(uint32_t cause)
{
    static const char *const names[] = {
        "none",      "q1_limit", "q2_limit",  "dq1_limit",
        "dq2_limit", "nonfinite", "encoder_jump", "overruns",
        "heartbeat", "backend",  "external", "encoder_stale",
        "encoder_stuck", "action_stale",
    };
    if (cause < sizeof names / sizeof names[0])
        return names[cause];
    return "unknown";
}

uint32_t fr_safety_check_stale(const fr_safety_params *s,
                               const uint64_t ticks_unchanged[2])
{
    if (s->stale_timeout_ticks &&
        (ticks_unchanged[0] > s->stale_timeout_ticks ||
         ticks_unchanged[1] > s->stale_timeout_ticks))
        return FR_TRIP_STALE;
    return FR_TRIP_NONE;
}

uint32_t fr_safety_check_stuck(const fr_safety_params *s, const double predicted_rad[2])
{
    if (beyond(predicted_rad[0], s->stuck_limit_rad) ||
        beyond(predicted_rad[1], s->stuck_limit_rad))
        return FR_TRIP_STUCK;
    return FR_TRIP_NONE;
}
