/* alloc_probe.c -- runs the loop over the sim backend in free-run (20 000
 * ticks) and on the real-time thread (>= 10 000 ticks at 200 us) while the
 * malloc_count shim is armed, and prints what it counted as JSON. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "furuta.h"

static void (*shim_arm)(int);
static unsigned long (*shim_count)(void);
static void (*shim_reset)(void);

static void setup_params(fr_loop_params *lp, fr_plant_params *pp,
                         fr_safety_params *sp, double period)
{
    static const double th[9] = {0.0619, 0.0149, 0.0185, 0.0131, 0.5076,
                                 0.0083, 0.0007, 0.0188, 0.0087};
    *lp = (fr_loop_params){0};
    *pp = (fr_plant_params){0};
    *sp = (fr_safety_params){0};
    for (int i = 0; i < 9; i++)
        lp->model.theta[i] = pp->model.theta[i] = th[i];
    lp->model.beta = pp->model.beta = 100.0;
    lp->period_s = period;
    lp->ctrl.kind = FR_CTRL_FL;
    lp->ctrl.fl = (fr_fl_gains){2.0, 6.0, 8.0};
    lp->vel.method = FR_VEL_DIFFERENCE;
    lp->ref = (fr_ref_params){FR_REF_SINE, 1.0, 1.0, 0.0};
    pp->substeps = 10;
    pp->counts_per_rev = 4000;
    pp->tau_max_nm = 10.0;
    sp->q2_limit_rad = 0.5;
    sp->tau_max_nm = 10.0;
    sp->stuck_limit_rad = 0.15; /* the stuck-encoder model runs every tick */
}

/* a sim backend, an armed loop over it and a ring: all set up before the
 * shim is armed */
static fr_loop *make_loop(double period, fr_backend **b, fr_ring **r)
{
    fr_loop_params lp;
    fr_plant_params pp;
    fr_safety_params sp;
    setup_params(&lp, &pp, &sp, period);
    fr_loop *L;
    if (fr_sim_open(&pp, lp.period_s, b) || fr_loop_new(&lp, &sp, *b, &L) ||
        fr_ring_create(NULL, 1u << 15, r))
        exit(2);
    fr_loop_attach_ring(L, *r);
    fr_loop_arm(L);
    return L;
}

static unsigned long freerun(void)
{
    fr_backend *b;
    fr_ring *r;
    fr_loop *L = make_loop(1e-3, &b, &r);
    double wall;
    shim_reset();
    shim_arm(1);
    fr_loop_run(L, 20000, NULL, &wall);
    shim_arm(0);
    unsigned long n = shim_count();
    if (fr_loop_ticks(L) != 20000 || fr_loop_state(L) != FR_STATE_ENGAGED)
        exit(3);
    fr_loop_free(L);
    fr_ring_close(r);
    fr_backend_close(b);
    return n;
}

static unsigned long realtime(uint64_t *ticks)
{
    fr_backend *b;
    fr_ring *r;
    fr_loop *L = make_loop(200e-6, &b, &r);
    fr_rt_params rp = {.priority = 50, .cpu = -1, .stack_kib = 256,
                       .require_realtime = 0, .hold_dma_latency = 0};
    fr_rt_info info;
    if (fr_rt_start(L, &rp, &info) != FR_OK)
        exit(4);
    /* the thread is in its loop: count from here on, while main only
     * sleeps and reads an atomic counter */
    shim_reset();
    shim_arm(1);
    uint64_t start = fr_loop_ticks(L);
    struct timespec ts = {0, 20 * 1000 * 1000};
    while (fr_loop_ticks(L) - start < 10000)
        nanosleep(&ts, NULL);
    shim_arm(0);
    unsigned long n = shim_count();
    *ticks = fr_loop_ticks(L) - start;
    fr_rt_stop(L);
    fr_loop_free(L);
    fr_ring_close(r);
    fr_backend_close(b);
    return n;
}

int main(void)
{
    shim_arm = (void (*)(int))dlsym(RTLD_DEFAULT, "shim_arm");
    shim_count = (unsigned long (*)(void))dlsym(RTLD_DEFAULT, "shim_count");
    shim_reset = (void (*)(void))dlsym(RTLD_DEFAULT, "shim_reset");
    if (!shim_arm || !shim_count || !shim_reset) {
        fprintf(stderr, "run with LD_PRELOAD=malloc_count.so\n");
        return 1;
    }
    /* the control: the shim does see an allocation */
    shim_reset();
    shim_arm(1);
    void *volatile p = malloc(32);
    shim_arm(0);
    free(p);
    unsigned long control = shim_count();

    unsigned long fr = freerun();
    uint64_t ticks = 0;
    unsigned long rt = realtime(&ticks);
    printf("{\"control_allocs\": %lu, \"freerun_allocs\": %lu, \"freerun_ticks\": 20000, "
           "\"rt_allocs\": %lu, \"rt_ticks\": %llu}\n",
           control, fr, rt, (unsigned long long)ticks);
    return 0;
}
