/*
 * vecenv.h -- the contract of vecenv.c: N reinforcement-learning
 * environments over the simulated plant, stepped in one call (setup side:
 * Python's furuta_rt.envs calls it; nothing here runs on the RT thread).
 *
 * Each environment is the loop of loop.c (the same fr_loop_tick: velocity
 * estimate, reference, controller, hard limits) over the plant of plant.c,
 * with the torque an agent writes (its action, N*m) added to what the spec's
 * own controller kind commands (fr_ctrl_params.external_tau_nm, which
 * controller.c adds for every kind; FR_CTRL_NONE: the action alone).  One step runs ticks_per_step ticks with
 * the action held; an environment whose loop trips stops at that tick.
 *
 * Between FR_CDEF_BEGIN and FR_CDEF_END this is also a cffi cdef
 * (furuta_rt/_build.py): plain declarations only.
 */
#ifndef FURUTA_VECENV_H
#define FURUTA_VECENV_H

#include "batch.h" /* fr_plant_step_lanes */

/* FR_CDEF_BEGIN */

#define FR_VENV_MAX_DELAY 63     /* action delay, ticks */

typedef struct {
    fr_loop_params loop;         /* loop.ctrl.kind: the controller the action is
                                    added to (FR_CTRL_NONE: the action alone);
                                    loop.ctrl.external_tau_nm is ignored (the
                                    actions write it) */
    fr_safety_params safety;
    fr_plant_params plant;
    uint32_t delay_ticks;        /* the action reaches the tick this many ticks
                                    late (0..FR_VENV_MAX_DELAY; zero before) */
    uint32_t _pad;
    double torque_gain;          /* the plant gets gain * tau + offset_nm */
    double torque_offset_nm;     /* (an amplifier's gain error and bias) */
    double action_scale_nm;      /* the torque of a unit action (> 0), N*m */
    double episode_s;            /* truncated once the trajectory time reaches
                                    this (to within 1e-9 s; 0 = never) */
    /* the reward of a step, from its last tick's measured q1, q2, the
     * reference qd1 and the action a clipped to [-1, 1] (non-finite: 1):
     * r = w[0] + w[1] (1 + cos q2)/2 - w[2] q1^2 - w[3] q2^2
     *     - w[4] (qd1 - q1)^2 - w[5] a^2                                    */
    double reward_w[6];
} fr_venv_spec;

typedef struct {
    double q_m[2];               /* the last tick's measured positions (rad;
                                    q2 wrapped into (-pi, pi]) */
    double dq[2];                /* and its velocity estimate (rad/s) */
    double qd1, dqd1, ddqd1;     /* and its reference */
    double tau;                  /* the torque it wrote (N*m) */
    double x[4];                 /* the true state after it (q1 q2 dq1 dq2) */
    double t;                    /* its trajectory time (s, 0 at the reset tick) */
    double tau_sq_s;             /* the integral of tau^2 over this step (N^2 m^2 s) */
    double reward;               /* spec.reward_w's reward of this step (0 at a reset) */
    uint32_t state;              /* FR_STATE_* after it */
    uint32_t trip_cause;         /* FR_TRIP_*, 0 if none */
    uint32_t ticks;              /* ticks this step ran */
    uint32_t flags;              /* the OR of their FR_RECF_* */
    uint32_t truncated;          /* 1: still engaged and t reached spec.episode_s */
    uint32_t _pad;
} fr_venv_out;

typedef struct fr_venv fr_venv;

/* n environments (>= 1) of ticks_per_step ticks per step, none started. */
int fr_venv_new(int n, uint32_t ticks_per_step, fr_venv **out);
void fr_venv_free(fr_venv *v);
/* (re)start environment i from spec: a new plant at spec->plant.x0 and a
 * new loop, armed; one tick at zero action gives its first observation
 * (out, and rec when not NULL).  FR_EINVAL for a bad spec (the environment
 * is then not running).                                                   */
int fr_venv_reset(fr_venv *v, int i, const fr_venv_spec *spec, fr_venv_out *out,
                  fr_record *rec);
/* the same for the m environments idx[0..m-1], each from spec with its
 * plant.x0 replaced by x0[4k..4k+3] (out[idx[k]] gets its observation): the
 * autoreset of a vector step in one call.  Stops at the first bad one.   */
int fr_venv_reset_many(fr_venv *v, int m, const int *idx, const fr_venv_spec *spec,
                       const double *x0, fr_venv_out *out);
/* the same with each start drawn here, from environment idx[k]'s own numpy
 * bit generator (its state states[idx[k]] and its next_double
 * next_double[idx[k]], a double (*)(void *) as a pointer): four uniforms u,
 * x0 = lo + span * u, in the order and arithmetic of numpy's
 * Generator.random (furuta_rt/envs/engine.py), so a vector environment's
 * resets draw what its single twin draws, without a Python call each.
 * x0[4k..4k+3] gets what was drawn.                                     */
int fr_venv_reset_drawn(fr_venv *v, int m, const int *idx, const fr_venv_spec *spec,
                        void *const *states, void *const *next_double, const double lo[4],
                        const double span[4], double *x0, fr_venv_out *out);
/* a vector step with its autoreset (NEXT_STEP), in one call: the
 * environments with needs_reset[i] are reset as fr_venv_reset_drawn resets
 * them (idx[0..*n_reset-1] gets which, x0 their starts; scratch: n ints,
 * n bytes), the others stepped with their action; then terminated[i] =
 * state != ENGAGED and truncated[i] = out[i].truncated, for every i (a reset
 * row: 0, 0).  needs_reset is only read.                                 */
int fr_venv_step_auto(fr_venv *v, const double *action, const uint8_t *needs_reset,
                      uint8_t *scratch, int *idx, int *n_reset, const fr_venv_spec *spec,
                      void *const *states, void *const *next_double, const double lo[4],
                      const double span[4], double *x0, fr_venv_out *out, fr_record *recs,
                      uint8_t *terminated, uint8_t *truncated);
/* one step of every running environment whose active[i] is nonzero (active
 * NULL: all) with action[i] (the torque action[i] * spec.action_scale_nm);
 * out[i] of each stepped one is rewritten.
 * recs: NULL, or n * ticks_per_step records (environment i's from
 * recs[i * ticks_per_step], out[i].ticks of them).  An environment that
 * tripped, or was never reset, is not stepped (out[i].ticks = 0).          */
int fr_venv_step(fr_venv *v, const double *action, const uint8_t *active,
                 fr_venv_out *out, fr_record *recs);
/* the true state of environment i (q1 q2 dq1 dq2) and its plant's time.  */
int fr_venv_state(const fr_venv *v, int i, double x[4], double *t_s);

/* FR_CDEF_END */

#endif
