/* alloc_probe_batch.c -- counts the allocations of fr_batch_run (batch.c)
 * for 6 experiments of 1 000 ticks and of 20 000 ticks, 4 lanes, while the
 * malloc_count shim is armed: the same count for both (setup per
 * experiment, nothing per tick).  Prints JSON. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#include "batch.h"

static void (*shim_arm)(int);
static unsigned long (*shim_count)(void);
static void (*shim_reset)(void);

static void setup(fr_batch_exp *e, uint64_t ticks)
{
    static const double th[9] = {0.0619, 0.0149, 0.0185, 0.0131, 0.5076,
                                 0.0083, 0.0007, 0.0188, 0.0087};
    *e = (fr_batch_exp){0};
    for (int i = 0; i < 9; i++)
        e->loop.model.theta[i] = e->plant.model.theta[i] = th[i];
    e->loop.model.beta = e->plant.model.beta = 100.0;
    e->loop.period_s = 1e-3;
    e->loop.ctrl.kind = FR_CTRL_FL;
    e->loop.ctrl.fl = (fr_fl_gains){2.0, 6.0, 8.0};
    e->loop.vel.method = FR_VEL_DIFFERENCE;
    e->loop.ref = (fr_ref_params){.shape = FR_REF_SINE, .amplitude_rad = 1.0, .omega_rad_s = 2.5};
    e->plant.substeps = 10;
    e->plant.counts_per_rev = 4000;
    e->plant.tau_max_nm = 10.0;
    e->safety.q2_limit_rad = 0.5;
    e->safety.tau_max_nm = 10.0;
    e->n_ticks = ticks;
    e->window_s[0] = 0.5;
    e->window_s[1] = (double)(ticks - 1) * 1e-3;
}

static unsigned long count(uint64_t ticks, uint32_t *state)
{
    fr_batch_exp e[6];
    fr_batch_result r[6];
    for (int i = 0; i < 6; i++)
        setup(&e[i], ticks);
    shim_reset();
    shim_arm(1);
    double wall;
    int rc = fr_batch_run(e, 6, 4, r, &wall);
    shim_arm(0);
    if (rc != FR_OK || r[5].status != FR_OK || r[5].ticks != ticks)
        exit(3);
    *state = r[5].state;
    return shim_count();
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
    uint32_t s1, s2;
    unsigned long a = count(1000, &s1), b = count(20000, &s2);
    printf("{\"allocs_1000\": %lu, \"allocs_20000\": %lu, \"armed\": %d}\n", a, b,
           s1 == FR_STATE_ENGAGED && s2 == FR_STATE_ENGAGED);
    return 0;
}
