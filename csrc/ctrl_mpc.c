/* ctrl_mpc.c -- the constrained linear MPC's QP solved in the tick:
 * accelerated projected gradient on the condensed, box-constrained QP of
 * furuta_rt/controllers/mpc.py (the reasons for the method are there), warm
 * started, with a fixed iteration budget and the LQR law as the fall-back.
 * Everything on the stack, sized FR_MPC_MAX_N: nothing allocates. */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <time.h>

#include "controller.h"

static int fr_mpc_check(const fr_mpc_params *m)
{
    if (m->horizon < 1 || m->horizon > FR_MPC_MAX_N || m->max_iter < 1 ||
        m->block < 1)
        return FR_EINVAL;
    if (!(isfinite(m->tol) && m->tol > 0.0) ||
        !(isfinite(m->tau_max_nm) && m->tau_max_nm > 0.0) ||
        !(isfinite(m->step) && m->step > 0.0) ||
        !(isfinite(m->momentum) && m->momentum >= 0.0 && m->momentum < 1.0))
        return FR_EINVAL;
    if (!fr_all_finite(m->lqr.K, 4) || !fr_all_finite(m->lqr.ff, 3) ||
        !fr_all_finite(m->lqr.xr, 2))
        return FR_EINVAL;
    int N = m->horizon;
    return fr_all_finite(m->H, N * N) && fr_all_finite(m->F, N * 4) ? FR_OK : FR_EINVAL;
}

static void fr_mpc_reset(fr_mpc_state *s)
{
    s->primed = 0;
    s->phase = 0;
    /* fr_ctrl_solve.fallbacks counts for the life of the loop */
}

static inline double clampd(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

/* the solve's time, iterations and fall-back go to *solve */
static double fr_mpc_step(const fr_params *p, const fr_mpc_params *m, fr_mpc_state *s,
                          fr_ctrl_solve *solve, const fr_ctrl_in *in)
{
    int64_t t0 = now_ns();
    const int N = m->horizon;
    const double *xr = m->lqr.xr;
    const double e[4] = {in->q[0] - in->qd1, in->q[1] - xr[0] * in->ddqd1,
                         in->dq[0] - in->dqd1, in->dq[1] - xr[1] * in->dqd1};
    /* the feedforward: the LQR law's own, at zero error */
    fr_ctrl_in ref = *in;
    ref.q[0] = in->qd1;
    ref.q[1] = xr[0] * in->ddqd1;
    ref.dq[0] = in->dqd1;
    ref.dq[1] = xr[1] * in->dqd1;
    const double uff = fr_lqr_step(p, &m->lqr, &ref);
    const double tmax = m->tau_max_nm;
    const double lo = -tmax - uff, hi = tmax - uff;

    double f[FR_MPC_MAX_N], v[FR_MPC_MAX_N], vp[FR_MPC_MAX_N], y[FR_MPC_MAX_N];
    for (int i = 0; i < N; i++) {
        const double *Fi = &m->F[i * 4];
        f[i] = Fi[0] * e[0] + Fi[1] * e[1] + Fi[2] * e[2] + Fi[3] * e[3];
    }
    /* warm start: the last sequence, shifted by one move (its last move
     * repeated) once a move's block of ticks has passed; cold: the LQR
     * law's first move held */
    if (s->primed) {
        int shift = ++s->phase >= m->block;
        if (shift)
            s->phase = 0;
        for (int i = 0; i < N; i++)
            v[i] = s->u[shift && i + 1 < N ? i + 1 : i] - uff;
    } else {
        double u0 = fr_lqr_step(p, &m->lqr, in) - uff;
        for (int i = 0; i < N; i++)
            v[i] = u0;
    }
    for (int i = 0; i < N; i++) {
        v[i] = clampd(v[i], lo, hi);
        vp[i] = v[i];
    }

    const double a = m->step, b = m->momentum;
    uint32_t it = 0;
    int converged = 0;
    while (it < (uint32_t)m->max_iter) {
        it++;
        for (int i = 0; i < N; i++)
            y[i] = v[i] + b * (v[i] - vp[i]);
        double moved = 0.0;
        for (int i = 0; i < N; i++) {
            /* four partial sums: the row's product is latency-bound with one */
            const double *Hi = &m->H[i * N];
            double g0 = f[i], g1 = 0.0, g2 = 0.0, g3 = 0.0;
            int j = 0;
            for (; j + 3 < N; j += 4) {
                g0 += Hi[j] * y[j];
                g1 += Hi[j + 1] * y[j + 1];
                g2 += Hi[j + 2] * y[j + 2];
                g3 += Hi[j + 3] * y[j + 3];
            }
            for (; j < N; j++)
                g0 += Hi[j] * y[j];
            double g = (g0 + g1) + (g2 + g3);
            double vn = clampd(y[i] - a * g, lo, hi);
            double d = fabs(vn - y[i]);
            if (d > moved)
                moved = d;
            vp[i] = v[i];
            v[i] = vn;
        }
        if (moved <= m->tol) {
            converged = 1;
            break;
        }
    }

    double tau;
    for (int i = 0; i < N; i++)
        s->u[i] = v[i] + uff;
    s->primed = 1;
    if (converged) {
        tau = s->u[0];
        solve->fell_back = 0;
    } else {
        tau = fr_lqr_step(p, &m->lqr, in);
        solve->fell_back = 1;
        solve->fallbacks++;
    }
    /* never outside the bound (the sum v + uff may round past it) */
    tau = clampd(tau, -tmax, tmax);
    solve->iters = it;
    solve->ns = now_ns() - t0;
    return tau;
}

/* ---- the kind's operations (controller.h) ---- */
static int mpc_check(const fr_ctrl_params *c)
{
    return fr_mpc_check(&c->mpc);
}

static void mpc_reset(const fr_ctrl_params *c, fr_ctrl_state *s, double T)
{
    (void)c, (void)T;
    fr_mpc_reset(&s->mpc);
}

static double mpc_step(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                       const fr_ctrl_in *in, double *y)
{
    (void)y;
    return fr_mpc_step(p, &c->mpc, &s->mpc, &s->solve, in);
}

static const fr_ctrl_ops mpc_ops = {FR_CTRL_MPC, 0, mpc_check, mpc_reset, mpc_step};
FR_CTRL_REGISTER(mpc_ops);
