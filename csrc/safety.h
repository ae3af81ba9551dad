/* safety.h -- the hard limits, evaluated inside every tick (all RT).
 * Each check returns 0 or the FR_TRIP_* cause it found.  The trip latch
 * itself (TRIPPED until re-armed from outside the RT thread) is the loop's
 * state, in loop.c. */
#ifndef FURUTA_SAFETY_H
#define FURUTA_SAFETY_H

#include "furuta.h"

/* measurements: non-finite, encoder jump (q_prev NULL: no previous
 * reading), |q1|, |q2| (only if check_q2: the loop passes 0 for the
 * hanging controller kinds, fr_ctrl_hanging), estimated joint speeds.     */
uint32_t fr_safety_check_inputs(const fr_safety_params *s, const double q_m[2],
                                const double *q_prev, const double dq[2], int check_q2);
/* timing: K periods missed in a row (the skipped periods of consecutive
 * late ticks), heartbeat missing too long.                              */
uint32_t fr_safety_check_timing(const fr_safety_params *s,
                                uint32_t consecutive_missed,
                                uint64_t ticks_since_heartbeat);
/* encoders: a joint whose reading has not changed for stale_timeout_ticks
 * while armed (a stuck counter; off for regulation at a constant q_d). */
uint32_t fr_safety_check_stale(const fr_safety_params *s,
                               const uint64_t ticks_unchanged[2]);
/* a stuck counter: per joint, the displacement the model predicts since the
 * joint's counter last moved (loop.c integrates it); beyond
 * stuck_limit_rad while the counter holds still trips.                  */
uint32_t fr_safety_check_stuck(const fr_safety_params *s, const double predicted_rad[2]);
/* torque: non-finite trips; beyond tau_max is clamped and *clamped set.  */
uint32_t fr_safety_limit_tau(const fr_safety_params *s, double *tau,
                             int *clamped);

#endif
