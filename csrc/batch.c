/* batch.c -- many free-run experiments in one call, for sweeps.
 *
 * Each experiment is the loop of loop.c (the same fr_loop_tick: velocity,
 * reference, controller, hard limits) over the simulated plant, run for
 * n_ticks free-run ticks after one arm request, as `furuta-rt run
 * --free-run` does.  Two things differ from fr_loop_run, and neither
 * changes a number:
 *
 *  - no per-tick record leaves C: the paper's indexes are accumulated from
 *    each tick's record (a stack scratch) as furuta_rt/engine/experiment.py
 *    judges a run (metrics.py over its engaged ticks): the trapezoidal rule
 *    over the ENGAGED samples in [t1 - 1e-9, t2 + 1e-9], both ends included
 *    (a run that trips is judged on the samples before its trip), in the same order of operations as numpy's
 *    0.5 * (f[1:] + f[:-1]) * diff(t) and its sequential cumsum, so MAV{e},
 *    RMS{e}, RMS{tau}, IAE and ISE are bit for bit those of metrics.py.  The
 *    fit lines (numpy.polyfit(t, IAE, 1)) are a closed-form least-squares
 *    line over t - t_first: equal to polyfit to rounding (1e-9 relative is
 *    what the tests allow), not bit for bit;
 *  - up to FR_BATCH_MAX_LANES experiments advance tick by tick together and
 *    their plants take each RK4 stage side by side (plant_step_lanes): the
 *    plant is a serial chain of 40 model evaluations per tick, so one
 *    experiment leaves the FPU waiting; independent lanes fill that time.
 *    Each lane does exactly the operations of fr_plant_step (plant.c), in
 *    the same order: bit for bit the same trajectory (tested).
 *
 * The fr_loop objects are not published (fr_loop_emit is not called: no
 * stats, no ring, no seqlock); the final state and trip cause are read
 * from the loop itself.  Setup side only: allocates per experiment.      */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE /* clock_gettime */
#endif
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "backend.h"
#include "batch.h"
#include "loop_internal.h"
#include "plant_internal.h"

/* ---- the batch plant backend -------------------------------------------------
 * As backend_sim.c without its cross-thread injections (state, pushes,
 * stalls, failing reads): read measures, write only records the torque;
 * the batch steps every lane's plant after all lanes have ticked (nothing
 * reads the plant between a tick's write and the next tick's read). */
typedef struct {
    fr_backend base; /* first */
    fr_plant plant;
    double T;
    double tau; /* the torque this tick wrote, applied by the batch */
} fr_bsim;

static int bsim_read(fr_backend *b, double q_m[2], double q_true[2])
{
    fr_bsim *s = (fr_bsim *)b;
    fr_plant_measure(&s->plant, q_m);
    q_true[0] = s->plant.x[0];
    q_true[1] = s->plant.x[1];
    return FR_OK;
}

static int bsim_write(fr_backend *b, double tau)
{
    fr_bsim *s = (fr_bsim *)b;
    b->last_tau = tau;
    s->tau = tau;
    return FR_OK;
}

static int bsim_safe_off(fr_backend *b)
{
    b->last_tau = 0.0;
    return FR_OK;
}

static void bsim_close(fr_backend *b) { free(b); }

static void bsim_advance(fr_backend *b, uint64_t periods)
{
    fr_bsim *s = (fr_bsim *)b; /* never in free-run (no late ticks) */
    for (uint64_t i = 0; i < periods; i++)
        fr_plant_step(&s->plant, b->last_tau, s->T);
}

static const fr_backend_ops bsim_ops = {
    "batch-sim", FR_BK_VIRTUAL_TIME, bsim_read, bsim_write, bsim_safe_off, bsim_close,
    bsim_advance,
};

/* ---- the plant, several lanes side by side -----------------------------------
 * The same arithmetic as plant.c (plant_internal.h: the rotation, the
 * derivative without the pendulum's push, the amplifier's clamp), per lane
 * and in fr_plant_step's order: tests/study/test_sweep.py holds this to
 * fr_plant_step bit for bit. */

/* m plants with equal substeps and T, no pushes (dist_tau[1] == 0) */
static void plant_step_lanes(fr_plant *const *pl, const double *tau_in, int m, double T)
{
    double tau[FR_BATCH_MAX_LANES], s[FR_BATCH_MAX_LANES], c[FR_BATCH_MAX_LANES];
    double k1[FR_BATCH_MAX_LANES][4], k2[FR_BATCH_MAX_LANES][4];
    double k3[FR_BATCH_MAX_LANES][4], k4[FR_BATCH_MAX_LANES][4];
    double xt[FR_BATCH_MAX_LANES][4], st[FR_BATCH_MAX_LANES], ct[FR_BATCH_MAX_LANES];
    int n = pl[0]->p.substeps;
    double h = T / n, h2 = 0.5 * h, h6 = h / 6.0;
    for (int l = 0; l < m; l++) {
        tau[l] = fr_plant_clamp_tau(tau_in[l], pl[l]->p.tau_max_nm);
        s[l] = sin(pl[l]->x[1]);
        c[l] = cos(pl[l]->x[1]);
    }
    for (int k = 0; k < n; k++) {
        for (int l = 0; l < m; l++)
            fr_plant_deriv_arm(pl[l], pl[l]->x, s[l], c[l], tau[l], k1[l]);
        for (int l = 0; l < m; l++) {
            const double *x = pl[l]->x;
            for (int i = 0; i < 4; i++)
                xt[l][i] = x[i] + h2 * k1[l][i];
            fr_plant_rotate(s[l], c[l], xt[l][1] - x[1], &st[l], &ct[l]);
        }
        for (int l = 0; l < m; l++)
            fr_plant_deriv_arm(pl[l], xt[l], st[l], ct[l], tau[l], k2[l]);
        for (int l = 0; l < m; l++) {
            const double *x = pl[l]->x;
            for (int i = 0; i < 4; i++)
                xt[l][i] = x[i] + h2 * k2[l][i];
            fr_plant_rotate(s[l], c[l], xt[l][1] - x[1], &st[l], &ct[l]);
        }
        for (int l = 0; l < m; l++)
            fr_plant_deriv_arm(pl[l], xt[l], st[l], ct[l], tau[l], k3[l]);
        for (int l = 0; l < m; l++) {
            const double *x = pl[l]->x;
            for (int i = 0; i < 4; i++)
                xt[l][i] = x[i] + h * k3[l][i];
            fr_plant_rotate(s[l], c[l], xt[l][1] - x[1], &st[l], &ct[l]);
        }
        for (int l = 0; l < m; l++)
            fr_plant_deriv_arm(pl[l], xt[l], st[l], ct[l], tau[l], k4[l]);
        for (int l = 0; l < m; l++) {
            double *x = pl[l]->x;
            double q2 = x[1];
            for (int i = 0; i < 4; i++)
                x[i] += h6 * (k1[l][i] + 2.0 * k2[l][i] + 2.0 * k3[l][i] + k4[l][i]);
            fr_plant_rotate(s[l], c[l], x[1] - q2, &st[l], &ct[l]);
            s[l] = st[l];
            c[l] = ct[l];
        }
    }
    for (int l = 0; l < m; l++)
        pl[l]->t += T;
}

void fr_plant_step_lanes(fr_plant *const *plants, const double *tau, int m, double T)
{
    int same = m >= 1 && m <= FR_BATCH_MAX_LANES;
    for (int l = 1; same && l < m; l++)
        same = plants[l]->p.substeps == plants[0]->p.substeps;
    for (int l = 0; same && l < m; l++)
        same = plants[l]->dist_tau[1] == 0.0;
    if (same) {
        plant_step_lanes(plants, tau, m, T);
        return;
    }
    for (int l = 0; l < m; l++)
        fr_plant_step(plants[l], tau[l], T);
}

/* ---- the indexes, accumulated tick by tick ------------------------------------ */
typedef struct {
    fr_loop *L;
    fr_bsim *b;
    const fr_batch_exp *e;
    fr_batch_result *r;
    double lo, hi;        /* the window with metrics.py's WINDOW_TOL_S */
    uint64_t nw;          /* samples in the window so far */
    double t_prev, ae_prev, se_prev, ts_prev;
    double iae, ise, tsq;
    double t_first, su, suu, s_iae, su_iae, s_ise, su_ise;
    /* the run's phases (swing-up runs: engine/swingup.free_run's chunks) */
    int phase;
    uint64_t done;        /* ticks run */
    uint64_t chunk_end;   /* the phase is looked at again when done reaches this */
    uint64_t caught_at;   /* the tick count of the first catch, UINT64_MAX before */
    uint64_t ld_start;    /* done when the let-down began */
    uint64_t first_swing; /* the record tick of the first swing-up tick */
    uint64_t fell_tick;   /* the record tick of the push's fall */
    double dur, t_end;    /* duration (s); last t engaged within it */
    int have_swing;
} fr_lane;

enum { PH_PLAIN, PH_SWING, PH_RUN, PH_LETDOWN, PH_DISARM, PH_DONE };

#define FR_WINDOW_TOL_S 1e-9 /* engine/metrics.py WINDOW_TOL_S */

/* the swing-up figures of engine/swingup.summary, and the push's fall and
 * re-catch, from one tick's record */
static void lane_swingup(fr_lane *ln, const fr_record *rec, double a, int before_catch)
{
    fr_batch_result *r = ln->r;
    uint32_t f = rec->flags;
    double T = ln->b->T;
    if (f & FR_RECF_SWINGUP) {
        if (!ln->have_swing) {
            ln->have_swing = 1;
            ln->first_swing = rec->tick;
            r->su_q1_max_rad = r->su_tau_max_nm = 0.0;
        }
        if (fabs(rec->q1_m) > r->su_q1_max_rad || isnan(rec->q1_m))
            r->su_q1_max_rad = fabs(rec->q1_m);
        if (a > r->su_tau_max_nm || isnan(a))
            r->su_tau_max_nm = a;
    }
    if (f & FR_RECF_CAUGHT) {
        if (!r->caught && ln->have_swing)
            r->time_to_catch_s = (double)(rec->tick - ln->first_swing) * T;
        r->caught = 1;
        r->catches++;
        if (!isnan(r->push_fell_t_s) && isnan(r->recatch_s))
            r->recatch_s = (double)(rec->tick - ln->fell_tick) * T;
    }
    if (f & FR_RECF_FELL) {
        r->falls++;
        const fr_batch_exp *e = ln->e;
        if (e->push_ticks && ln->caught_at != UINT64_MAX &&
            ln->done >= ln->caught_at + e->push_tick && isnan(r->push_fell_t_s)) {
            r->push_fell_t_s = rec->t;
            ln->fell_tick = rec->tick;
        }
    }
    if (f & FR_RECF_RESTED)
        r->let_down_rested = 1;
    if (rec->state == FR_STATE_ENGAGED && !before_catch && rec->t <= ln->dur + 1e-9)
        ln->t_end = rec->t;
}

static void lane_add(fr_lane *ln, const fr_record *rec)
{
    fr_batch_result *r = ln->r;
    double a = fabs(rec->tau);
    if (a > r->peak_tau_nm)
        r->peak_tau_nm = a;
    if ((rec->flags & FR_RECF_TRIPPED) && r->trip_tick == UINT64_MAX) {
        r->trip_tick = rec->tick;
        r->trip_t_s = rec->t;
    }
    double t = rec->t;
    /* experiment.run_window leaves out the swing-up before the first catch
     * (flagged, t = 0) */
    int before_catch = (rec->flags & FR_RECF_SWINGUP) && t == 0.0;
    if (r->su_run)
        lane_swingup(ln, rec, a, before_catch);
    /* experiment.run_window: engaged ticks only (t <= duration_s follows
     * from t2 <= duration_s, a config check) */
    if (rec->state != FR_STATE_ENGAGED || before_catch || !(t >= ln->lo && t <= ln->hi))
        return;
    if (a > r->peak_tau_window_nm)
        r->peak_tau_window_nm = a;
    double e1 = rec->qd1 - rec->q1, e2 = -rec->q2;
    double ae = fabs(e1) + fabs(e2);
    double se = e1 * e1 + e2 * e2;
    double ts = rec->tau * rec->tau;
    if (ln->nw == 0) {
        ln->t_first = t;
    } else {
        double dt = t - ln->t_prev;
        ln->iae += 0.5 * (ae + ln->ae_prev) * dt;
        ln->ise += 0.5 * (se + ln->se_prev) * dt;
        ln->tsq += 0.5 * (ts + ln->ts_prev) * dt;
    }
    ln->t_prev = t;
    ln->ae_prev = ae;
    ln->se_prev = se;
    ln->ts_prev = ts;
    ln->nw++;
    /* the fit lines: least squares of IAE(t), ISE(t) on u = t - t_first */
    double u = t - ln->t_first;
    ln->su += u;
    ln->suu += u * u;
    ln->s_iae += ln->iae;
    ln->su_iae += u * ln->iae;
    ln->s_ise += ln->ise;
    ln->su_ise += u * ln->ise;
}

static void fit(double n, double su, double suu, double sy, double suy, double t0,
                double *m, double *b)
{
    double mu = su / n, my = sy / n;
    double cuu = suu - su * mu, cuy = suy - su * my;
    *m = cuy / cuu;
    *b = my - *m * mu - *m * t0;
}

static void lane_finish(fr_lane *ln)
{
    fr_batch_result *r = ln->r;
    r->state = ln->L->state;
    r->trip_cause = ln->L->cause;
    r->n_window = ln->nw;
    r->ticks = ln->done;
    if (r->su_run)
        r->completed = r->state != FR_STATE_TRIPPED && !isnan(ln->t_end) &&
                       ln->t_end >= ln->dur - 1e-9;
    if (ln->nw < 2)
        return; /* the indexes stay NaN: the window held fewer than two samples */
    double span = ln->e->window_s[1] - ln->e->window_s[0];
    r->mav_e = ln->iae / span;
    r->rms_e = sqrt(ln->ise / span);
    r->rms_tau = sqrt(ln->tsq / span);
    r->iae = ln->iae;
    r->ise = ln->ise;
    double n = (double)ln->nw;
    fit(n, ln->su, ln->suu, ln->s_iae, ln->su_iae, ln->t_first, &r->iae_fit_m, &r->iae_fit_b);
    fit(n, ln->su, ln->suu, ln->s_ise, ln->su_ise, ln->t_first, &r->ise_fit_m, &r->ise_fit_b);
}

static void result_init(fr_batch_result *r)
{
    memset(r, 0, sizeof *r);
    r->mav_e = r->rms_e = r->rms_tau = r->iae = r->ise = NAN;
    r->iae_fit_m = r->iae_fit_b = r->ise_fit_m = r->ise_fit_b = NAN;
    r->trip_t_s = NAN;
    r->trip_tick = UINT64_MAX;
    r->time_to_catch_s = r->su_q1_max_rad = r->su_tau_max_nm = NAN;
    r->push_fell_t_s = r->recatch_s = NAN;
}

static int lane_open(fr_lane *ln, const fr_batch_exp *e, fr_batch_result *r)
{
    memset(ln, 0, sizeof *ln);
    ln->e = e;
    ln->r = r;
    result_init(r);
    if (e->window_s[0] >= e->window_s[1] || !(e->n_ticks >= 1))
        return FR_EINVAL;
    fr_bsim *s = calloc(1, sizeof *s);
    if (!s)
        return FR_ENOMEM;
    int rc = fr_plant_init(&s->plant, &e->plant);
    if (rc == FR_OK && (!(e->loop.period_s > 0.0) || !isfinite(e->loop.period_s)))
        rc = FR_EINVAL;
    if (rc != FR_OK) {
        free(s);
        return rc;
    }
    s->base.ops = &bsim_ops;
    s->T = e->loop.period_s;
    rc = fr_loop_new(&e->loop, &e->safety, &s->base, &ln->L);
    if (rc != FR_OK) {
        free(s);
        return rc;
    }
    ln->b = s;
    ln->lo = e->window_s[0] - FR_WINDOW_TOL_S;
    ln->hi = e->window_s[1] + FR_WINDOW_TOL_S;
    ln->caught_at = UINT64_MAX;
    ln->dur = (double)(e->n_ticks - 1) * s->T;
    ln->t_end = NAN;
    if (e->loop.su.start == FR_SU_START) {
        r->su_run = 1;
        ln->phase = PH_SWING;
        ln->chunk_end = e->su_give_up_ticks < FR_BATCH_SU_CHUNK ? e->su_give_up_ticks
                                                                : FR_BATCH_SU_CHUNK;
        if (ln->chunk_end == 0)
            ln->phase = PH_DONE;
    } else {
        ln->phase = PH_PLAIN;
        ln->chunk_end = e->n_ticks;
    }
    fr_loop_arm(ln->L);
    return FR_OK;
}

static uint64_t chunk(uint64_t left)
{
    return left < FR_BATCH_SU_CHUNK ? left : FR_BATCH_SU_CHUNK;
}

static void to_let_down(fr_lane *ln)
{
    const fr_batch_exp *e = ln->e;
    if (e->loop.su.let_down && ln->L->state == FR_STATE_ENGAGED && e->su_let_down_ticks) {
        fr_loop_let_down(ln->L);
        ln->phase = PH_LETDOWN;
        ln->ld_start = ln->done;
        ln->chunk_end = ln->done + chunk(e->su_let_down_ticks);
    } else {
        ln->phase = PH_DONE;
    }
}

/* at the end of a chunk: what engine/swingup.free_run does next */
static void lane_next(fr_lane *ln)
{
    const fr_batch_exp *e = ln->e;
    int engaged = ln->L->state == FR_STATE_ENGAGED;
    switch (ln->phase) {
    case PH_SWING:
        if (ln->caught_at != UINT64_MAX) {
            uint64_t end = ln->caught_at + e->n_ticks;
            if (end > ln->done && engaged) {
                ln->phase = PH_RUN;
                ln->chunk_end = end;
            } else {
                to_let_down(ln);
            }
        } else if (ln->done < e->su_give_up_ticks && engaged) {
            ln->chunk_end = ln->done + chunk(e->su_give_up_ticks - ln->done);
        } else if (engaged) {
            fr_loop_disarm(ln->L); /* given up: the zero-torque tick that disarms */
            ln->phase = PH_DISARM;
            ln->chunk_end = ln->done + 1;
        } else {
            ln->phase = PH_DONE;
        }
        break;
    case PH_RUN:
        to_let_down(ln);
        break;
    case PH_LETDOWN: {
        uint64_t n = ln->done - ln->ld_start;
        if (engaged && n < e->su_let_down_ticks)
            ln->chunk_end = ln->done + chunk(e->su_let_down_ticks - n);
        else
            ln->phase = PH_DONE;
        break;
    }
    default:
        ln->phase = PH_DONE;
    }
}

/* one tick of a lane; its plant is stepped by the caller */
static void lane_tick(fr_lane *ln)
{
    fr_record rec;
    const fr_batch_exp *e = ln->e;
    if (ln->caught_at != UINT64_MAX && e->push_ticks) {
        uint64_t p0 = ln->caught_at + e->push_tick;
        ln->b->plant.dist_tau[1] =
            ln->done >= p0 && ln->done - p0 < e->push_ticks &&
                    ln->done < ln->caught_at + e->n_ticks
                ? e->push_tau_nm
                : 0.0;
    }
    fr_loop_tick(ln->L, 0, &rec);
    if ((rec.flags & FR_RECF_ENGAGED) && ln->caught_at == UINT64_MAX && ln->r->su_run)
        ln->caught_at = ln->done;
    lane_add(ln, &rec);
    ln->done++;
}

static void lane_close(fr_lane *ln)
{
    if (ln->L)
        fr_loop_free(ln->L);
    if (ln->b)
        free(ln->b);
    ln->L = NULL;
    ln->b = NULL;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int fr_batch_run(const fr_batch_exp *exps, size_t n, int lanes, fr_batch_result *out,
                 double *wall_s)
{
    if (lanes < 1 || lanes > FR_BATCH_MAX_LANES || (n && (!exps || !out)))
        return FR_EINVAL;
    double t0 = now_s();
    fr_lane ln[FR_BATCH_MAX_LANES];
    for (size_t g = 0; g < n; g += (size_t)lanes) {
        int k = (n - g) < (size_t)lanes ? (int)(n - g) : lanes;
        for (int l = 0; l < k; l++)
            out[g + l].status = lane_open(&ln[l], &exps[g + l], &out[g + l]);
        for (;;) {
            fr_plant *pl[FR_BATCH_MAX_LANES];
            double tau[FR_BATCH_MAX_LANES], T[FR_BATCH_MAX_LANES];
            int m = 0, same_T = 1;
            for (int l = 0; l < k; l++) {
                if (!ln[l].L)
                    continue;
                while (ln[l].phase != PH_DONE && ln[l].done >= ln[l].chunk_end)
                    lane_next(&ln[l]);
                if (ln[l].phase == PH_DONE)
                    continue;
                lane_tick(&ln[l]);
                pl[m] = &ln[l].b->plant;
                tau[m] = ln[l].b->tau;
                T[m] = ln[l].b->T;
                same_T = same_T && T[m] == T[0];
                m++;
            }
            if (!m)
                break;
            if (same_T)
                fr_plant_step_lanes(pl, tau, m, T[0]);
            else
                for (int j = 0; j < m; j++)
                    fr_plant_step(pl[j], tau[j], T[j]);
        }
        for (int l = 0; l < k; l++) {
            if (ln[l].L)
                lane_finish(&ln[l]);
            lane_close(&ln[l]);
        }
    }
    if (wall_s)
        *wall_s = now_s() - t0;
    return FR_OK;
}
