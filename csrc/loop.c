/* loop.c -- the tick, and the free-run and stepped clocks that drive it.
 * The real-time clock is in rt.c; it calls the same fr_loop_tick. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "loop_internal.h"
#include "safety.h"

static int64_t mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int check_loop_params(const fr_loop_params *lp)
{
    if (!(lp->period_s > 0.0) || !isfinite(lp->period_s) ||
        lp->period_s > 1.0)
        return FR_EINVAL;
    if (!isfinite(lp->ramp_s) || lp->ramp_s < 0.0)
        return FR_EINVAL;
    if (fr_ctrl_check(&lp->ctrl) != FR_OK || fr_ref_check(&lp->ref) != FR_OK ||
        fr_swingup_check(&lp->su) != FR_OK || fr_arming_check(&lp->arming) != FR_OK)
        return FR_EINVAL;
    fr_vel_state v;
    return fr_vel_init(&v, &lp->vel, lp->period_s);
}

int fr_loop_new(const fr_loop_params *lp, const fr_safety_params *sp,
                fr_backend *b, fr_loop **out)
{
    if (!b || check_loop_params(lp) != FR_OK ||
        fr_safety_check_params(sp) != FR_OK)
        return FR_EINVAL;
    fr_loop *L = calloc(1, sizeof *L);
    if (!L)
        return FR_ENOMEM;
    L->p = *lp;
    L->sp = *sp;
    L->b = b;
    L->period_ns = (int64_t)llround(lp->period_s * 1e9);
    fr_vel_init(&L->vel, &L->p.vel, L->p.period_s);
    fr_ctrl_reset(&L->p.ctrl, &L->cs, L->p.period_s);
    L->state = FR_STATE_IDLE;
    L->stats.lat_min_ns = L->stats.comp_min_ns = INT64_MAX;
    L->stats.lat_max_ns = L->stats.comp_max_ns = INT64_MIN;
    fr_timing_reset(&L->stats);
    *out = L;
    return FR_OK;
}

void fr_loop_free(fr_loop *L) { free(L); }

int fr_loop_stage(fr_loop *L, const fr_loop_params *lp,
                  const fr_safety_params *sp)
{
    if (!lp && !sp)
        return FR_EINVAL;
    if (lp && (check_loop_params(lp) != FR_OK ||
               fabs(lp->period_s - L->p.period_s) > 1e-12))
        return FR_EINVAL; /* the period is fixed for the life of the loop */
    if (sp && fr_safety_check_params(sp) != FR_OK)
        return FR_EINVAL;
    if (atomic_load_explicit(&L->pending, memory_order_acquire))
        return FR_ESTATE;
    L->has_p_next = lp != NULL;
    L->has_sp_next = sp != NULL;
    if (lp)
        L->p_next = *lp;
    if (sp)
        L->sp_next = *sp;
    atomic_store_explicit(&L->pending, 1, memory_order_release);
    return FR_OK;
}

int fr_loop_pending(const fr_loop *L) { return atomic_load(&L->pending); }

/* post `set` and withdraw `clear` in one step: of arm, catch and disarm
 * posted before one tick boundary the last counts */
static void post_req(fr_loop *L, uint32_t set, uint32_t clear)
{
    uint32_t old = atomic_load(&L->req);
    while (!atomic_compare_exchange_weak(&L->req, &old, (old | set) & ~clear))
        ;
}

void fr_loop_arm(fr_loop *L) { post_req(L, FR_REQ_ARM, FR_REQ_DISARM | FR_REQ_CATCH); }
void fr_loop_disarm(fr_loop *L) { post_req(L, FR_REQ_DISARM, FR_REQ_ARM | FR_REQ_CATCH); }
void fr_loop_trip(fr_loop *L) { atomic_fetch_or(&L->req, FR_REQ_TRIP); }
void fr_loop_let_down(fr_loop *L) { atomic_fetch_or(&L->req, FR_REQ_LETDOWN); }
void fr_loop_arm_on_catch(fr_loop *L)
{
    post_req(L, FR_REQ_CATCH, FR_REQ_DISARM | FR_REQ_ARM);
}
int fr_loop_catch_waiting(const fr_loop *L) { return atomic_load(&L->catch_waiting_pub); }
void fr_loop_catch_counts(const fr_loop *L, uint64_t *requests, uint64_t *timeouts,
                          uint64_t *last_timed_out)
{
    *timeouts = atomic_load_explicit(&L->catch_timeouts_pub, memory_order_acquire);
    *last_timed_out = atomic_load_explicit(&L->catch_last_out_pub, memory_order_acquire);
    *requests = atomic_load_explicit(&L->catch_requests_pub, memory_order_acquire);
}
void fr_loop_heartbeat(fr_loop *L) { atomic_fetch_add(&L->heartbeat, 1); }
uint32_t fr_loop_state(const fr_loop *L) { return atomic_load(&L->state_pub); }
uint32_t fr_loop_trip_cause(const fr_loop *L)
{
    return atomic_load(&L->cause_pub);
}
uint64_t fr_loop_ticks(const fr_loop *L) { return atomic_load(&L->ticks_pub); }
int fr_loop_output_unknown(const fr_loop *L)
{
    return atomic_load(&L->out_unknown_pub);
}
void fr_loop_counts(const fr_loop *L, uint64_t *engages, uint64_t *trips,
                    uint64_t *params)
{
    *engages = atomic_load_explicit(&L->engages_pub, memory_order_acquire);
    *trips = atomic_load_explicit(&L->trips_pub, memory_order_acquire);
    *params = atomic_load_explicit(&L->params_pub, memory_order_acquire);
}
void fr_loop_attach_ring(fr_loop *L, fr_ring *r) { L->ring = r; }

/* seqlock reader: copy while the sequence is even and unchanged; the copy
 * is of relaxed atomics (loop_internal.h), the fence orders it before the
 * recheck */
static void read_published(const fr_loop *L, fr_stats *st, fr_record *rec)
{
    for (;;) {
        uint32_t s0 = atomic_load_explicit(&L->seq, memory_order_acquire);
        if (s0 & 1u)
            continue;
        if (st)
            fr_pub_load_words(st, &L->stats, sizeof *st);
        if (rec)
            fr_pub_load_words(rec, &L->last, sizeof *rec);
        atomic_thread_fence(memory_order_acquire);
        if (atomic_load_explicit(&L->seq, memory_order_relaxed) == s0)
            return;
    }
}

void fr_loop_get_stats(const fr_loop *L, fr_stats *out)
{
    read_published(L, out, NULL);
}

void fr_loop_last_record(const fr_loop *L, fr_record *out)
{
    read_published(L, NULL, out);
}

/* ---- the tick ------------------------------------------------------------ */

static void engage(fr_loop *L, uint64_t index)
{
    fr_catch_cancel(&L->hc); /* an arm request ends a catch request's wait */
    L->state = FR_STATE_ENGAGED;
    L->cause = FR_TRIP_NONE;
    if (L->p.su.start == FR_SU_START) {
        /* the swing-up runs first; the trajectory's clock (t = 0, the
         * engagement) starts at the catch, in the tick */
        L->mode = FR_MODE_SWINGUP;
        fr_swingup_reset(&L->su);
        L->su.e_bias = L->su.path = L->su.path_swing = 0.0; /* new: nothing learnt yet */
        L->engaged = 0;
        L->blending = 0;
        L->hb_seen = atomic_load_explicit(&L->heartbeat, memory_order_relaxed);
        L->hb_index = index;
        return;
    }
    L->mode = FR_MODE_CONTROL;
    L->index0 = index;
    L->engaged = 1;
    /* with a ramp, the reference starts where the arm is: no step in e1
     * (the previous reading for now; the tick puts this tick's in) */
    double q1 = L->have_prev ? L->q_prev[0] : L->p.ref.offset_rad;
    L->ref_from = (fr_ref_params){.shape = FR_REF_CONSTANT, .offset_rad = q1};
    L->blend_t0 = 0.0;
    L->blend_s = L->p.ramp_s;
    L->blending = L->p.ramp_s > 0.0;
    L->events |= FR_RECF_ENGAGED; /* counted once its record is out */
    fr_ctrl_reset(&L->p.ctrl, &L->cs, L->p.period_s);
    L->stuck_v[0] = L->stuck_v[1] = L->stuck_d[0] = L->stuck_d[1] = 0.0;
    L->stuck_t[0] = L->stuck_t[1] = 0.0;
    L->hb_seen = atomic_load_explicit(&L->heartbeat, memory_order_relaxed);
    L->hb_index = index;
}

static void trip(fr_loop *L, uint32_t cause)
{
    if (L->state == FR_STATE_TRIPPED)
        return; /* keep the first cause */
    L->state = FR_STATE_TRIPPED;
    L->cause = cause;
    fr_catch_cancel(&L->hc);
    L->events |= FR_RECF_TRIPPED;
}

static int ref_equal(const fr_ref_params *a, const fr_ref_params *b)
{
    if (!(a->shape == b->shape && a->amplitude_rad == b->amplitude_rad &&
          a->omega_rad_s == b->omega_rad_s && a->offset_rad == b->offset_rad))
        return 0;
    if (a->shape != FR_REF_MULTISINE)
        return 1;
    if (a->n_tones != b->n_tones)
        return 0;
    for (int k = 0; k < a->n_tones && k < FR_REF_MAX_TONES; k++)
        if (a->tone_amp_rad[k] != b->tone_amp_rad[k] ||
            a->tone_omega_rad_s[k] != b->tone_omega_rad_s[k] ||
            a->tone_phase_rad[k] != b->tone_phase_rad[k])
            return 0;
    return 1;
}

/* the tick boundary: staged parameters and requests from outside; a set
 * taken flags the tick FR_RECF_PARAMS */
static void take_staged(fr_loop *L, uint64_t index)
{
    int engaged = L->state == FR_STATE_ENGAGED;
    if (atomic_load_explicit(&L->pending, memory_order_acquire)) {
        int ref_changes = L->has_p_next && !ref_equal(&L->p.ref, &L->p_next.ref);
        int ramp_changes = L->has_p_next && L->p.ramp_s != L->p_next.ramp_s;
        /* a set with a new reference or ramp waits, whole, for a running
         * blend to end: taken mid-blend it would step q_d1 from the blended
         * value.  Otherwise one consistent set; the controller and
         * estimator states stay. */
        if (!(engaged && L->blending && (ref_changes || ramp_changes))) {
            if (L->has_p_next) {
                if (engaged && ref_changes && L->p_next.ramp_s > 0.0) {
                    /* a runtime change of reference is blended in from the old */
                    L->ref_from = L->p.ref;
                    L->blend_t0 = (double)(index - L->index0) * L->p.period_s;
                    L->blend_s = L->p_next.ramp_s;
                    L->blending = 1;
                }
                L->p = L->p_next;
                L->ref_tab_n = 0; /* a table of the old reference */
                fr_vel_configure(&L->vel, &L->p.vel, L->p.period_s);
            }
            if (L->has_sp_next)
                L->sp = L->sp_next;
            L->n_params++;
            L->events |= FR_RECF_PARAMS;
            atomic_store_explicit(&L->pending, 0, memory_order_release);
        }
    }
    uint32_t req = atomic_exchange_explicit(&L->req, 0, memory_order_acq_rel);
    if (req & (FR_REQ_TRIP | FR_REQ_DISARM | FR_REQ_LETDOWN))
        fr_catch_cancel(&L->hc); /* (an arm cancels it in engage) */
    if (req & FR_REQ_TRIP)
        trip(L, FR_TRIP_EXTERNAL);
    else if (req & FR_REQ_DISARM)
        L->state = FR_STATE_IDLE;
    else if (req & FR_REQ_LETDOWN) {
        if (engaged && L->p.su.let_down && L->mode != FR_MODE_LETDOWN) {
            L->mode = FR_MODE_LETDOWN;
            fr_swingup_reset(&L->su);
            L->letdown_index = index;
        } else if (!(engaged && L->mode == FR_MODE_LETDOWN))
            L->state = FR_STATE_IDLE;
    } else if (req & FR_REQ_ARM)
        engage(L, index);
    else if ((req & FR_REQ_CATCH) && !engaged)
        fr_catch_request(&L->hc); /* this tick is the first it looks at */
}

/* a waiting catch request looks at this tick's fresh reading (catch.c) and
 * engages in this very tick when the window has held; each tick that waits
 * is flagged FR_RECF_CATCHING, the one that gives up FR_RECF_CATCH_TIMEOUT.
 * A supervisor whose heartbeat is overdue (as the last tick saw it) counts
 * as outside: a stalled supervisor never gets control engaged. */
static void catch_tick(fr_loop *L, uint64_t index, int io, const double q_m[2],
                       const double dq[2])
{
    uint32_t hb_limit = L->sp.heartbeat_timeout_ticks;
    int alive = hb_limit == 0 || index - L->hb_index < hb_limit;
    int fresh = alive && io == FR_OK && !(L->b->sample_held && L->have_prev);
    switch (fr_catch_step(&L->hc, &L->p.arming, fr_ctrl_hanging(L->p.ctrl.kind), fresh,
                          q_m[1], dq)) {
    case FR_CATCH_HELD:
        engage(L, index);
        break;
    case FR_CATCH_GAVE_UP:
        L->events |= FR_RECF_CATCH_TIMEOUT;
        break;
    case FR_CATCH_WAIT:
        L->events |= FR_RECF_CATCHING;
        break;
    default:
        break;
    }
}

/* while ENGAGED, before the reference: swing-up -> controller the tick the
 * catch condition holds (the first catch starts the trajectory's clock,
 * t = 0; the reference is blended in from the arm's position there),
 * controller -> swing-up past the fall-back bound, and the let-down's end
 * (zero torque from this tick, IDLE) */
static void switch_mode(fr_loop *L, uint64_t index, const double q_m[2],
                        const double dq[2])
{
    const fr_swingup_params *su = &L->p.su;
    if (L->mode == FR_MODE_SWINGUP) {
        if (!fr_swingup_caught(&L->p.model, su, q_m[1], dq[1]))
            return;
        L->mode = FR_MODE_CONTROL;
        L->events |= FR_RECF_CAUGHT;
        if (!L->engaged) {
            L->engaged = 1;
            L->index0 = index;
            L->events |= FR_RECF_ENGAGED; /* counted once its record is out */
        }
        L->ref_from = (fr_ref_params){.shape = FR_REF_CONSTANT, .offset_rad = q_m[0]};
        L->blend_t0 = (double)(index - L->index0) * L->p.period_s;
        L->blend_s = su->catch_ramp_s;
        L->blending = su->catch_ramp_s > 0.0;
        fr_ctrl_reset(&L->p.ctrl, &L->cs, L->p.period_s);
    } else if (L->mode == FR_MODE_CONTROL) {
        if (fr_swingup_fell(su, q_m[1])) {
            L->mode = FR_MODE_SWINGUP;
            fr_swingup_reset(&L->su);
            L->events |= FR_RECF_FELL;
            L->blending = 0;
        }
    } else if (L->mode == FR_MODE_LETDOWN) {
        if (fr_swingup_rested(&L->p.model, su, q_m, dq) ||
            index - L->letdown_index >= su->let_down_ticks) {
            L->state = FR_STATE_IDLE;
            L->events |= FR_RECF_RESTED;
        }
    }
}

/* the positions of this tick: FR_OK, or the backend's error with the last
 * good reading held (the limits trip on the error).  The pendulum's angle
 * is wrapped into (-pi, pi]: a pendulum that swung over is upright at 0
 * whichever way it went.  A backend whose I/O is real work
 * (FR_BK_TIMED_IO) has it timed: read here plus write in write_backend is
 * this tick's io_ns (-1: untimed), fr_stats' I/O histogram.              RT */
static int read_backend(fr_loop *L, double q_m[2], double q_true[2])
{
    int timed = (L->b->ops->caps & FR_BK_TIMED_IO) != 0;
    int own = (L->b->ops->caps & FR_BK_OWN_RTT) != 0; /* its round trip, not ours */
    int64_t t0 = timed ? mono_ns() : 0;
    int io = L->b->ops->read(L->b, q_m, q_true);
    L->io_ns = !timed ? -1 : own ? (L->b->io_ns > 0 ? L->b->io_ns : -1) : mono_ns() - t0;
    if (io != FR_OK) {
        q_m[0] = L->have_prev ? L->q_prev[0] : 0.0;
        q_m[1] = L->have_prev ? L->q_prev[1] : 0.0;
    }
    q_m[1] = fr_wrap_pi(q_m[1]);
    q_true[1] = fr_wrap_pi(q_true[1]);
    return io;
}

/* write tau; on a failed write trip, and if zero cannot be written either
 * the output is unknown: said so (flag, tau NaN in the record), and every
 * next tick tries the zero write again.  Returns the torque now held.   RT */
static double write_backend(fr_loop *L, double tau)
{
    int add = L->io_ns >= 0 && !(L->b->ops->caps & FR_BK_OWN_RTT);
    int64_t t0 = add ? mono_ns() : 0;
    int rc = L->b->ops->write(L->b, tau);
    if (add)
        L->io_ns += mono_ns() - t0;
    if (rc != FR_OK) {
        trip(L, FR_TRIP_BACKEND);
        L->out_unknown = L->b->ops->safe_off(L->b) != FR_OK;
        tau = 0.0;
    } else {
        L->out_unknown = 0;
    }
    L->tau_prev = tau;
    return tau;
}

/* how far ahead the stuck check predicts, s.  The prediction is open loop:
 * it integrates the model under the torques written, not under the ones
 * the controller would have written for the predicted motion, so a long
 * hold grows any error without bound: a pendulum near upright (its model
 * unstable, about 9 rad/s at Table I) held in one count by a controller
 * was predicted to fall 0.15 rad after 0.4 s (pid-slow, 1000 counts/rev,
 * Kalman estimate), and a model that is not the rig's adds its error times
 * t^2/2.  A stuck counter while tracking is predicted past the limit in
 * 0.11-0.21 s (tests/hw/test_stuck_encoder.py), so the prediction starts
 * afresh from rest (at the held reading) every STUCK_HORIZON_S of a hold:
 * a counter stuck where no 0.3 s of the model's motion reaches the limit
 * is left to the other checks (limits, encoder_stale). */
#define STUCK_HORIZON_S 0.3

/* a stuck counter: since a joint's counter last moved, integrate twice
 * what the model says that joint does under the torque written last tick
 * (none while it is within the Coulomb level and the arm's counter holds:
 * stiction holds it), from rest, for at most STUCK_HORIZON_S at a time; a
 * counter that holds still while that grows past the limit is stuck.  A
 * well-balanced pendulum moves its counter, or is told to stay by a torque
 * too small to predict much.  A held joint's model is evaluated at the
 * state the prediction has taken it to (the held reading plus the predicted
 * displacement, and the predicted speed, so its friction acts), not at the
 * held reading and the estimate: a pendulum resting at the bottom, read a
 * fraction of a count off pi, is predicted to swing about the bottom within
 * that fraction as it would, and an arm nudged by the pendulum's swing is
 * predicted to be stopped by its friction; a constant pull from the held
 * reading, or a predicted speed nothing brakes, grows without bound and
 * tripped healthy counters at rest in 1.5-11 s.  Near upright the
 * prediction falls away faster, as the pendulum would.  Returns
 * FR_TRIP_STUCK or FR_TRIP_NONE.                                        RT */
static uint32_t stuck_check(fr_loop *L, int engaged, int io, const double q_m[2],
                            const double dq[2], uint64_t periods)
{
    int both_moved = L->have_prev && q_m[0] != L->q_prev[0] && q_m[1] != L->q_prev[1];
    if (!(engaged && io == FR_OK && L->have_prev && L->sp.stuck_limit_rad > 0.0 && !both_moved)) {
        L->stuck_v[0] = L->stuck_v[1] = L->stuck_d[0] = L->stuck_d[1] = 0.0;
        L->stuck_t[0] = L->stuck_t[1] = 0.0;
        return FR_TRIP_NONE;
    }
    double Tp = (double)periods * L->p.period_s, ddq[2];
    /* stiction: a held arm does not move under a torque within its Coulomb
     * level (the model's tanh friction, near zero at rest, would let it
     * creep), so such a torque is taken as none.  Above it the torque is
     * taken whole: the model's own friction brakes the predicted motion.
     * Taking the Coulomb level off every torque (as before) counted it
     * twice once the arm moved, a bias of g_z * theta8 (about 3 rad/s^2) on
     * the pendulum's prediction that tripped healthy pendulums held in one
     * count for 0.2-0.3 s off upright (the swing-up map, docs/swing-up.md) */
    double te = L->tau_prev;
    if (q_m[0] == L->q_prev[0] && fabs(te) <= L->p.model.theta[7])
        te = 0.0;
    double q_pred[2], dq_pred[2];
    for (int j = 0; j < 2; j++) {
        int held = q_m[j] == L->q_prev[j];
        if (held && L->stuck_t[j] >= STUCK_HORIZON_S) /* a fresh prediction, from rest */
            L->stuck_v[j] = L->stuck_d[j] = L->stuck_t[j] = 0.0;
        q_pred[j] = q_m[j] + (held ? L->stuck_d[j] : 0.0);
        dq_pred[j] = held ? L->stuck_v[j] : dq[j];
    }
    fr_model_accel(&L->p.model, q_pred, dq_pred, te, ddq);
    for (int j = 0; j < 2; j++) {
        if (q_m[j] != L->q_prev[j] || !isfinite(ddq[j])) {
            L->stuck_v[j] = L->stuck_d[j] = L->stuck_t[j] = 0.0;
        } else {
            L->stuck_v[j] += ddq[j] * Tp;
            L->stuck_d[j] += L->stuck_v[j] * Tp;
            L->stuck_t[j] += Tp;
        }
    }
    return fr_safety_check_stuck(&L->sp, L->stuck_d);
}

/* the hard limits of this tick, the cause that happened first named: missed
 * periods (a stall) before what the stall did to the readings, a failed
 * read before the limits its held reading might break, then the stale and
 * the stuck counters; the upright q2 limit only while the controller runs
 * (and not when a fall-back to swing-up replaces it).                    RT */
static uint32_t limits_cause(fr_loop *L, int engaged, int io, uint64_t index,
                             const double q_m[2], const double dq[2], uint64_t periods)
{
    const fr_safety_params *sp = &L->sp;
    fr_safety_params sp_mode;
    if (engaged && (L->mode != FR_MODE_CONTROL || L->p.su.fall_back_q2_rad > 0.0)) {
        sp_mode = L->sp;
        sp_mode.q2_limit_rad = 0.0;
        sp = &sp_mode;
    }
    uint64_t hb = atomic_load_explicit(&L->heartbeat, memory_order_relaxed);
    if (hb != L->hb_seen) {
        L->hb_seen = hb;
        L->hb_index = index;
    }
    uint32_t cause = fr_safety_check_timing(&L->sp, L->n_consecutive, index - L->hb_index);
    if (!cause && io != FR_OK)
        cause = FR_TRIP_BACKEND;
    if (!cause)
        cause = fr_safety_check_inputs(sp, q_m, L->have_prev ? L->q_prev : NULL, dq,
                                       !fr_ctrl_hanging(L->p.ctrl.kind));
    for (int j = 0; j < 2; j++)
        if (!L->have_prev || q_m[j] != L->q_prev[j] || !engaged)
            L->changed_index[j] = index;
    if (!cause && engaged) {
        uint64_t unchanged[2] = {index - L->changed_index[0], index - L->changed_index[1]};
        cause = fr_safety_check_stale(&L->sp, unchanged);
    }
    uint32_t stuck = stuck_check(L, engaged, io, q_m, dq, periods);
    return cause ? cause : stuck;
}

void fr_loop_tick(fr_loop *L, int64_t late_ns, fr_record *rec)
{
    /* the tick counts in its own fields (n_*); fr_loop_emit publishes them
     * with the rest under the seqlock, which is odd only while it does, so
     * a reader never waits on the backend I/O of a tick (a stuck driver) */
    L->events = 0;
    /* timing: a wake a period or more late skips periods (cyclictest) */
    uint64_t skipped = 0;
    if (late_ns >= L->period_ns)
        skipped = (uint64_t)(late_ns / L->period_ns);
    uint64_t index = L->next_index + skipped;
    L->next_index = index + 1;
    L->n_overruns += skipped;
    if (skipped) {
        L->n_late++;
        L->n_consecutive += (uint32_t)skipped;
    } else {
        L->n_consecutive = 0;
    }

    take_staged(L, index);
    if (skipped && L->b->ops->advance)
        L->b->ops->advance(L->b, skipped); /* the missed periods passed */

    /* 1. read the backend */
    double q_m[2], q_true[2] = {NAN, NAN};
    int io = read_backend(L, q_m, q_true);

    /* 2. velocity estimate */
    /* the period index the positions were sampled at, and the velocity over
     * the periods that really passed between two samples */
    uint64_t sample_index = L->b->samples_at_write ? L->prev_index : index;
    uint64_t periods = L->have_prev && sample_index > L->prev_sample_index
                           ? sample_index - L->prev_sample_index
                           : 1;
    if (io == FR_OK && L->have_prev && L->b->sample_dt_s > 0.0) {
        /* a device that dates its samples (the serial link): its clock says
         * how many periods passed between them */
        double n = floor(L->b->sample_dt_s / L->p.period_s + 0.5);
        periods = n >= 1.0 ? (uint64_t)n : 1;
    }
    double dq[2], q_f[2];
    if (io == FR_OK && L->b->sample_held && L->have_prev) {
        /* no new sample this tick (a link frame missed): the estimate holds,
         * and the next sample's difference spans the periods since the last */
        for (int j = 0; j < 2; j++) {
            dq[j] = L->dq_held[j];
            q_f[j] = L->qf_held[j];
        }
    } else {
        L->prev_sample_index = sample_index;
        fr_vel_step_q(&L->vel, q_m, periods, dq, q_f);
        for (int j = 0; j < 2; j++) {
            L->dq_held[j] = dq[j];
            L->qf_held[j] = q_f[j];
        }
    }
    L->prev_index = index;
    /* the position the controllers use: the measurement, or the Kalman
     * filter's (velocity.kalman.position); the limits check the measurement */
    const double *q_c =
        L->p.vel.method == FR_VEL_KALMAN &&
                L->p.vel.kalman_position == FR_KPOS_FILTERED
            ? q_f
            : q_m;

    /* 2b. a catch request: engages in this tick when the window has held */
    catch_tick(L, index, io, q_m, dq);
    if ((L->events & FR_RECF_ENGAGED) && io == FR_OK && isfinite(q_m[0]))
        L->ref_from.offset_rad = q_m[0]; /* the blend starts at this reading */

    /* 3. the mode switches (swing-up <-> controller, the let-down's end) */
    int engaged = L->state == FR_STATE_ENGAGED;
    if (engaged)
        switch_mode(L, index, q_m, dq);
    engaged = L->state == FR_STATE_ENGAGED;

    /* 4. reference, on the trajectory clock (t = 0 where control engaged) */
    double t = L->engaged ? (double)(index - L->index0) * L->p.period_s : 0.0;
    fr_ref_out r;
    if (L->blending && t < L->blend_t0 + L->blend_s)
        fr_ref_blend(&L->ref_from, &L->p.ref, L->blend_t0, L->blend_s, t, &r);
    else {
        L->blending = 0;
        uint64_t k = L->engaged ? index - L->index0 : 0; /* t = k T */
        if (k < L->ref_tab_n)
            r = L->ref_tab[k]; /* this very evaluation, made once (loop_internal.h) */
        else
            fr_ref_eval(&L->p.ref, t, &r);
    }

    /* 5. controller, or the swing-up law */
    double y = NAN, tau_cmd = 0.0;
    int64_t solve_ns = 0; /* a solving kind's report (fr_ctrl_solve) */
    uint32_t solve_iters = 0;
    uint32_t kind_trip = 0; /* a kind's own trip (fr_ctrl_state.trip) */
    if (engaged && L->mode == FR_MODE_CONTROL) {
        fr_ctrl_in in = {{q_c[0], q_c[1]}, {dq[0], dq[1]}, r.qd1, r.dqd1,
                         r.ddqd1, (double)periods * L->p.period_s};
        tau_cmd = fr_ctrl_step(&L->p.model, &L->p.ctrl, &L->cs, &in, &y);
        solve_ns = L->cs.solve.ns;
        solve_iters = L->cs.solve.iters;
        if (L->cs.solve.fell_back)
            L->events |= FR_RECF_FALLBACK;
        kind_trip = L->cs.trip;
    } else if (engaged) {
        int letdown = L->mode == FR_MODE_LETDOWN;
        double v;
        tau_cmd = fr_swingup_step(&L->p.model, &L->p.su, &L->su,
                                  letdown ? FR_SU_LETDOWN : FR_SU_PUMP, q_m, dq, &v);
        L->events |= letdown ? FR_RECF_LETDOWN : FR_RECF_SWINGUP;
    }

    /* 6. hard limits (limits_cause), then the torque clamp */
    uint32_t cause = limits_cause(L, engaged, io, index, q_m, dq, periods);
    if (!cause)
        cause = kind_trip;
    double tau = tau_cmd;
    int clamped = 0;
    if (!cause)
        cause = fr_safety_limit_tau(&L->sp, &tau, &clamped);
    /* a limit trips only while control is engaged; a backend fault or a
     * non-finite reading latches in any state */
    if (cause && (engaged || cause == FR_TRIP_BACKEND ||
                  cause == FR_TRIP_NONFINITE))
        trip(L, cause);
    if (L->state != FR_STATE_ENGAGED) {
        tau = 0.0; /* zero torque in the tripping tick and every one after */
        clamped = 0;
    }
    if (clamped)
        L->n_clamped++;

    /* 7. write the backend */
    tau = write_backend(L, tau);

    L->q_prev[0] = q_m[0];
    L->q_prev[1] = q_m[1];
    L->have_prev = 1;
    L->tau_out[1] = L->tau_out[0];
    L->tau_out[0] = tau;
    /* the Kalman filter's plant model: the acceleration of the next
     * prediction, from this tick's estimate and the torque held until the
     * next sample (this one; or, when the positions are read with the
     * write, the one before), computed after the write so that it adds
     * nothing between reading and writing */
    fr_vel_model_input(&L->vel, &L->p.model,
                       L->tau_out[L->b->samples_at_write ? 1 : 0]);

    /* 8. the record */
    rec->tick = index;
    rec->t = t;
    rec->q1 = q_true[0];
    rec->q2 = q_true[1];
    rec->q1_m = q_m[0];
    rec->q2_m = q_m[1];
    rec->dq1_est = dq[0];
    rec->dq2_est = dq[1];
    rec->qd1 = r.qd1;
    rec->dqd1 = r.dqd1;
    rec->ddqd1 = r.ddqd1;
    rec->tau = L->out_unknown ? NAN : tau;
    rec->tau_cmd = tau_cmd;
    rec->y = y;
    rec->wake_latency_ns = late_ns;
    rec->compute_ns = 0;
    rec->state = L->state;
    rec->trip_cause = L->cause;
    rec->flags = (clamped ? FR_RECF_CLAMPED : 0u) | L->events |
                 (L->out_unknown ? (uint32_t)FR_RECF_OUTPUT_UNKNOWN : 0u);
    rec->overruns = (uint32_t)L->n_overruns;
    rec->solve_ns = solve_ns;
    rec->solve_iters = solve_iters;
    rec->solve_fallbacks = (uint32_t)L->cs.solve.fallbacks;
    rec->io_ns = L->b->io_ns;
}

static void hist_add(uint64_t *hist, int64_t ns)
{
    int64_t us = ns / 1000;
    if (us < 0)
        us = 0;
    if (us >= FR_HIST_BUCKETS)
        us = FR_HIST_BUCKETS - 1;
    FR_PUB_STORE(hist[us], hist[us] + 1);
}

void fr_loop_emit(fr_loop *L, fr_record *rec)
{
    atomic_fetch_add_explicit(&L->seq, 1, memory_order_acq_rel); /* odd */
    atomic_thread_fence(memory_order_release); /* odd before the stats change */
    /* the payload is stored with relaxed atomics (loop_internal.h) */
    fr_stats *st = &L->stats;
    FR_PUB_STORE(st->ticks, st->ticks + 1);
    FR_PUB_STORE(st->overruns, L->n_overruns);
    FR_PUB_STORE(st->late_ticks, L->n_late);
    FR_PUB_STORE(st->consecutive_missed, L->n_consecutive);
    FR_PUB_STORE(st->clamped, L->n_clamped);
    FR_PUB_STORE(st->params_applied, L->n_params);
    FR_PUB_STORE(st->catch_requests, L->hc.requests);
    FR_PUB_STORE(st->catch_window_ticks, L->hc.window_ticks);
    FR_PUB_STORE(st->catch_timeouts, L->hc.timeouts);
    FR_PUB_STORE(st->catch_waiting, (uint32_t)L->hc.waiting);
    FR_PUB_STORE(st->catch_count, L->hc.count);
    int64_t lat = rec->wake_latency_ns, comp = rec->compute_ns;
    if (lat < st->lat_min_ns)
        FR_PUB_STORE(st->lat_min_ns, lat);
    if (lat > st->lat_max_ns)
        FR_PUB_STORE(st->lat_max_ns, lat);
    FR_PUB_STORE(st->lat_sum_ns, st->lat_sum_ns + (double)lat);
    if (comp < st->comp_min_ns)
        FR_PUB_STORE(st->comp_min_ns, comp);
    if (comp > st->comp_max_ns)
        FR_PUB_STORE(st->comp_max_ns, comp);
    FR_PUB_STORE(st->comp_sum_ns, st->comp_sum_ns + (double)comp);
    hist_add(st->lat_hist, lat);
    hist_add(st->comp_hist, comp);
    fr_timing_add(st->lat_log, st->worst_lat, rec->tick, lat);
    fr_timing_add(st->comp_log, st->worst_comp, rec->tick, comp);
    if (L->io_ns >= 0) {
        FR_PUB_STORE(st->io_count, st->io_count + 1);
        if (L->io_ns > st->io_max_ns)
            FR_PUB_STORE(st->io_max_ns, L->io_ns);
        fr_timing_add(st->io_log, st->worst_io, rec->tick, L->io_ns);
    }
    fr_pub_store_words(&L->last, rec, sizeof *rec);
    atomic_fetch_add_explicit(&L->seq, 1, memory_order_release); /* even */
    atomic_store_explicit(&L->state_pub, L->state, memory_order_release);
    atomic_store_explicit(&L->cause_pub, L->cause, memory_order_release);
    atomic_store_explicit(&L->out_unknown_pub, L->out_unknown, memory_order_release);
    atomic_store_explicit(&L->ticks_pub, st->ticks, memory_order_release);
    atomic_store_explicit(&L->catch_waiting_pub, L->hc.waiting, memory_order_release);
    atomic_store_explicit(&L->catch_requests_pub, L->hc.requests, memory_order_release);
    if (L->ring)
        fr_ring_push(L->ring, rec);
    /* counted after the record is in the ring (or dropped): a reader that
     * sees a count and then drains finds the record, or its drop */
    if (rec->flags & FR_RECF_ENGAGED)
        atomic_fetch_add_explicit(&L->engages_pub, 1, memory_order_release);
    if (rec->flags & FR_RECF_TRIPPED)
        atomic_fetch_add_explicit(&L->trips_pub, 1, memory_order_release);
    if (rec->flags & FR_RECF_PARAMS)
        atomic_fetch_add_explicit(&L->params_pub, 1, memory_order_release);
    if (rec->flags & FR_RECF_CATCH_TIMEOUT) { /* the request taken last gave up */
        atomic_store_explicit(&L->catch_last_out_pub, L->hc.requests, memory_order_release);
        atomic_fetch_add_explicit(&L->catch_timeouts_pub, 1, memory_order_release);
    }
}

/* ---- free-run and stepped clocks ----------------------------------------- */

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int virtual_time_ok(const fr_loop *L)
{
    return !atomic_load(&L->rt_alive) &&
           ((L->b->ops->caps & FR_BK_VIRTUAL_TIME) || L->b->virtual_time);
}

int fr_loop_run(fr_loop *L, uint64_t n, fr_record *out, double *wall_s)
{
    if (!virtual_time_ok(L))
        return FR_ESTATE;
    double t0 = now_s();
    fr_record scratch;
    for (uint64_t i = 0; i < n; i++) {
        fr_record *rec = out ? &out[i] : &scratch;
        fr_loop_tick(L, 0, rec);
        fr_loop_emit(L, rec);
    }
    if (wall_s)
        *wall_s = now_s() - t0;
    return FR_OK;
}

int fr_loop_stepped(fr_loop *L, uint64_t n, const int64_t *wake_late_ns,
                    const int64_t *compute_ns, fr_record *out)
{
    if (!virtual_time_ok(L))
        return FR_ESTATE;
    fr_record scratch;
    for (uint64_t i = 0; i < n; i++) {
        fr_record *rec = out ? &out[i] : &scratch;
        int64_t late = wake_late_ns ? wake_late_ns[i] : 0;
        if (late < 0)
            late = 0;
        fr_loop_tick(L, late, rec);
        rec->compute_ns = compute_ns ? compute_ns[i] : 0;
        fr_loop_emit(L, rec);
    }
    return FR_OK;
}
