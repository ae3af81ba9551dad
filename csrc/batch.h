/*
 * batch.h -- the contract of batch.c: many free-run experiments in one call
 * (sweeps; setup side), and the plants' RK4 side by side that it and
 * vecenv.c step with (RT).
 *
 * Between FR_CDEF_BEGIN and FR_CDEF_END this is also a cffi cdef
 * (furuta_rt/_build.py): plain declarations only.
 */
#ifndef FURUTA_BATCH_H
#define FURUTA_BATCH_H

#include "furuta.h"

/* FR_CDEF_BEGIN */

/* ---- batches of free-run experiments (batch.c), for sweeps ------------------
 * Each experiment: the loop (loop params, safety limits) over the simulated
 * plant, engaged at its first tick, n_ticks free-run ticks, as `furuta-rt
 * run --free-run` runs it; out of it only the paper's indexes over the
 * engaged ticks in window_s (true positions, applied torque; NaN when
 * fewer than two samples fall in the window) and how it ended.  Up to `lanes` (1 ..
 * FR_BATCH_MAX_LANES) experiments run side by side; every number is the
 * same as one at a time.  A bad experiment gets its FR_* code in status and
 * the others run.                                                    setup */
#define FR_BATCH_MAX_LANES 8
typedef struct {
    fr_loop_params loop;
    fr_safety_params safety;
    fr_plant_params plant;
    uint64_t n_ticks;
    double window_s[2];          /* [t1, t2] of the indexes, s */
    /* swing-up (loop.su.start == FR_SU_START), as engine/swingup.free_run
     * drives it: chunks of FR_BATCH_SU_CHUNK ticks until the catch (at most
     * su_give_up_ticks, then disarmed), n_ticks from the catch tick, then
     * with su.let_down the let-down (at most su_let_down_ticks).  A push:
     * push_tau_nm on the pendulum for push_ticks ticks from push_tick ticks
     * after the first catch (push_ticks 0: none).                         */
    uint64_t su_give_up_ticks;
    uint64_t su_let_down_ticks;
    uint64_t push_tick, push_ticks;
    double push_tau_nm;
} fr_batch_exp;
#define FR_BATCH_SU_CHUNK 500

typedef struct {
    int status;                  /* FR_OK, or why the experiment did not run */
    uint32_t state;              /* FR_STATE_* after the last tick */
    uint32_t trip_cause;         /* FR_TRIP_*, 0 if it did not trip */
    uint32_t _pad;
    uint64_t ticks;
    uint64_t n_window;           /* samples in the window */
    uint64_t trip_tick;          /* the tick that tripped, UINT64_MAX if none */
    double trip_t_s;             /* its trajectory time, NaN if none */
    double mav_e, rms_e, rms_tau, iae, ise;   /* rad, rad, N*m, rad*s, rad^2*s */
    double iae_fit_m, iae_fit_b, ise_fit_m, ise_fit_b;
    double peak_tau_nm;          /* max |applied torque| over the run */
    double peak_tau_window_nm;   /* and over the window */
    /* swing-up runs only (zeros and NaN otherwise): as engine/swingup.summary */
    uint32_t su_run;             /* 1: a swing-up run */
    uint32_t caught;             /* 1: caught at least once */
    uint32_t catches, falls;
    uint32_t let_down_rested;    /* 1: the let-down came to rest */
    uint32_t completed;          /* 1: engaged up to duration after the catch */
    double time_to_catch_s;      /* first swing-up tick to the first catch */
    double su_q1_max_rad;        /* max |q1| measured over the swing-up ticks */
    double su_tau_max_nm;        /* max |tau| over the swing-up ticks */
    double push_fell_t_s;        /* trajectory t of the first fall from the push on */
    double recatch_s;            /* from that fall to the next catch, s */
} fr_batch_result;

int fr_batch_run(const fr_batch_exp *exps, size_t n, int lanes,
                 fr_batch_result *out, double *wall_s);
/* m plants advanced by T with their torques held, side by side (the same
 * numbers as fr_plant_step on each).                                  RT */
void fr_plant_step_lanes(fr_plant *const *plants, const double *tau, int m,
                         double T);

/* FR_CDEF_END */

#endif /* FURUTA_BATCH_H */
