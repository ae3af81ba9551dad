/* vecenv.c -- N reinforcement-learning environments stepped in one call
 * (the contract is vecenv.h).
 *
 * Each environment is an fr_loop (loop.c's fr_loop_tick, unchanged: the
 * velocity estimate, reference, controller, hard limits and records of
 * every other clock mode) over a plant of plant.c behind the small backend
 * below.  Its controller is the spec's own kind plus the agent's torque:
 * written here into the loop's fr_ctrl_params.external_tau_nm before each
 * tick, which controller.c adds to whatever the kind commands.  As in batch.c, the ticks of up to
 * FR_BATCH_MAX_LANES environments advance together and their plants take
 * each RK4 stage side by side (fr_plant_step_lanes, bit for bit
 * fr_plant_step); so N environments stepped here are, number for number,
 * N environments stepped one at a time.
 *
 * What the action is, in time: the observation of a step is the record of
 * its last tick (read, estimate, write); the next action is applied from the
 * tick after it, held for ticks_per_step ticks (plus delay_ticks, an action
 * delay).  This is what a policy outside the tick sees on the rig.
 *
 * Setup side: a reset allocates (a loop); a step does not.               */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "backend.h"
#include "loop_internal.h"
#include "vecenv.h"

/* ---- the plant behind the backend interface ------------------------------
 * read measures; write records the torque; the step advances every plant
 * after its tick, with the amplifier's gain and offset applied. */
typedef struct {
    fr_backend base; /* first */
    fr_plant plant;
    double tau;      /* the torque the last tick wrote */
    double count;    /* one encoder count (rad; 0: exact encoders) */
} venv_bk;

/* fr_plant_measure's reading (fr_quantize: count * floor(q / count + 0.5),
 * its 2 pi / counts_per_rev divided out once at the reset, not per joint and
 * tick: the same numbers, one division fewer in the tick's chain) */
static int bk_read(fr_backend *b, double q_m[2], double q_true[2])
{
    venv_bk *s = (venv_bk *)b;
    const double *x = s->plant.x, d = s->count;
    if (d > 0.0) {
        q_m[0] = d * floor(x[0] / d + 0.5);
        q_m[1] = d * floor(x[1] / d + 0.5);
    } else {
        q_m[0] = x[0];
        q_m[1] = x[1];
    }
    q_true[0] = x[0];
    q_true[1] = x[1];
    return FR_OK;
}

static int bk_write(fr_backend *b, double tau)
{
    b->last_tau = tau;
    ((venv_bk *)b)->tau = tau;
    return FR_OK;
}

static int bk_safe_off(fr_backend *b)
{
    b->last_tau = 0.0;
    ((venv_bk *)b)->tau = 0.0;
    return FR_OK;
}

static void bk_close(fr_backend *b) { (void)b; }

static const fr_backend_ops bk_ops = {
    "vecenv-sim", FR_BK_VIRTUAL_TIME, bk_read, bk_write, bk_safe_off, bk_close, NULL,
};

/* ---- one environment --------------------------------------------------------- */
typedef struct {
    venv_bk b;
    fr_loop *L;
    double T;
    uint32_t delay;
    double gain, offset;
    double scale;                          /* N*m per unit action */
    double end_t;                          /* truncated from this t (inf: never) */
    double w[6];                           /* the reward's weights */
    double a;                              /* the step's action */
    double action;                         /* the torque being written */
    double hist[FR_VENV_MAX_DELAY + 1];    /* the actions of the last ticks */
    uint64_t n;                            /* ticks since the reset */
    int running;
} venv_env;

struct fr_venv {
    int n;
    uint32_t ticks_per_step;
    venv_env *env;
    /* the loops' reference q_d1(k T), tabulated at the first reset for all
     * (ref_table) */
    fr_ref_out *ref_tab;
    uint64_t ref_n;
    fr_ref_params ref_of;
    double ref_T;
};

/* at most this many ticks of the reference are tabulated (24 B each) */
#define VENV_REF_MAX 65536

/* the reference of the loops, evaluated once for all of them: q_d1(t) was
 * a sincos of every tick of every environment (7 % of a swinging
 * pendulum's tick), the same numbers each episode.  The first reset
 * tabulates its spec's reference over its episode (fr_ref_eval at t = k T,
 * as the tick evaluates it: loop_internal.h); a loop of that reference and
 * period reads the table, any other (or past the table, or without the
 * memory) evaluates its own.  The table lives as long as the vector env. */
static void ref_table(fr_venv *v, fr_loop *L, const fr_venv_spec *spec)
{
    const fr_ref_params *ref = &spec->loop.ref;
    double T = spec->loop.period_s;
    if (!v->ref_tab) {
        double n = spec->episode_s > 0.0
                       ? ceil(spec->episode_s / T) + v->ticks_per_step + FR_VENV_MAX_DELAY
                       : VENV_REF_MAX;
        uint64_t m = n < VENV_REF_MAX ? (uint64_t)n : VENV_REF_MAX;
        fr_ref_out *tab = malloc((size_t)m * sizeof *tab);
        if (!tab)
            return;
        for (uint64_t k = 0; k < m; k++)
            fr_ref_eval(ref, (double)k * T, &tab[k]);
        v->ref_tab = tab;
        v->ref_n = m;
        memcpy(&v->ref_of, ref, sizeof *ref);
        v->ref_T = T;
    }
    /* the same bytes: the same reference (a mismatch only costs the table) */
    if (memcmp(ref, &v->ref_of, sizeof *ref) == 0 && T == v->ref_T) {
        L->ref_tab = v->ref_tab;
        L->ref_tab_n = v->ref_n;
    }
}

int fr_venv_new(int n, uint32_t ticks_per_step, fr_venv **out)
{
    if (n < 1 || ticks_per_step < 1 || !out)
        return FR_EINVAL;
    fr_venv *v = calloc(1, sizeof *v);
    if (!v)
        return FR_ENOMEM;
    v->env = calloc((size_t)n, sizeof *v->env);
    if (!v->env) {
        free(v);
        return FR_ENOMEM;
    }
    v->n = n;
    v->ticks_per_step = ticks_per_step;
    *out = v;
    return FR_OK;
}

void fr_venv_free(fr_venv *v)
{
    if (!v)
        return;
    for (int i = 0; i < v->n; i++)
        if (v->env[i].L)
            fr_loop_free(v->env[i].L);
    free(v->env);
    free(v->ref_tab);
    free(v);
}

/* the torque this tick's controller adds: the action of delay ticks ago */
static void put_action(venv_env *e)
{
    uint32_t m = FR_VENV_MAX_DELAY + 1;
    e->hist[e->n % m] = e->action;
    e->L->p.ctrl.external_tau_nm = e->n >= e->delay ? e->hist[(e->n - e->delay) % m] : 0.0;
}

static double plant_tau(const venv_env *e) { return e->gain * e->b.tau + e->offset; }

/* the step's reward (vecenv.h) */
static double reward(const venv_env *e, const fr_record *rec)
{
    const double *w = e->w;
    double a = e->a;
    a = !isfinite(a) ? 1.0 : (a > 1.0 ? 1.0 : (a < -1.0 ? -1.0 : a));
    double q1 = rec->q1_m, q2 = rec->q2_m, e1 = rec->qd1 - q1;
    double r = w[0] - w[2] * q1 * q1 - w[3] * q2 * q2 - w[4] * e1 * e1 - w[5] * a * a;
    if (w[1] != 0.0)
        r += w[1] * 0.5 * (1.0 + cos(q2));
    return r;
}

static void out_from(const venv_env *e, const fr_record *rec, fr_venv_out *o)
{
    o->q_m[0] = rec->q1_m;
    o->q_m[1] = rec->q2_m;
    o->dq[0] = rec->dq1_est;
    o->dq[1] = rec->dq2_est;
    o->qd1 = rec->qd1;
    o->dqd1 = rec->dqd1;
    o->ddqd1 = rec->ddqd1;
    o->tau = rec->tau;
    for (int k = 0; k < 4; k++)
        o->x[k] = e->b.plant.x[k];
    o->t = rec->t;
    o->state = rec->state;
    o->trip_cause = rec->trip_cause;
    o->truncated = rec->state == FR_STATE_ENGAGED && rec->t >= e->end_t;
}

int fr_venv_reset(fr_venv *v, int i, const fr_venv_spec *spec, fr_venv_out *out,
                  fr_record *rec)
{
    if (!v || i < 0 || i >= v->n || !spec || !out)
        return FR_EINVAL;
    venv_env *e = &v->env[i];
    e->running = 0;
    if (e->L) {
        fr_loop_free(e->L);
        e->L = NULL;
    }
    memset(out, 0, sizeof *out);
    if (spec->delay_ticks > FR_VENV_MAX_DELAY || !isfinite(spec->torque_gain) ||
        !isfinite(spec->torque_offset_nm) ||
        !(spec->action_scale_nm > 0.0) || !isfinite(spec->action_scale_nm) ||
        !(spec->episode_s >= 0.0) || !isfinite(spec->episode_s))
        return FR_EINVAL;
    for (int k = 0; k < 6; k++)
        if (!isfinite(spec->reward_w[k]))
            return FR_EINVAL;
    fr_loop_params lp = spec->loop;
    lp.ctrl.external_tau_nm = 0.0; /* the actions write it (put_action) */
    memset(&e->b, 0, sizeof e->b);
    int rc = fr_plant_init(&e->b.plant, &spec->plant);
    if (rc != FR_OK)
        return rc;
    e->b.base.ops = &bk_ops;
    /* plant.c's 2 pi, and fr_quantize's division (tests/envs hold the
     * readings to the oracle's quantised state) */
    e->b.count = spec->plant.counts_per_rev > 0
                     ? 6.28318530717958647692 / spec->plant.counts_per_rev
                     : 0.0;
    rc = fr_loop_new(&lp, &spec->safety, &e->b.base, &e->L);
    if (rc != FR_OK) {
        e->L = NULL;
        return rc;
    }
    ref_table(v, e->L, spec);
    e->T = lp.period_s;
    e->delay = spec->delay_ticks;
    e->gain = spec->torque_gain;
    e->offset = spec->torque_offset_nm;
    e->scale = spec->action_scale_nm;
    e->end_t = spec->episode_s > 0.0 ? spec->episode_s - 1e-9 : INFINITY;
    for (int k = 0; k < 6; k++)
        e->w[k] = spec->reward_w[k];
    e->a = 0.0;
    e->action = 0.0;
    memset(e->hist, 0, sizeof e->hist);
    e->n = 0;
    fr_loop_arm(e->L);
    fr_record r;
    put_action(e);
    fr_loop_tick(e->L, 0, &r);
    fr_plant_step(&e->b.plant, plant_tau(e), e->T);
    e->n++;
    out_from(e, &r, out);
    out->ticks = 1;
    out->flags = r.flags;
    out->tau_sq_s = r.tau * r.tau * e->T;
    if (rec)
        *rec = r;
    e->running = r.state == FR_STATE_ENGAGED;
    return FR_OK;
}

int fr_venv_reset_many(fr_venv *v, int m, const int *idx, const fr_venv_spec *spec,
                       const double *x0, fr_venv_out *out)
{
    if (!v || m < 0 || (m && (!idx || !spec || !x0 || !out)))
        return FR_EINVAL;
    fr_venv_spec s = *spec;
    for (int k = 0; k < m; k++) {
        if (idx[k] < 0 || idx[k] >= v->n)
            return FR_EINVAL;
        for (int j = 0; j < 4; j++)
            s.plant.x0[j] = x0[4 * k + j];
        int rc = fr_venv_reset(v, idx[k], &s, &out[idx[k]], NULL);
        if (rc != FR_OK)
            return rc;
    }
    return FR_OK;
}

int fr_venv_reset_drawn(fr_venv *v, int m, const int *idx, const fr_venv_spec *spec,
                        void *const *states, void *const *next_double, const double lo[4],
                        const double span[4], double *x0, fr_venv_out *out)
{
    if (!v || m < 0 || (m && (!idx || !states || !next_double || !lo || !span || !x0)))
        return FR_EINVAL;
    typedef double (*next_fn)(void *);
    for (int k = 0; k < m; k++) {
        int i = idx[k];
        if (i < 0 || i >= v->n || !states[i] || !next_double[i])
            return FR_EINVAL;
        next_fn next = (next_fn)(uintptr_t)next_double[i];
        for (int j = 0; j < 4; j++) {
            double u = next(states[i]);
            x0[4 * k + j] = lo[j] + span[j] * u; /* no FMA: -std=c11 */
        }
    }
    return fr_venv_reset_many(v, m, idx, spec, x0, out);
}

/* one tick of up to FR_BATCH_MAX_LANES running environments, then their
 * plants side by side; an environment that trips stops here */
static void tick_group(fr_venv *v, venv_env **g, fr_venv_out **og, fr_record **rg, int m)
{
    fr_plant *pl[FR_BATCH_MAX_LANES];
    double tau[FR_BATCH_MAX_LANES];
    int same_T = 1;
    for (int l = 0; l < m; l++) {
        venv_env *e = g[l];
        fr_record scratch, *rec = rg[l] ? rg[l] + og[l]->ticks : &scratch;
        put_action(e);
        fr_loop_tick(e->L, 0, rec);
        e->n++;
        og[l]->ticks++;
        og[l]->flags |= rec->flags;
        og[l]->tau_sq_s += rec->tau * rec->tau * e->T;
        if (rec->state != FR_STATE_ENGAGED || og[l]->ticks == v->ticks_per_step) {
            e->running = rec->state == FR_STATE_ENGAGED;
            out_from(e, rec, og[l]); /* x is set again after the plant step */
            og[l]->reward = reward(e, rec);
        }
        pl[l] = &e->b.plant;
        tau[l] = plant_tau(e);
        same_T = same_T && e->T == g[0]->T;
    }
    if (same_T)
        fr_plant_step_lanes(pl, tau, m, g[0]->T);
    else
        for (int l = 0; l < m; l++)
            fr_plant_step(pl[l], tau[l], g[l]->T);
    for (int l = 0; l < m; l++)
        if (!g[l]->running || og[l]->ticks == v->ticks_per_step)
            for (int k = 0; k < 4; k++)
                og[l]->x[k] = pl[l]->x[k];
}

int fr_venv_step(fr_venv *v, const double *action, const uint8_t *active,
                 fr_venv_out *out, fr_record *recs)
{
    if (!v || !action || !out)
        return FR_EINVAL;
    for (int i = 0; i < v->n; i++) {
        if (active && !active[i])
            continue;
        venv_env *e = &v->env[i];
        e->a = action[i];
        e->action = e->scale * action[i];
        out[i].ticks = 0;
        out[i].flags = 0;
        out[i].tau_sq_s = 0.0;
    }
    /* groups of consecutive stepped environments, all ticks of a group
     * before the next group (its plants stay in cache) */
    int i = 0;
    while (i < v->n) {
        venv_env *g[FR_BATCH_MAX_LANES];
        fr_venv_out *og[FR_BATCH_MAX_LANES];
        fr_record *rg[FR_BATCH_MAX_LANES];
        int m = 0;
        for (; i < v->n && m < FR_BATCH_MAX_LANES; i++) {
            venv_env *e = &v->env[i];
            if ((active && !active[i]) || !e->running || !e->L)
                continue;
            g[m] = e;
            og[m] = &out[i];
            rg[m] = recs ? recs + (size_t)i * v->ticks_per_step : NULL;
            m++;
        }
        for (uint32_t k = 0; k < v->ticks_per_step && m > 0; k++) {
            tick_group(v, g, og, rg, m);
            int w = 0; /* keep the environments still running */
            for (int l = 0; l < m; l++)
                if (g[l]->running) {
                    g[w] = g[l];
                    og[w] = og[l];
                    rg[w] = rg[l];
                    w++;
                }
            m = w;
        }
    }
    return FR_OK;
}

int fr_venv_state(const fr_venv *v, int i, double x[4], double *t_s)
{
    if (!v || i < 0 || i >= v->n || !v->env[i].L)
        return FR_EINVAL;
    for (int k = 0; k < 4; k++)
        x[k] = v->env[i].b.plant.x[k];
    if (t_s)
        *t_s = v->env[i].b.plant.t;
    return FR_OK;
}

int fr_venv_step_auto(fr_venv *v, const double *action, const uint8_t *needs_reset,
                      uint8_t *scratch, int *idx, int *n_reset, const fr_venv_spec *spec,
                      void *const *states, void *const *next_double, const double lo[4],
                      const double span[4], double *x0, fr_venv_out *out, fr_record *recs,
                      uint8_t *terminated, uint8_t *truncated)
{
    if (!v || !needs_reset || !scratch || !idx || !n_reset || !terminated || !truncated)
        return FR_EINVAL;
    int m = 0;
    for (int i = 0; i < v->n; i++) {
        scratch[i] = !needs_reset[i];
        if (needs_reset[i])
            idx[m++] = i;
    }
    *n_reset = m;
    int rc = m ? fr_venv_reset_drawn(v, m, idx, spec, states, next_double, lo, span, x0, out)
               : FR_OK;
    if (rc == FR_OK)
        rc = fr_venv_step(v, action, m ? scratch : NULL, out, recs);
    for (int i = 0; i < v->n; i++) {
        terminated[i] = out[i].state != FR_STATE_ENGAGED;
        truncated[i] = out[i].truncated != 0;
    }
    return rc;
}
