/* backend_sim.c -- the plant-model backend: the C plant behind the backend
 * interface, so the same loop runs without hardware.  Every write advances
 * the plant by one control period with the torque held (zero-order hold). */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE /* clock_nanosleep */
#endif
#include <errno.h>
#include <math.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "backend.h"

typedef struct {
    fr_backend base; /* first: a fr_backend* is a fr_sim* */
    fr_plant plant;
    double T;
    /* set from other threads while the loop runs, taken at the next write:
     * the disturbance as bit patterns, a new state behind a flag */
    _Atomic uint64_t dist_bits[2];
    double x_next[4];
    _Atomic int x_pending;
    _Atomic int fail_reads; /* fault injection: reads left that fail */
    _Atomic int64_t stall_ns; /* fault injection: the next read blocks this long */
    _Atomic uint32_t hold_mask; /* bit j: joint j held at hold_bits[j], at rest */
    _Atomic uint64_t hold_bits[2];
} fr_sim;

static uint64_t bits(double d)
{
    uint64_t u;
    memcpy(&u, &d, sizeof u);
    return u;
}

static double from_bits(uint64_t u)
{
    double d;
    memcpy(&d, &u, sizeof d);
    return d;
}

static const fr_backend_ops sim_ops;

/* a hand holding joints (fr_sim_hold): where they are held, at rest */
static void apply_hold(fr_sim *s)
{
    uint32_t m = atomic_load_explicit(&s->hold_mask, memory_order_acquire);
    for (int j = 0; j < 2; j++)
        if (m & (1u << j)) {
            s->plant.x[j] = from_bits(atomic_load(&s->hold_bits[j]));
            s->plant.x[j + 2] = 0.0;
        }
}

static fr_sim *as_sim(const fr_backend *b)
{
    return (b && b->ops == &sim_ops) ? (fr_sim *)b : NULL;
}

static int sim_read(fr_backend *b, double q_m[2], double q_true[2])
{
    fr_sim *s = (fr_sim *)b;
    if (atomic_load_explicit(&s->x_pending, memory_order_acquire)) {
        for (int i = 0; i < 4; i++)
            s->plant.x[i] = s->x_next[i];
        atomic_store_explicit(&s->x_pending, 0, memory_order_release);
    }
    int64_t stall = atomic_exchange_explicit(&s->stall_ns, 0, memory_order_relaxed);
    if (stall > 0) { /* a stuck driver: the tick, and with it the loop, stops */
        struct timespec d = {(time_t)(stall / 1000000000), (long)(stall % 1000000000)};
        while (clock_nanosleep(CLOCK_MONOTONIC, 0, &d, &d) == EINTR)
            ;
    }
    if (atomic_load_explicit(&s->fail_reads, memory_order_relaxed) > 0) {
        atomic_fetch_sub(&s->fail_reads, 1);
        q_m[0] = q_m[1] = NAN;
        return FR_EIO;
    }
    fr_plant_measure(&s->plant, q_m);
    q_true[0] = s->plant.x[0];
    q_true[1] = s->plant.x[1];
    return FR_OK;
}

static int sim_write(fr_backend *b, double tau)
{
    fr_sim *s = (fr_sim *)b;
    b->last_tau = tau;
    s->plant.dist_tau[0] = from_bits(atomic_load(&s->dist_bits[0]));
    s->plant.dist_tau[1] = from_bits(atomic_load(&s->dist_bits[1]));
    fr_plant_step(&s->plant, tau, s->T);
    apply_hold(s);
    return FR_OK;
}

static int sim_safe_off(fr_backend *b)
{
    b->last_tau = 0.0; /* the held torque becomes zero; time does not move */
    return FR_OK;
}

static void sim_close(fr_backend *b) { free(b); }

static void sim_advance(fr_backend *b, uint64_t periods)
{
    fr_sim *s = (fr_sim *)b;
    for (uint64_t i = 0; i < periods; i++) {
        fr_plant_step(&s->plant, b->last_tau, s->T);
        apply_hold(s);
    }
}

static const fr_backend_ops sim_ops = {
    "sim", FR_BK_VIRTUAL_TIME, sim_read, sim_write, sim_safe_off, sim_close, sim_advance,
};

int fr_sim_open(const fr_plant_params *pp, double period_s, fr_backend **out)
{
    if (!(period_s > 0.0) || !isfinite(period_s))
        return FR_EINVAL;
    fr_sim *s = calloc(1, sizeof *s);
    if (!s)
        return FR_ENOMEM;
    int rc = fr_plant_init(&s->plant, pp);
    if (rc != FR_OK) {
        free(s);
        return rc;
    }
    atomic_store(&s->dist_bits[0], bits(0.0));
    atomic_store(&s->dist_bits[1], bits(0.0));
    s->base.ops = &sim_ops;
    s->base.last_tau = 0.0;
    s->T = period_s;
    *out = &s->base;
    return FR_OK;
}

int fr_sim_disturb(fr_backend *b, double tau_arm_nm, double tau_pend_nm)
{
    fr_sim *s = as_sim(b);
    if (!s || !isfinite(tau_arm_nm) || !isfinite(tau_pend_nm))
        return FR_EINVAL;
    atomic_store(&s->dist_bits[0], bits(tau_arm_nm));
    atomic_store(&s->dist_bits[1], bits(tau_pend_nm));
    return FR_OK;
}

int fr_sim_hold(fr_backend *b, unsigned mask, const double q[2])
{
    fr_sim *s = as_sim(b);
    if (!s || mask > 3u || (mask && !q))
        return FR_EINVAL;
    for (int j = 0; j < 2; j++)
        if ((mask & (1u << j)) && !isfinite(q[j]))
            return FR_EINVAL;
    atomic_store_explicit(&s->hold_mask, 0u, memory_order_release);
    for (int j = 0; j < 2; j++)
        atomic_store(&s->hold_bits[j], bits((mask & (1u << j)) ? q[j] : 0.0));
    atomic_store_explicit(&s->hold_mask, (uint32_t)mask, memory_order_release);
    return FR_OK;
}

int fr_sim_get_state(const fr_backend *b, double x[4])
{
    fr_sim *s = as_sim(b);
    if (!s)
        return FR_EINVAL;
    for (int i = 0; i < 4; i++)
        x[i] = s->plant.x[i];
    return FR_OK;
}

int fr_sim_set_state(fr_backend *b, const double x[4])
{
    fr_sim *s = as_sim(b);
    if (!s)
        return FR_EINVAL;
    if (atomic_load_explicit(&s->x_pending, memory_order_acquire))
        return FR_ESTATE;
    for (int i = 0; i < 4; i++)
        s->x_next[i] = x[i];
    atomic_store_explicit(&s->x_pending, 1, memory_order_release);
    return FR_OK;
}

int fr_sim_stall(fr_backend *b, double seconds)
{
    fr_sim *s = as_sim(b);
    if (!s || !(seconds >= 0.0) || seconds > 60.0)
        return FR_EINVAL;
    atomic_store(&s->stall_ns, (int64_t)llround(seconds * 1e9));
    return FR_OK;
}

int fr_sim_fail_reads(fr_backend *b, int n)
{
    fr_sim *s = as_sim(b);
    if (!s || n < 0)
        return FR_EINVAL;
    atomic_store(&s->fail_reads, n);
    return FR_OK;
}
