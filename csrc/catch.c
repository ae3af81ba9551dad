/* catch.c -- the hand-lifted catch, decided in the tick (catch.h): count the
 * ticks in a row that a fresh reading is inside the window, engage on the
 * tick the count reaches the hold, give up after the timeout. */
#include <math.h>

#include "catch.h"

static const double FR_PI = 3.14159265358979323846;

int fr_arming_check(const fr_arming_params *a)
{
    if (!isfinite(a->catch_q2_rad) || a->catch_q2_rad < 0.0 ||
        !isfinite(a->catch_speed_rad_s) || a->catch_speed_rad_s < 0.0)
        return FR_EINVAL;
    return FR_OK;
}

void fr_catch_request(fr_catch_state *c)
{
    c->waiting = 1;
    c->count = 0;
    c->looked = 0;
    c->requests++;
}

void fr_catch_cancel(fr_catch_state *c)
{
    c->waiting = 0;
    c->count = 0;
}

int fr_catch_inside(const fr_arming_params *a, int hanging, double q2, const double dq[2])
{
    double off = hanging ? fr_wrap_pi(q2 - FR_PI) : fr_wrap_pi(q2);
    /* written so that a NaN anywhere is outside */
    return fabs(off) <= a->catch_q2_rad && fabs(dq[0]) <= a->catch_speed_rad_s &&
           fabs(dq[1]) <= a->catch_speed_rad_s;
}

int fr_catch_step(fr_catch_state *c, const fr_arming_params *a, int hanging, int fresh,
                  double q2, const double dq[2])
{
    if (!c->waiting)
        return FR_CATCH_NONE;
    c->looked++;
    if (fresh && fr_catch_inside(a, hanging, q2, dq)) {
        c->count++;
        c->window_ticks++;
    } else {
        c->count = 0;
    }
    uint32_t hold = a->hold_ticks > 0 ? a->hold_ticks : 1;
    if (c->count >= hold) {
        fr_catch_cancel(c);
        return FR_CATCH_HELD;
    }
    if (a->timeout_ticks > 0 && c->looked >= a->timeout_ticks) {
        fr_catch_cancel(c);
        c->timeouts++;
        return FR_CATCH_GAVE_UP;
    }
    return FR_CATCH_WAIT;
}
