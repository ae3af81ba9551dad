/* loop_internal.h -- the loop object, shared by loop.c (the tick and the
 * free-run and stepped clocks) and rt.c (the real-time thread).  Not part
 * of the public contract. */
#ifndef FURUTA_LOOP_INTERNAL_H
#define FURUTA_LOOP_INTERNAL_H

#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>

#include "backend.h"
#include "catch.h"
#include "furuta.h"

#define FR_REQ_ARM 1u
#define FR_REQ_DISARM 2u
#define FR_REQ_TRIP 4u
#define FR_REQ_LETDOWN 8u
#define FR_REQ_CATCH 16u

/* what runs while ARMED (loop.c): the configured controller, the swing-up,
 * or the let-down (fr_loop_params.su) */
#define FR_MODE_CONTROL 0
#define FR_MODE_SWINGUP 1
#define FR_MODE_LETDOWN 2

struct fr_loop {
    /* owned by the tick (the RT thread while it runs) */
    fr_loop_params p;
    fr_safety_params sp;
    fr_vel_state vel;
    fr_ctrl_state cs;
    fr_swingup_state su;  /* the swing-up's held energy */
    fr_backend *b;
    fr_ring *ring;
    uint32_t state, cause;
    uint64_t next_index;  /* period index of the next tick */
    uint64_t index0;      /* period index where control last engaged (t = 0) */
    int engaged;          /* 1 once control has engaged */
    double q_prev[2];
    int have_prev;
    uint64_t hb_seen, hb_index;
    uint64_t changed_index[2]; /* period index of each encoder's last change */
    uint64_t prev_index;        /* period index of the previous tick */
    uint64_t prev_sample_index; /* and of the positions it used */
    double tau_out[2];          /* the torque written by the last tick and
                                   the one before (the Kalman plant model) */
    int64_t period_ns;
    double tau_prev;            /* the torque written by the previous tick */
    double stuck_v[2], stuck_d[2]; /* per joint, since its counter last moved
                                      (at most STUCK_HORIZON_S): the velocity
                                      and displacement the model predicts
                                      under the applied torque */
    double stuck_t[2];          /* s, how long that prediction has run */
    int out_unknown;            /* the write and the safe-off failed */
    double dq_held[2], qf_held[2]; /* the last estimate, held over a tick
                                      without a new sample (backend.h) */

    /* staged by other threads, taken at a tick boundary */
    fr_loop_params p_next;
    fr_safety_params sp_next;
    int has_p_next, has_sp_next;
    _Atomic int pending;
    _Atomic uint32_t req;
    _Atomic uint64_t heartbeat;

    /* the reference q_d1(k T) of the first ref_tab_n ticks, ref_tab[k] =
     * fr_ref_eval(&p.ref, (double)k * p.period_s) (0: none; taking a new
     * p drops it): a simulation's many loops of one reference share one
     * (vecenv.c), set before the first tick, outliving the loop.        */
    const fr_ref_out *ref_tab;
    uint64_t ref_tab_n;

    /* reference blending (p.ramp_s > 0): from ref_from, starting at t0 */
    fr_ref_params ref_from;
    double blend_t0;
    int blending;
    double blend_s;       /* the running blend's length (s) */
    int mode;             /* FR_MODE_*, while ARMED */
    uint64_t letdown_index; /* period index where the let-down began */
    uint32_t events; /* FR_RECF_ENGAGED / _TRIPPED / _PARAMS of this tick */
    /* the tick's own counters, published into stats by fr_loop_emit */
    uint64_t n_overruns, n_late, n_clamped, n_params;
    int64_t io_ns;        /* this tick's backend read + write, ns; -1 untimed */
    uint32_t n_consecutive;

    /* published by the tick: a seqlock over stats and last */
    _Atomic uint64_t engages_pub, trips_pub, params_pub; /* after the push */
    _Atomic uint32_t state_pub, cause_pub;
    _Atomic int out_unknown_pub;
    _Atomic uint64_t ticks_pub;
    /* the hand-lifted catch (catch.h): owned by the tick, published */
    fr_catch_state hc;
    _Atomic int catch_waiting_pub;
    _Atomic uint64_t catch_timeouts_pub, catch_requests_pub, catch_last_out_pub;
    _Atomic uint32_t seq;
    fr_stats stats;
    fr_record last;

    /* the real-time thread (rt.c) */
    pthread_t thread;
    _Atomic int rt_run;     /* 1 while the thread should keep running */
    _Atomic int rt_alive;   /* 1 while the thread is in its loop */
    int rt_started;
    uint32_t rt_stack_kib;
    int rt_rc;              /* why the thread stopped early (FR_*), 0 if not */
};

/* ---- the seqlock's payload (stats, last) ---------------------------------
 * Readers copy it while the tick may be writing it; the sequence tells them
 * to retry, but a plain copy would still be a data race (undefined, and what
 * ThreadSanitizer reports).  So every access to the payload from either side
 * is a relaxed atomic (GCC/Clang __atomic builtins on the plain fields),
 * ordered by the fences around the sequence: Boehm, "Can seqlocks get along
 * with programming language memory models?" (MSPC 2012).  On x86-64 and
 * AArch64 these are the same plain 8-byte loads and stores as before: no
 * lock, no allocation.  Only the tick writes the payload, so its own plain
 * reads of it race with nothing. */
typedef uint64_t fr_pub_word __attribute__((__may_alias__));
_Static_assert(__atomic_always_lock_free(sizeof(fr_pub_word), 0),
               "the seqlock payload needs lock-free 8-byte atomics");
_Static_assert(sizeof(fr_stats) % sizeof(fr_pub_word) == 0 &&
                   _Alignof(fr_stats) >= _Alignof(fr_pub_word) &&
                   sizeof(fr_record) % sizeof(fr_pub_word) == 0 &&
                   _Alignof(fr_record) >= _Alignof(fr_pub_word),
               "the seqlock payload is copied in 8-byte words");

/* one payload field, written by the tick */
#define FR_PUB_STORE(lvalue, value)                                \
    do {                                                           \
        __typeof__(lvalue) fr_pub_v_ = (value);                    \
        __atomic_store(&(lvalue), &fr_pub_v_, __ATOMIC_RELAXED);   \
    } while (0)

/* a whole payload struct (size a multiple of 8, 8-aligned), word by word */
static inline void fr_pub_store_words(void *dst, const void *src, size_t size)
{
    fr_pub_word *d = dst;
    const fr_pub_word *s = src;
    for (size_t i = 0; i < size / sizeof *d; i++)
        __atomic_store_n(&d[i], s[i], __ATOMIC_RELAXED);
}

static inline void fr_pub_load_words(void *dst, const void *src, size_t size)
{
    fr_pub_word *d = dst;
    const fr_pub_word *s = src;
    for (size_t i = 0; i < size / sizeof *d; i++)
        d[i] = __atomic_load_n(&s[i], __ATOMIC_RELAXED);
}

/* one tick, woken late_ns after its deadline (0 in free-run).  Fills rec
 * except compute_ns; the caller sets that and calls fr_loop_emit. RT */
void fr_loop_tick(fr_loop *L, int64_t late_ns, fr_record *rec);
/* timing.c: one value into a log histogram and its worst ticks (stores
 * for the seqlock), and the empty worst-tick slots.                    RT */
void fr_timing_add(uint64_t *hist, fr_worst *worst, uint64_t tick, int64_t ns);
void fr_timing_reset(fr_stats *st);
/* account compute time, publish stats and last record, push the ring. RT */
void fr_loop_emit(fr_loop *L, fr_record *rec);

#endif
