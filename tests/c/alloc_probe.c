/* alloc_probe.c -- runs the loop over the sim backend in free-run (20 000
 * ticks) and on the real-time thread (>= 10 000 ticks at 200 us) while the
 * malloc_count shim is armed, and prints what it counted as JSON.
 * `alloc_probe kalman`: with the Kalman velocity estimate (the plant model,
 * switched to the constant-acceleration model half-way through free-run).
 * `alloc_probe mpc FILE_1MS FILE_200US`: with the MPC controller, its
 * fr_ctrl_params read from the files (furuta_rt/design/mpc.py wrote them
 * for the two periods), the warm start, the solve and the fall-back. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "furuta.h"

static void (*shim_arm)(int);
static unsigned long (*shim_count)(void);
static void (*shim_reset)(void);
static int kalman; /* 1: velocity.method kalman */
static fr_ctrl_params mpc_ctrl[2]; /* [1 ms, 200 us] */
static int mpc;                    /* 1: controller.kind mpc */

static void read_ctrl(const char *path, fr_ctrl_params *c)
{
    FILE *f = fopen(path, "rb");
    if (!f || fread(c, sizeof *c, 1, f) != 1)
        exit(6);
    fclose(f);
}

static void kalman_params(fr_vel_params *v, int model)
{
    /* steady-state gains at 1000 counts/rev (furuta_rt/kalman.py) */
    static const double plant[3] = {0.0185, 0.17272528, 0.0};
    static const double accel[3] = {0.10571365, 5.90411853, 164.872816};
    v->method = FR_VEL_KALMAN;
    v->kalman_model = model;
    v->kalman_position = FR_KPOS_FILTERED;
    for (int j = 0; j < 2; j++)
        for (int i = 0; i < 3; i++)
            v->kalman_gain[j][i] = model == FR_KMODEL_PLANT ? plant[i] : accel[i];
}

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
    if (mpc)
        lp->ctrl = mpc_ctrl[period < 5e-4 ? 1 : 0];
    lp->vel.method = FR_VEL_DIFFERENCE;
    if (kalman)
        kalman_params(&lp->vel, FR_KMODEL_PLANT);
    lp->ref = (fr_ref_params){.shape = FR_REF_SINE, .amplitude_rad = 1.0, .omega_rad_s = 1.0};
    pp->substeps = 10;
    pp->counts_per_rev = 4000;
    pp->tau_max_nm = 10.0;
    sp->q2_limit_rad = 0.5;
    sp->tau_max_nm = 10.0;
    sp->stuck_limit_rad = 0.15; /* the stuck-encoder model runs every tick */
    /* the hand-lifted catch: the upright loops engage through it (200 ticks) */
    lp->arming = (fr_arming_params){.catch_q2_rad = 0.05, .catch_speed_rad_s = 0.5,
                                    .hold_ticks = 200, .timeout_ticks = 0};
}

/* the swing-up from hanging with its catch, fall-back and let-down (the
 * defaults of the swing_up config section), 1000 counts, filtered velocity */
static void setup_swing_up(fr_loop_params *lp, fr_plant_params *pp)
{
    lp->su = (fr_swingup_params){
        .start = FR_SU_START, .let_down = 1, .k_energy = 300.0,
        .accel_max_rad_s2 = 15.0, .kp_arm = 10.0, .kd_arm = 3.0, .target_energy_j = 0.0025,
        .travel_rad = 3.14159, .tau_max_nm = 2.0, .kick_speed_rad_s = 0.3,
        .kick_energy_j = 0.02, .energy_top_q2_rad = 0.5, .catch_q2_rad = 0.25,
        .catch_energy_j = 0.015, .catch_ramp_s = 2.0, .fall_back_q2_rad = 0.5,
        .let_down_damping = 5.0, .let_down_k_energy = 50.0,
        .let_down_kp_arm = 3.0, .let_down_kd_arm = 5.0, .rest_energy_j = 0.005,
        .rest_speed_rad_s = 0.2, .let_down_ticks = 15000};
    lp->vel = (fr_vel_params){.method = FR_VEL_FILTERED, .cutoff_hz = 50.0};
    pp->counts_per_rev = 1000;
    pp->x0[1] = 3.14159 - 0.05;
}

/* a sim backend, an armed loop over it and a ring: all set up before the
 * shim is armed */
static fr_loop *make_loop(double period, int swing_up, int hanging, fr_backend **b,
                          fr_ring **r)
{
    fr_loop_params lp;
    fr_plant_params pp;
    fr_safety_params sp;
    setup_params(&lp, &pp, &sp, period);
    if (hanging) { /* the identification excitation: arm PD, multisine, q2 = pi */
        lp.ctrl.kind = FR_CTRL_ARMPD;
        lp.ctrl.armpd = (fr_armpd_gains){1.2, 0.05};
        lp.ref = (fr_ref_params){.shape = FR_REF_MULTISINE, .n_tones = 16};
        for (int k = 0; k < 16; k++) {
            lp.ref.tone_amp_rad[k] = 0.05;
            lp.ref.tone_omega_rad_s[k] = 1.0 + k;
            lp.ref.tone_phase_rad[k] = 0.1 * k;
        }
        pp.x0[1] = 3.14159265358979;
    }
    if (swing_up)
        setup_swing_up(&lp, &pp);
    fr_loop *L;
    if (fr_sim_open(&pp, lp.period_s, b) || fr_loop_new(&lp, &sp, *b, &L) ||
        fr_ring_create(NULL, 1u << 15, r))
        exit(2);
    fr_loop_attach_ring(L, *r);
    if (swing_up || hanging)
        fr_loop_arm(L);
    else
        fr_loop_arm_on_catch(L); /* the tick waits for the catch, then engages */
    return L;
}

/* 20 000 free-run ticks over the swing-up, its catch, the controller and
 * the let-down, one tick per call; *flags gets every record's flags */
static unsigned long freerun_swing_up(uint32_t *flags)
{
    fr_backend *b;
    fr_ring *r;
    fr_loop *L = make_loop(1e-3, 1, 0, &b, &r);
    fr_record rec;
    double wall;
    *flags = 0;
    shim_reset();
    shim_arm(1);
    for (int i = 0; i < 20000; i++) {
        if (i == 12000)
            fr_loop_let_down(L);
        fr_loop_run(L, 1, &rec, &wall);
        *flags |= rec.flags;
    }
    shim_arm(0);
    unsigned long n = shim_count();
    if (fr_loop_ticks(L) != 20000)
        exit(5);
    fr_loop_free(L);
    fr_ring_close(r);
    fr_backend_close(b);
    return n;
}

static uint32_t last_iters; /* the MPC's iterations in free-run's last tick */
static uint64_t catch_ticks;  /* free-run: the ticks the catch found in its window */

static unsigned long freerun(int hanging)
{
    fr_backend *b;
    fr_ring *r;
    fr_loop *L = make_loop(1e-3, 0, hanging, &b, &r);
    double wall;
    fr_loop_params lp2;
    fr_plant_params pp2;
    fr_safety_params sp2;
    setup_params(&lp2, &pp2, &sp2, 1e-3);
    if (kalman)
        kalman_params(&lp2.vel, FR_KMODEL_ACCELERATION);
    shim_reset();
    shim_arm(1);
    fr_loop_run(L, 10000, NULL, &wall);
    if (kalman && !hanging && fr_loop_stage(L, &lp2, NULL) != FR_OK)
        exit(5);
    fr_loop_run(L, 10000, NULL, &wall);
    shim_arm(0);
    unsigned long n = shim_count();
    if (fr_loop_ticks(L) != 20000 || fr_loop_state(L) != FR_STATE_ENGAGED)
        exit(3);
    fr_record last;
    fr_loop_last_record(L, &last);
    if (!hanging) {
        last_iters = last.solve_iters;
        static fr_stats st;
        fr_loop_get_stats(L, &st);
        catch_ticks = st.catch_window_ticks;
    }
    fr_loop_free(L);
    fr_ring_close(r);
    fr_backend_close(b);
    return n;
}

static unsigned long realtime(int swing_up, uint64_t *ticks)
{
    fr_backend *b;
    fr_ring *r;
    fr_loop *L = make_loop(200e-6, swing_up, 0, &b, &r);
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

int main(int argc, char **argv)
{
    kalman = argc > 1 && strcmp(argv[1], "kalman") == 0;
    mpc = argc > 3 && strcmp(argv[1], "mpc") == 0;
    if (mpc) {
        read_ctrl(argv[2], &mpc_ctrl[0]);
        read_ctrl(argv[3], &mpc_ctrl[1]);
    }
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

    unsigned long fr = freerun(0);
    unsigned long hang = freerun(1); /* exits 3 if it tripped or stopped short */
    uint64_t ticks = 0, su_ticks = 0;
    unsigned long rt = realtime(0, &ticks);
    uint32_t su_flags = 0;
    unsigned long su_fr = freerun_swing_up(&su_flags);
    unsigned long su_rt = realtime(1, &su_ticks);
    printf("{\"control_allocs\": %lu, \"freerun_allocs\": %lu, \"freerun_ticks\": 20000, "
           "\"armpd_allocs\": %lu, \"rt_allocs\": %lu, \"rt_ticks\": %llu, \"kalman\": %d, "
           "\"swing_up_freerun_allocs\": %lu, \"swing_up_flags\": %u, "
           "\"swing_up_rt_allocs\": %lu, \"swing_up_rt_ticks\": %llu, \"mpc\": %d, "
           "\"last_solve_iters\": %u, \"catch_window_ticks\": %llu}\n",
           control, fr, hang, rt, (unsigned long long)ticks, kalman, su_fr, (unsigned)su_flags,
           su_rt, (unsigned long long)su_ticks, mpc, (unsigned)last_iters,
           (unsigned long long)catch_ticks);
    return 0;
}
