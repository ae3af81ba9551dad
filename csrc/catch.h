/* catch.h -- the hand-lifted catch's counter (catch.c): the state a catch
 * request keeps between ticks, and the one step per tick that decides.  Not
 * part of the public contract (furuta.h has fr_arming_params and the
 * request); the loop holds one fr_catch_state and calls fr_catch_step from
 * its tick.  Every function here is RT (no allocation, no lock, no I/O).
 *
 * The rule (arming.mode catch: the operator lifts the pendulum upright by
 * hand): a request taken at a tick boundary looks at that tick and every
 * next one.  A tick is inside the window when its reading is fresh and
 * |q2| <= catch_q2_rad (|q2 - pi|, wrapped, for a hanging kind:
 * fr_ctrl_hanging) and both speed estimates |dq1|, |dq2| <=
 * catch_speed_rad_s; a tick outside, a failed read, a held sample (no new
 * one) or an overdue heartbeat (safety heartbeat_timeout_ticks) sets the
 * count back to 0.  The tick that makes hold_ticks in a row engages (t = 0
 * there, as fr_loop_arm).  With timeout_ticks > 0 a request that has looked
 * at that many ticks without engaging gives up in the last of them
 * (FR_RECF_CATCH_TIMEOUT); the loop stays as it was, at zero torque.  One
 * tick decides both, so a catch and a timeout never cross.              */
#ifndef FURUTA_CATCH_H
#define FURUTA_CATCH_H

#include <stdint.h>

#include "furuta.h"

typedef struct {
    int waiting;            /* 1 while a request waits */
    uint32_t count;         /* ticks in a row inside the window */
    uint64_t looked;        /* ticks this request has looked at */
    /* since the loop was made (fr_stats) */
    uint64_t requests, window_ticks, timeouts;
} fr_catch_state;

/* what fr_catch_step decided for this tick */
#define FR_CATCH_NONE 0     /* no request waits */
#define FR_CATCH_WAIT 1     /* looked; not held (yet) */
#define FR_CATCH_HELD 2     /* held for hold_ticks: engage in this tick */
#define FR_CATCH_GAVE_UP 3  /* timeout_ticks looked at without a catch */

/* start a wait (a request taken at a tick boundary; one already waiting
 * starts over). */
void fr_catch_request(fr_catch_state *c);
/* end a wait without engaging (disarm, trip, arm, let-down). */
void fr_catch_cancel(fr_catch_state *c);
/* 1 if (q2, dq) is inside the window: |q2| (q2 wrapped into (-pi, pi]) or,
 * hanging, |q2 - pi| wrapped, within catch_q2_rad; |dq1|, |dq2| within
 * catch_speed_rad_s.  Non-finite values are outside. */
int fr_catch_inside(const fr_arming_params *a, int hanging, double q2, const double dq[2]);
/* one tick of a waiting request: fresh = the tick read a new sample; the
 * count goes up inside, back to 0 otherwise.  Returns FR_CATCH_*. */
int fr_catch_step(fr_catch_state *c, const fr_arming_params *a, int hanging, int fresh,
                  double q2, const double dq[2]);

#endif
