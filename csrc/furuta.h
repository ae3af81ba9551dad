/*
 * furuta.h -- the public contract of the furuta-rt C core.
 *
 * Everything between FR_CDEF_BEGIN and FR_CDEF_END is also the cffi cdef
 * (furuta_rt/_build.py reads it from here), so that section holds only
 * plain C declarations: no #include, no function-like macros, integer
 * #defines only.
 *
 * Units: SI throughout (rad, rad/s, s, N*m).  Angles follow the paper:
 * q1 is the arm (positive counter-clockwise), q2 the pendulum measured from
 * the upright position.
 *
 * RT column: "RT" means the function may run on the 1 ms real-time thread
 * (it does not allocate, lock, print, or call into Python); "setup" means it
 * must not (it may allocate, open files, or take time).
 */
#ifndef FURUTA_H
#define FURUTA_H

#include <stdint.h>
#include <stddef.h>

/* FR_CDEF_BEGIN */

/* ---- return codes (all int-returning functions) ------------------------ */
#define FR_OK 0
#define FR_EINVAL -1     /* a parameter is out of its allowed range */
#define FR_ENOMEM -2     /* a buffer is too small */
#define FR_ESTATE -3     /* the call is not allowed in the current state */
#define FR_EIO -4        /* the backend failed */
#define FR_EPERM -5      /* the OS refused (scheduling, memory locking) */
#define FR_ESYS -6       /* another OS error; see errno */
#define FR_EAGAIN -7     /* nothing (new) yet: try again at the next tick */

/* ---- model (model.c) ------------------------------------------------------
 * Eqs. (1)-(4) of Aguilar-Avelar & Moreno-Valenzuela (2016).
 * theta[0..8] = theta1..theta9 of Table I (kg*m^2, N*m, N*m*s/rad, N*m);
 * beta is the slope of the smooth Coulomb term tanh(beta*dq) (rad/s)^-1.   */
typedef struct {
    double theta[9];
    double beta;
} fr_params;

/* M(q), C(q,dq), g(q), f_v(dq), f_c(dq), each row-major.             RT */
void fr_model_M(const fr_params *p, const double q[2], double M[4]);
void fr_model_C(const fr_params *p, const double q[2], const double dq[2],
                double C[4]);
void fr_model_g(const fr_params *p, const double q[2], double g[2]);
void fr_model_fv(const fr_params *p, const double dq[2], double fv[2]);
void fr_model_fc(const fr_params *p, const double dq[2], double fc[2]);
/* f_z (eq. 3) and g_z (eq. 4); the only place they are computed.     RT */
void fr_model_fz_gz(const fr_params *p, const double q[2], const double dq[2],
                    double fz[2], double gz[2]);
/* the same with s, c = sin q2, cos q2 given (the plant carries them).  RT */
void fr_model_fz_gz_sc(const fr_params *p, double s, double c,
                       const double dq[2], double fz[2], double gz[2]);
/* ddq = f_z + g_z * tau (eq. 2).                                       RT */
void fr_model_accel(const fr_params *p, const double q[2], const double dq[2],
                    double tau, double ddq[2]);

/* ---- reference (reference.c) ---------------------------------------------
 * q_d1(t) and its analytic derivatives.  Shapes: FR_REF_SINE
 * q_d1 = offset + A sin(w t);  FR_REF_CONSTANT q_d1 = offset;
 * FR_REF_MULTISINE q_d1 = offset + sum_k a_k sin(w_k t + phi_k) over the
 * n_tones tones (an identification excitation; amplitude_rad and
 * omega_rad_s unused).                                                     */
#define FR_REF_SINE 0
#define FR_REF_CONSTANT 1
#define FR_REF_MULTISINE 2
#define FR_REF_MAX_TONES 16
typedef struct {
    int shape;
    double amplitude_rad;
    double omega_rad_s;
    double offset_rad;
    int n_tones;                             /* MULTISINE: 1..FR_REF_MAX_TONES */
    double tone_amp_rad[16];                 /* a_k, rad */
    double tone_omega_rad_s[16];             /* w_k, rad/s */
    double tone_phase_rad[16];               /* phi_k, rad */
} fr_ref_params;

typedef struct {
    double qd1, dqd1, ddqd1;
} fr_ref_out;

int fr_ref_check(const fr_ref_params *r);                           /* any */
void fr_ref_eval(const fr_ref_params *r, double t, fr_ref_out *out);   /* RT */
/* a smooth change of reference: from + s(u) (to - from) with the quintic
 * smoothstep s (C2), u = (t - t_start)/ramp_s, and the derivatives by the
 * product rule; `to` alone from u = 1 on or when ramp_s <= 0.           RT */
void fr_ref_blend(const fr_ref_params *from, const fr_ref_params *to,
                  double t_start, double ramp_s, double t, fr_ref_out *out);

/* ---- velocity estimate (velocity.c) --------------------------------------
 * FR_VEL_DIFFERENCE: eq. (60), (q_k - q_{k-1})/T with q_{-1} := q_0.
 * FR_VEL_FILTERED: that difference through a first-order low-pass,
 *   dq_k = a dq_{k-1} + (1 - a) (q_k - q_{k-1})/T,  a = exp(-2 pi fc T),
 *   the exact discretisation of a first-order lag of cutoff fc (Hz).     */
#define FR_VEL_DIFFERENCE 0
#define FR_VEL_FILTERED 1
/* FR_VEL_KALMAN (kalman.c): per joint a steady-state Kalman filter on the
 *   constant-acceleration model x = [q, dq, ddq], F(h) = [[1, h, h^2/2],
 *   [0, 1, h], [0, 0, 1]], measurement q_m = q + v:
 *   predict x- = F(nT) x over the n periods that passed, then
 *   x = x- + K (q_m - q-), K the steady-state gain of the sampled
 *   white-jerk model (furuta_rt/kalman.py computes it at configuration time
 *   from the encoder resolution, R = Delta^2/12, and the process noise).
 *   The innovation is wrapped into (-pi, pi] as the difference's step is. */
#define FR_VEL_KALMAN 2
#define FR_KPOS_MEASURED 0   /* the controllers get the measured position */
#define FR_KPOS_FILTERED 1   /* or the Kalman filter's position */
/* the model of the prediction: constant acceleration (state q, dq, ddq), or
 * the plant (state q, dq; the acceleration predicted by f_z + g_z tau of the
 * controller's model at the last estimate and the torque applied since the
 * last sample, set by fr_vel_model_input; K2 = 0) */
#define FR_KMODEL_ACCELERATION 0
#define FR_KMODEL_PLANT 1
typedef struct {
    int method;
    double cutoff_hz;
    double kalman_gain[2][3];  /* FR_VEL_KALMAN: K per joint, [q, dq, ddq];
                                  0 < K0 <= 1, K1 >= 0, K2 >= 0 (1/s, 1/s^2) */
    int kalman_position;       /* FR_KPOS_*: which position the controllers use */
    int kalman_model;          /* FR_KMODEL_* */
} fr_vel_params;

typedef struct {
    double a;          /* filter pole, derived from cutoff_hz and T */
    double T;
    double q_prev[2];
    double dq[2];
    int primed;
    int method;        /* the method configured (a change re-seeds the Kalman) */
    double K[2][3];    /* the Kalman gain in use */
    double x[2][3];    /* the Kalman state per joint: q, dq, ddq */
    int model;         /* FR_KMODEL_* in use */
    double u[2];       /* FR_KMODEL_PLANT: the acceleration predicted for
                          the next step (fr_vel_model_input) */
} fr_vel_state;

int fr_vel_init(fr_vel_state *s, const fr_vel_params *p, double T); /* any */
/* change method or cutoff and keep the history (a runtime change).    RT */
int fr_vel_configure(fr_vel_state *s, const fr_vel_params *p, double T);
void fr_vel_step(fr_vel_state *s, const double q_m[2], double dq[2]); /* RT */
/* the same when `periods` periods passed since the last sample (a late
 * tick that skipped periods divides by the time that really passed).  RT */
void fr_vel_step_n(fr_vel_state *s, const double q_m[2], uint64_t periods,
                   double dq[2]);
/* the same, and q_f gets the position estimate: the Kalman filter's
 * position for FR_VEL_KALMAN, the measurement itself otherwise.        RT */
void fr_vel_step_q(fr_vel_state *s, const double q_m[2], uint64_t periods,
                   double dq[2], double q_f[2]);
/* the Kalman part alone (kalman.c), called by fr_vel_step_q: one joint j,
 * predict over `periods` periods then correct with the measurement z. RT */
void fr_kalman_step(fr_vel_state *s, int j, double z, uint64_t periods);
/* FR_KMODEL_PLANT: the acceleration the next step predicts with,
 * u = f_z + g_z tau (eqs. 2-4) at the current estimate (q, dq) and the
 * torque tau held until the next sample (0 where not finite); the loop
 * calls it after its write.  A no-op for the other methods and models. RT */
void fr_vel_model_input(fr_vel_state *s, const fr_params *model, double tau);
/* 1 if a gain is one fr_vel_configure accepts.                        any */
int fr_kalman_check(const double K[3]);

/* ---- controllers (ctrl_<kind>.c, each behind its ops table: controller.h) -
 * Every controller sees the same input: measured positions, estimated
 * velocities, and the reference at this tick.                           */
typedef struct {
    double q[2];
    double dq[2];
    double qd1, dqd1, ddqd1;
    double dt_s; /* time since the previous sample, s (a late tick: several
                    periods); 0 = the nominal period.  Used by integrators. */
} fr_ctrl_in;

/* tau_fl, eqs. (9)-(11).  y is the output of eq. (9).                    */
typedef struct {
    double kp, delta1, delta2;
} fr_fl_gains;
double fr_fl_step(const fr_params *p, const fr_fl_gains *g,
                  const fr_ctrl_in *in, double *y);                     /* RT */

/* tau_pid, eq. (53); the integral of eq. (52) by forward Euler,
 * xi_k = xi_{k-1} + T e_{k-1}, xi_0 = 0.                                  */
typedef struct {
    double k_pd[4];   /* k_p1, k_p2 (N*m/rad), k_d1, k_d2 (N*m*s/rad) */
    double k_i[2];    /* k_i1, k_i2 (N*m/(rad*s)) */
} fr_pid_gains;
typedef struct {
    double xi[2];
    double e_prev[2];
    double T;
    int primed;
} fr_pid_state;
void fr_pid_reset(fr_pid_state *s, double T);                          /* RT */
double fr_pid_step(const fr_pid_gains *g, fr_pid_state *s,
                   const fr_ctrl_in *in);                               /* RT */

/* tau_ot, eq. (56), Z = r* q1 + h sin q2, Z_d = r* q_d1.
 * FR_OT_PRINTED: theta2 in the denominator of G(q2), as printed (the paper
 *   assumes theta2 = theta4, eq. 54).
 * FR_OT_EXACT: theta4 there, the exact output linearisation of (1).      */
#define FR_OT_PRINTED 0
#define FR_OT_EXACT 1
typedef struct {
    double r_star, h;     /* m-like lengths of the output, dimensionless use */
    double k1, k2, k3;
    int variant;
} fr_ot_gains;
double fr_ot_step(const fr_params *p, const fr_ot_gains *g,
                  const fr_ctrl_in *in);                                /* RT */
/* the denominator of G(q2); tau_ot is singular where it is zero.    any */
double fr_ot_g_denominator(const fr_params *p, const fr_ot_gains *g, double q2);

/* the arm PD for identification with the pendulum hanging (ctrl_armpd.c):
 * tau = kp (q_d1 - q1) + kd (dq_d1 - dq1); the pendulum is not controlled. */
typedef struct {
    double kp;    /* N*m/rad */
    double kd;    /* N*m*s/rad */
} fr_armpd_gains;
double fr_armpd_step(const fr_armpd_gains *g, const fr_ctrl_in *in);   /* RT */

/* A kind that solves a problem every tick (the MPC) reports it for the record:
 * time (ns), iterations, 1 if the budget ran out (the fall-back law ran), the
 * ticks that fell back since the loop was made.  fr_ctrl_step zeroes the first 3. */
typedef struct {
    int64_t ns;
    uint32_t iters, fell_back;
    uint64_t fallbacks;
} fr_ctrl_solve;

/* the discrete LQR (ctrl_lqr.c; designed in furuta_rt/controllers/lqr.py):
 * tau = -K (x - x_ref) + ff[0] ddq_d1 + ff[1] dq_d1 + ff[2] tanh(beta dq_d1),
 * x_ref = (q_d1, xr[0] ddq_d1, dq_d1, xr[1] dq_d1): the lean that moves the arm */
typedef struct {
    double K[4];      /* N*m/rad, N*m/rad, N*m*s/rad, N*m*s/rad */
    double ff[3];     /* kg*m^2, N*m*s/rad, N*m */
    double xr[2];     /* s^2, s^-1 */
} fr_lqr_gains;
double fr_lqr_step(const fr_params *p, const fr_lqr_gains *g, const fr_ctrl_in *in); /* RT */

/* the constrained linear MPC (ctrl_mpc.c): the QP of furuta_rt/controllers/mpc.py,
 * min 1/2 v'Hv + v'F e, v = u - u_ff, |v_k + u_ff| <= tau_max_nm, at most max_iter
 * iterations, else the LQR law lqr for that tick (counted).  Never outside the bound. */
#define FR_MPC_MAX_N 50
typedef struct {
    int horizon, max_iter; /* N moves, 1..FR_MPC_MAX_N; the budget per tick, >= 1 */
    int block;            /* ticks each move is held (horizon N * block) */
    double tol, tau_max_nm; /* N*m, > 0: the convergence test, the bound */
    double step, momentum;  /* 1/L (L: H's largest eigenvalue); in [0, 1) */
    fr_lqr_gains lqr;     /* the fall-back law and the feedforward */
    double H[2500], F[200]; /* N x N, N x 4, row-major (FR_MPC_MAX_N^2, *4 slots) */
} fr_mpc_params;
typedef struct {
    double u[50];         /* the last solution, torques (N*m) */
    int primed, phase;    /* u holds one; ticks since it was last shifted */
} fr_mpc_state;
/* The controller selected by name (kind) from the config.                 */
#define FR_CTRL_NONE 0     /* zero torque */
#define FR_CTRL_FL 1
#define FR_CTRL_PID 2
#define FR_CTRL_OT 3
#define FR_CTRL_ARMPD 4    /* arm PD, pendulum hanging (a "hanging" kind) */
#define FR_CTRL_LQR 5      /* the discrete LQR (LQG with velocity.method kalman) */
#define FR_CTRL_MPC 6      /* the constrained linear MPC */
/* ---- the external torque kind (ctrl_external.c; csrc/action.h) --------------
 * FR_CTRL_EXTERNAL applies a torque written from outside the process into a
 * shared-memory action slot (an agent on the rig, furuta_rt/rig): the newest
 * whole action it reads, until no new one came for more than stale_ticks
 * ticks; then zero torque and the trip FR_TRIP_ACTION_STALE ("action_stale").
 * A "hanging" kind (no upright q2 limit: the policy may swing up); the arm,
 * speed, jump and torque limits of the tick stay.                         */
#define FR_CTRL_EXTERNAL 7
typedef struct fr_action_slot fr_action_slot;
typedef struct {
    uint32_t stale_ticks;     /* > 0: no new action for more than this trips */
    uint32_t _pad;
} fr_ext_params;
typedef struct {
    fr_action_slot *slot;     /* fr_loop_attach_action; NULL: trips at once */
    uint64_t seen;            /* the slot's count last taken */
    uint32_t age;             /* ticks since a new action was taken */
    uint32_t _pad;
    double tau_nm;            /* the action last taken, N*m */
} fr_ext_state;
typedef struct {
    int kind;
    fr_fl_gains fl;
    fr_pid_gains pid;
    fr_ot_gains ot;
    fr_armpd_gains armpd;
    fr_lqr_gains lqr;
    fr_mpc_params mpc;
    /* a torque (N*m) added to what the kind commands, whatever the kind
     * (controller.c): written from outside the tick by code that owns the
     * loop (csrc/vecenv.c: an agent's action; with kind FR_CTRL_NONE the
     * action alone, with a paper law a residual on it).  No config key
     * writes it: params.py's fill leaves it 0.  Finite (fr_ctrl_check).   */
    double external_tau_nm;
    /* FR_CTRL_EXTERNAL's section (controller.external) */
    fr_ext_params ext;
} fr_ctrl_params;
/* 1 for the kinds that run with the pendulum hanging (FR_CTRL_ARMPD): the
 * tick skips the q2 limit for them (it guards the upright controllers'
 * singular region); the arm, speed, jump and torque limits stay.     any */
int fr_ctrl_hanging(int kind);
/* 1 if the kind registered its operations table (controller.h).    any */
int fr_ctrl_known(int kind);
typedef struct {
    fr_pid_state pid;
    fr_mpc_state mpc;
    fr_ctrl_solve solve;
    /* FR_CTRL_EXTERNAL's state, and a kind's own trip request (FR_TRIP_*,
     * 0 none; fr_ctrl_step zeroes it, the tick trips on it) */
    fr_ext_state ext;
    uint32_t trip;
} fr_ctrl_state;
int fr_ctrl_check(const fr_ctrl_params *c);                          /* any */
void fr_ctrl_reset(const fr_ctrl_params *c, fr_ctrl_state *s, double T); /* RT */
/* returns the commanded torque; *y gets eq. (9) for FL and NaN otherwise. */
double fr_ctrl_step(const fr_params *p, const fr_ctrl_params *c,
                    fr_ctrl_state *s, const fr_ctrl_in *in, double *y); /* RT */

/* ---- swing-up (ctrl_swingup.c) ----------------------------------------------
 * Energy control (Astrom & Furuta, Automatica 36, 2000).  The swing-up
 * works in torque on the reduced pendulum's energy Er (below; 0 upright at
 * rest, -2 theta5 hanging at rest, J), with the arm's momentum
 * p1 = M11 dq1 + theta3 cos q2 dq2 (M11 = theta1 + theta2 sin^2 q2):
 *   tau = f1 + sat_{theta1 amax}(k_E theta1 (Er - E_target) sgn(dq2 cos q2))
 *         fade(q1) - kd p1 - kp_arm M11 q1,   saturated at tau_max_nm,
 * f1 the model's arm friction, kd = kd_arm (1 + 2 cos^2 q2) above
 * horizontal and kd_arm below (fade: an outward energy term times
 * 1 - (q1/travel)^2, 0 beyond); hanging at rest (Er within kick_energy_j
 * of -2 theta5, |dq2| below kick_speed_rad_s) the energy term is
 * +theta1 accel_max.  The let-down drives the pendulum's own E =
 * 1/2 theta4 dq2^2 + theta5 (cos q2 - 1) to -2 theta5 with the commanded
 * arm acceleration v = sat_amax(k_E (E + 2 theta5) sgn(dq2 cos q2) +
 * let_down_damping dq2 cos q2) fade(q1) - kp_arm q1 - kd_arm dq1 (its own
 * let_down_* gains; dE/dt of the damping term is -theta3 let_down_damping
 * (dq2 cos q2)^2 <= 0), realised by collocated partial feedback
 * linearisation through the model, tau = (v - f_z1)/g_z1, saturated at
 * tau_max_nm.  Angles: q2 from upright, any winding.
 * The energy of the energy term is an estimate (fr_swingup_state,
 * docs/swing-up.md): the model's balance over the measured steps of q2
 * (swing-up: dEr = dq2 (-theta3 cos q2 (tau - f1)/M11 - theta7 dq2 -
 * theta9 tanh(beta dq2)) + p1^2/(2 M11^2) dM11; let-down: dE = dq2
 * (-theta3 cos q2 ddq1 - ...)), set at each closest approach to upright
 * (from the positions) to the model's energy there, itself while
 * |q2| <= energy_top_q2_rad (0: never), less a learnt bias.  It needs no
 * velocity estimate right at speed, and a turning point's height is zero
 * exactly at the top whatever theta4 and theta5 are. */
#define FR_SU_OFF 0          /* arming starts the controller (catch window) */
#define FR_SU_START 1        /* arming starts the swing-up */
#define FR_SU_PUMP 0         /* fr_swingup_step: swing up (E -> 0) */
#define FR_SU_LETDOWN 1      /* let down (E -> -2 theta5) */
typedef struct {
    int start;                   /* FR_SU_OFF or FR_SU_START */
    int let_down;                /* 1: a let-down request lets the pendulum down */
    double k_energy;             /* k_E, (rad/s^2)/J */
    double accel_max_rad_s2;     /* saturation of the energy term, rad/s^2 */
    double kp_arm;               /* arm centring, 1/s^2 */
    double kd_arm;               /* arm damping, 1/s */
    double travel_rad;           /* |q1| the arm should stay within (> 0) */
    double tau_max_nm;           /* the swing-up's own torque limit (> 0) */
    double kick_speed_rad_s;     /* |dq2| below this ... */
    double kick_energy_j;        /* ... and E below -2 theta5 + this: kick */
    double energy_top_q2_rad;    /* E itself is used within this |q2| */
    double target_energy_j;      /* the swing-up pumps E towards this (J, >= 0) */
    double catch_q2_rad;         /* caught: |q2| <= this ... */
    double catch_energy_j;       /* ... and |E| <= this */
    double catch_ramp_s;         /* at a catch the reference is blended in from
                                    the arm's position over this (0 = a step) */
    double fall_back_q2_rad;     /* once caught, |q2| beyond this swings up
                                    again instead of tripping (0 = off) */
    double let_down_damping;     /* let-down: + this * dq2 cos q2 (damping), 1/s */
    double let_down_k_energy;    /* the let-down's k_E, kp_arm, kd_arm (gentler */
    double let_down_kp_arm;      /*  than the swing-up's: a stiff arm and a     */
    double let_down_kd_arm;      /*  saturated energy term lock into a cycle)   */
    double rest_energy_j;        /* let-down done: E within this of -2 theta5 */
    double rest_speed_rad_s;     /* and both speeds below this */
    uint32_t let_down_ticks;     /* let-down gives up (zero torque) after this */
} fr_swingup_params;

typedef struct {
    double e_hold;               /* the energy estimate the law pumps with (J) */
    double q2_prev, c_prev;      /* the previous tick's q2 (rad, wrapped), its cos */
    double a1_prev;              /* the arm acceleration of the last torque: the model's (let-down)
                                    or (tau - f1)/M11 (swing-up), rad/s^2 */
    double m_prev;               /* the arm's inertia M11 at the last tick (0: none) */
    double d_min;                /* the closest |q2| to upright of this approach */
    double e_at_min;             /* e_hold at that tick (J) */
    double e_min;                /* the model's energy there (J): the height at a
                                    turning point, 1/2 theta4 dq2^2 + height over the top */
    int sgn_min;                 /* the side q2 approached from */
    double e_bias;               /* what the estimate over-counts, learnt (J) */
    double path;                 /* |q2| travelled since the last approach (rad) */
    double path_swing;           /* and what a swing travels (0: none yet) */
    int approaching;             /* 1: |q2| decreasing (towards upright) */
    int primed;
} fr_swingup_state;

int fr_swingup_check(const fr_swingup_params *s);                     /* any */
void fr_swingup_reset(fr_swingup_state *st);                           /* RT */
/* E of the pendulum (J).                                               RT */
double fr_swingup_energy(const fr_params *p, double q2, double dq2);
/* Er of the reduced pendulum (the arm's momentum p1 = 0), J: 1/2 (theta4 -
 * theta3^2 cos^2 q2 / M11) dq2^2 + theta5 (cos q2 - 1); the swing-up pumps
 * it and the catch judges it.                                          RT */
double fr_swingup_reduced_energy(const fr_params *p, double q2, double dq2);
/* the swing-up (FR_SU_PUMP) or let-down (FR_SU_LETDOWN) torque, saturated
 * at s->tau_max_nm; *v gets the let-down's commanded arm acceleration, or
 * the swing-up's (tau - f1)/M11 (rad/s^2).                             RT */
double fr_swingup_step(const fr_params *p, const fr_swingup_params *s,
                       fr_swingup_state *st, int mode, const double q[2],
                       const double dq[2], double *v);
/* the catch condition (|q2| wrapped, moving up, |Er|), the fall-back
 * condition, the let-down's end (1 or 0).                                RT */
int fr_swingup_caught(const fr_params *p, const fr_swingup_params *s,
                      double q2, double dq2);
int fr_swingup_fell(const fr_swingup_params *s, double q2);
int fr_swingup_rested(const fr_params *p, const fr_swingup_params *s,
                      const double q[2], const double dq[2]);
/* q wrapped into (-pi, pi].                                             RT */
double fr_wrap_pi(double q);

/* ---- simulated plant (plant.c) ---------------------------------------------
 * The model integrated by fixed-step RK4, substeps per control period,
 * tau held constant over the period (zero-order hold), saturated at
 * tau_max_nm; encoders quantised to counts_per_rev (0 = exact).          */
typedef struct {
    fr_params model;
    int substeps;
    int counts_per_rev;
    double tau_max_nm;     /* > 0; use a large value for "none" */
    double x0[4];          /* initial q1, q2 (rad), dq1, dq2 (rad/s) */
} fr_plant_params;

typedef struct {
    fr_plant_params p;
    double x[4];           /* true state q1, q2, dq1, dq2 */
    double t;              /* plant time (s) */
    double dist_tau[2];    /* external torque on each joint (N*m), held */
} fr_plant;

int fr_plant_init(fr_plant *pl, const fr_plant_params *p);            /* any */
/* advance the true state by T with the applied torque held.           RT */
void fr_plant_step(fr_plant *pl, double tau, double T);
/* measured positions: Delta*round(q/Delta).                           RT */
void fr_plant_measure(const fr_plant *pl, double q_m[2]);
double fr_quantize(double q, int counts_per_rev);                      /* RT */

/* ---- records ----------------------------------------------------------------
 * One per tick; the same struct in the free-run buffer and the log ring.
 * Each field's unit and meaning, each FR_RECF_* bit's and each FR_STATE_*
 * state's are described once, in furuta_rt/recschema.py (the numpy dtype,
 * the log header's units, the exports' units and docs/design.md "The record"
 * are derived from it; furuta_rt/core.py checks the names and values here
 * against it at import).                                                   */
typedef struct {
    uint64_t tick;
    double t;
    double q1, q2;
    double q1_m, q2_m;
    double dq1_est, dq2_est;
    double qd1, dqd1, ddqd1;
    double tau;
    double tau_cmd;
    double y;
    int64_t wake_latency_ns;
    int64_t compute_ns;
    uint32_t state;
    uint32_t trip_cause;
    uint32_t flags;
    uint32_t overruns;
    int64_t solve_ns;
    uint32_t solve_iters, solve_fallbacks;
    int64_t io_ns;
} fr_record;

#define FR_RECF_CLAMPED 1
#define FR_RECF_PARAMS 2
#define FR_RECF_ENGAGED 4
#define FR_RECF_TRIPPED 8
#define FR_RECF_SWINGUP 16
#define FR_RECF_CAUGHT 32
#define FR_RECF_FELL 64
#define FR_RECF_LETDOWN 128
#define FR_RECF_RESTED 256
#define FR_RECF_OUTPUT_UNKNOWN 512
#define FR_RECF_FALLBACK 1024
#define FR_RECF_CATCHING 2048      /* a catch request waited (catch.c) */
#define FR_RECF_CATCH_TIMEOUT 4096 /* and gave up at this tick */

/* ---- safety limits (safety.c) ---------------------------------------------
 * Checked inside every tick.  A limit of 0 disables that check.          */
typedef struct {
    double q1_limit_rad;          /* |q1| beyond this trips */
    double q2_limit_rad;          /* |q2| beyond this trips */
    double dq1_limit_rad_s;       /* |estimated dq1| beyond this trips */
    double dq2_limit_rad_s;       /* |estimated dq2| beyond this trips */
    double jump_limit_rad;        /* |q_m,k - q_m,k-1| beyond this trips */
    double tau_max_nm;            /* the output is clamped to +-tau_max (> 0) */
    uint32_t max_consecutive_overruns;  /* K periods missed in a row trip */
    uint32_t heartbeat_timeout_ticks;   /* no heartbeat for this long trips */
    uint32_t stale_timeout_ticks;       /* an encoder that has not changed for
                                           this long while ENGAGED trips */
    uint32_t _pad;
    double stuck_limit_rad;       /* a joint's counter standing still while the
                                     model, under the applied torque, predicts it
                                     moved this far trips (0 = off) */
} fr_safety_params;

#define FR_TRIP_NONE 0
#define FR_TRIP_Q1 1
#define FR_TRIP_Q2 2
#define FR_TRIP_DQ1 3
#define FR_TRIP_DQ2 4
#define FR_TRIP_NONFINITE 5
#define FR_TRIP_JUMP 6
#define FR_TRIP_OVERRUN 7
#define FR_TRIP_HEARTBEAT 8
#define FR_TRIP_BACKEND 9
#define FR_TRIP_EXTERNAL 10
#define FR_TRIP_STALE 11
#define FR_TRIP_STUCK 12     /* "encoder_stuck": the model predicts motion, the counter holds still */
#define FR_TRIP_ACTION_STALE 13 /* "action_stale": FR_CTRL_EXTERNAL got no new action in time */

int fr_safety_check_params(const fr_safety_params *s);               /* any */
/* the name of a trip cause, e.g. "q2_limit".                          any */
const char *fr_trip_name(uint32_t cause);

/* ---- backend (backend.h is the interface) ----------------------------------
 * An opaque I/O object: read positions, write torque, safe-off.  The sim
 * backend wraps the C plant; it advances the plant by one period on every
 * write, so it works in every clock mode.                                 */
typedef struct fr_backend fr_backend;

int fr_sim_open(const fr_plant_params *pp, double period_s,
                fr_backend **out);                                  /* setup */
void fr_backend_close(fr_backend *b);                               /* setup */
/* write zero torque now (any thread that owns the backend).                */
int fr_backend_safe_off(fr_backend *b);
/* one read or write outside a loop (tools and tests; never while a loop
 * runs on the backend): FR_OK or FR_EIO.                            non-RT */
int fr_backend_read(fr_backend *b, double q_m[2], double q_true[2]);
int fr_backend_write(fr_backend *b, double tau_nm);
/* the last torque written to the output (N*m).                        any */
double fr_backend_last_tau(const fr_backend *b);
/* 1 if the loop times this backend's read + write (its ops' FR_BK_TIMED_IO:
 * real I/O, fr_stats' I/O histogram), else 0.                          any */
int fr_backend_timed_io(const fr_backend *b);
/* sim only, from any thread: hold an external torque on each joint (N*m),
 * e.g. a push; taken at the next write (tick).                          */
int fr_sim_disturb(fr_backend *b, double tau_arm_nm, double tau_pend_nm);
/* sim only, from any thread: a hand holds the joints of mask (bit 0 the
 * arm, bit 1 the pendulum) at q[j], at rest, after every plant step from
 * the next write on; mask 0 lets go.  The other joint moves on.          */
int fr_sim_hold(fr_backend *b, unsigned mask, const double q[2]);
/* sim only: make the next n reads fail with FR_EIO (fault injection).  */
int fr_sim_fail_reads(fr_backend *b, int n);
/* sim only, from any thread: the next read blocks for this long (<= 60 s),
 * as a stuck driver would: no ticks meanwhile (fault injection for the
 * watchdog; the only sleep on any tick path, and only when asked).       */
int fr_sim_stall(fr_backend *b, double seconds);
/* sim only: the true state [q1 q2 dq1 dq2].  get: a snapshot (exact when
 * the loop is not running).  set: taken at the next read (the start of the
 * next tick), from any thread; FR_ESTATE while the previous one pends.   */
int fr_sim_get_state(const fr_backend *b, double x[4]);
int fr_sim_set_state(fr_backend *b, const double x[4]);

/* ---- asynchronous backends: the mailbox between a backend's I/O thread and
 * the tick is the contract aio.h (after this header in the cdef). ---- */

/* ---- the hand-lifted catch (catch.c; the rule in catch.h) -------------------
 * A catch request (fr_loop_arm_on_catch) engages in the tick that makes
 * hold_ticks in a row with a fresh reading inside the window: |q2| (|q2 - pi|
 * for a hanging kind) <= catch_q2_rad, |dq1|, |dq2| <= catch_speed_rad_s, the
 * heartbeat not overdue; or gives up after timeout_ticks (0 = never).   */
typedef struct {
    double catch_q2_rad;        /* >= 0 */
    double catch_speed_rad_s;   /* >= 0 */
    uint32_t hold_ticks;        /* ticks in a row inside (0 counts as 1) */
    uint32_t timeout_ticks;     /* a request gives up after this many (0 = never) */
} fr_arming_params;
/* FR_OK for finite, non-negative bounds (all zeros: no catch configured). any */
int fr_arming_check(const fr_arming_params *a);

/* ---- the loop (loop.c) ---------------------------------------------------
 * One tick: read backend -> velocity estimate -> reference -> controller
 * -> hard limits -> write backend -> record.  The same tick serves every
 * clock mode (free-run, stepped, real-time thread).                       */
#define FR_STATE_IDLE 0
#define FR_STATE_ENGAGED 1
#define FR_STATE_TRIPPED 2

typedef struct {
    double period_s;
    fr_params model;          /* the controller's model */
    fr_ctrl_params ctrl;
    fr_vel_params vel;
    fr_ref_params ref;
    double ramp_s;            /* reference changes blended in over this (0 = off):
                                 at engagement from the measured arm angle,
                                 at a runtime change from the old reference;
                                 a set that changes the reference or ramp_s
                                 staged during a blend is taken, whole, at the
                                 first tick boundary after the blend */
    fr_swingup_params su;     /* swing-up, catch, fall-back, let-down (zeros: off) */
    fr_arming_params arming;  /* the hand-lifted catch's window (fr_loop_arm_on_catch) */
} fr_loop_params;

/* ---- timing histograms (timing.c) -----------------------------------------
 * Log-spaced, as an HDR histogram with 2 bits of mantissa: bucket 0 holds
 * [0, 1024) ns; bucket i >= 1 holds [2^o (4 + s) / 4, 2^o (5 + s) / 4) ns
 * with o = 10 + (i - 1) / 4 and s = (i - 1) % 4 (4 buckets per octave, each
 * at most 25 % wide); the last bucket also holds everything above it
 * (2^36 ns, 68 s).  The index is integer arithmetic (no log, no division),
 * cheap enough for every tick.  The worst ticks: the FR_WORST_TICKS largest
 * values with their tick index, unsorted; an empty slot has ns = -1.      */
#define FR_LOGH_BUCKETS 105
#define FR_WORST_TICKS 8
typedef struct {
    uint64_t tick;
    int64_t ns;
} fr_worst;
int fr_logh_index(int64_t ns);                                        /* RT */
/* the lower edge of bucket i (0 .. FR_LOGH_BUCKETS: the last is the
 * nominal upper edge of the last bucket), ns.                         any */
int64_t fr_logh_edge_ns(int i);

#define FR_HIST_BUCKETS 1000  /* 1 us buckets; the last one holds >= 999 us */
typedef struct {
    uint64_t ticks;               /* ticks executed */
    uint64_t overruns;            /* periods skipped (cyclictest's overruns) */
    uint64_t late_ticks;          /* ticks that woke a period or more late */
    uint32_t consecutive_missed;  /* periods skipped since the last on-time tick */
    uint32_t _pad;
    uint64_t clamped;             /* ticks whose torque was clamped */
    uint64_t params_applied;      /* parameter sets taken at a tick boundary */
    int64_t lat_min_ns, lat_max_ns;
    double lat_sum_ns;
    int64_t comp_min_ns, comp_max_ns;
    double comp_sum_ns;
    uint64_t lat_hist[FR_HIST_BUCKETS];
    uint64_t comp_hist[FR_HIST_BUCKETS];
    /* log-spaced histograms and the worst ticks (timing.c) */
    uint64_t lat_log[FR_LOGH_BUCKETS];
    uint64_t comp_log[FR_LOGH_BUCKETS];
    uint64_t io_log[FR_LOGH_BUCKETS];   /* the backend's I/O per tick */
    uint64_t io_count;            /* ticks whose I/O was timed (0: no timed I/O) */
    int64_t io_max_ns;
    fr_worst worst_lat[FR_WORST_TICKS];
    fr_worst worst_comp[FR_WORST_TICKS];
    fr_worst worst_io[FR_WORST_TICKS];
    /* the hand-lifted catch (catch.c) */
    uint64_t catch_requests;      /* catch requests the tick took */
    uint64_t catch_window_ticks;  /* ticks a waiting request found inside the window */
    uint64_t catch_timeouts;      /* requests that gave up (timeout_ticks) */
    uint32_t catch_waiting;       /* 1 while a request waits (after this tick) */
    uint32_t catch_count;         /* its ticks in a row inside the window now */
} fr_stats;

typedef struct fr_loop fr_loop;
typedef struct fr_ring fr_ring;

int fr_loop_new(const fr_loop_params *lp, const fr_safety_params *sp,
                fr_backend *b, fr_loop **out);                      /* setup */
void fr_loop_free(fr_loop *L);                                      /* setup */
/* Stage a new parameter set (loop parameters, safety limits, or both;
 * NULL keeps the current one); the RT thread copies it in as one set at
 * the next tick boundary and flags that tick's record FR_RECF_PARAMS.
 * Checked here, outside the RT thread.  FR_ESTATE while the previous set
 * is still pending; FR_EINVAL for a bad value or a changed period. non-RT */
int fr_loop_stage(fr_loop *L, const fr_loop_params *lp,
                  const fr_safety_params *sp);
int fr_loop_pending(const fr_loop *L);     /* 1 while a set is staged */
/* requests taken at the next tick boundary; of arm, engage on the catch and
 * disarm posted before one boundary the last counts (a trip always does). non-RT */
void fr_loop_arm(fr_loop *L);       /* engage, from IDLE or TRIPPED: t = 0 there */
void fr_loop_disarm(fr_loop *L);    /* zero torque, IDLE */
void fr_loop_trip(fr_loop *L);      /* zero torque, TRIPPED (external) */
/* with su.let_down: let the pendulum down (energy removed until it hangs
 * still), then zero torque, IDLE (flag FR_RECF_RESTED); without it, or
 * when not engaged, the same as fr_loop_disarm.                        */
void fr_loop_let_down(fr_loop *L);
/* engage on the catch (fr_arming_params): from IDLE or TRIPPED, wait at zero
 * torque (FR_RECF_CATCHING); a trip, disarm, let-down or arm request ends
 * the wait; ignored while ENGAGED.                                        */
void fr_loop_arm_on_catch(fr_loop *L);
/* 1 while a catch request waits (as of the last tick).                 any */
int fr_loop_catch_waiting(const fr_loop *L);
/* since the loop was made: the catch requests taken, those that gave up
 * (counted once the record is in the ring, as fr_loop_counts), and the number
 * (1, 2, ...: the order taken) of the last one that gave up (0: none).  any */
void fr_loop_catch_counts(const fr_loop *L, uint64_t *requests, uint64_t *timeouts,
                          uint64_t *last_timed_out);
void fr_loop_heartbeat(fr_loop *L);
uint32_t fr_loop_state(const fr_loop *L);
uint32_t fr_loop_trip_cause(const fr_loop *L);
/* 1 while the last write and its safe-off both failed: the output may still
 * hold torque (every tick retries the zero write).                    any */
int fr_loop_output_unknown(const fr_loop *L);
uint64_t fr_loop_ticks(const fr_loop *L);
/* how often control engaged, tripped, and took a staged set since the loop
 * was made; each is counted after its tick's record went into the ring (or
 * was dropped), so a reader that reads these and then drains the ring finds
 * every counted record that was not dropped.                          any */
void fr_loop_counts(const fr_loop *L, uint64_t *engages, uint64_t *trips,
                    uint64_t *params);
void fr_loop_get_stats(const fr_loop *L, fr_stats *out);
/* the last record the loop produced (a copy).                          any */
void fr_loop_last_record(const fr_loop *L, fr_record *out);
/* push every record into this ring as well (NULL detaches).        setup */
void fr_loop_attach_ring(fr_loop *L, fr_ring *r);

/* free-run: n ticks back to back, no sleeping; out[n] may be NULL.  RT-safe
 * body; call from one thread at a time, never while the RT thread runs.  */
int fr_loop_run(fr_loop *L, uint64_t n, fr_record *out, double *wall_s);
/* stepped: n ticks on a virtual clock; tick i wakes wake_late_ns[i] after its
 * deadline (NULL = on time) and computes for compute_ns[i] (NULL = 0).    */
int fr_loop_stepped(fr_loop *L, uint64_t n, const int64_t *wake_late_ns,
                    const int64_t *compute_ns, fr_record *out);

/* ---- the log ring (ring.c; layout in ring.h) -------------------------------
 * SPSC, lock-free, in POSIX shared memory (shm_name "/furuta-rt-...") or in
 * private memory (shm_name NULL, for tests).  capacity: a power of two.
 * create: O_EXCL, mode 0640, owner checked; a segment of that name left
 * behind is unlinked first (FR_ESYS with errno EEXIST if that is refused:
 * another user made it).  open: refuses a segment that is not a regular
 * file or that group or others may write (FR_EINVAL).                   */
int fr_ring_create(const char *shm_name, uint32_t capacity,
                   fr_ring **out);                                  /* setup */
/* consumer = 1: the one consumer (read-write); 0: an observer that maps the
 * segment read-only and never commits (a live dump).                 setup */
int fr_ring_open(const char *shm_name, int consumer, fr_ring **out);
void fr_ring_close(fr_ring *r);                                     /* setup */
int fr_ring_unlink(const char *shm_name);                           /* setup */
/* producer: 0 pushed, 1 dropped (ring full; drop_count incremented).  RT */
int fr_ring_push(fr_ring *r, const fr_record *rec);
uint32_t fr_ring_capacity(const fr_ring *r);
uint64_t fr_ring_write_count(const fr_ring *r);
uint64_t fr_ring_read_count(const fr_ring *r);
uint64_t fr_ring_drop_count(const fr_ring *r);
/* consumer: the slot array (for a numpy view) and the commit of what was
 * read; or fr_ring_read, which copies up to max records and commits.      */
fr_record *fr_ring_slots(fr_ring *r);
/* observer: copy records first..first+n-1 (all < write count), then keep
 * only those no producer write can have touched meanwhile; *lost gets how
 * many of the oldest were dropped for that.  Returns n - *lost.       any */
size_t fr_ring_observe(const fr_ring *r, uint64_t first, size_t n,
                       fr_record *out, size_t *lost);
int fr_ring_consume(fr_ring *r, uint64_t new_read_count);
size_t fr_ring_read(fr_ring *r, fr_record *out, size_t max);
/* the owner (uid) of an opened segment, as fstat saw it at open.      any */
uint32_t fr_ring_owner(const fr_ring *r);

/* ---- the real-time clock (rt.c) ----------------------------------------------
 * A SCHED_FIFO pthread on absolute CLOCK_MONOTONIC deadlines
 * (clock_nanosleep, TIMER_ABSTIME), memory locked, stack prefaulted.      */
typedef struct {
    int priority;            /* SCHED_FIFO priority, 1..99 */
    int cpu;                 /* CPU to pin the thread to, -1 = any */
    uint32_t stack_kib;      /* thread stack size (KiB), prefaulted */
    int require_realtime;    /* 1: refuse to run without FIFO and mlockall */
    int hold_dma_latency;    /* 1: hold /dev/cpu_dma_latency at 0 */
} fr_rt_params;

typedef struct {
    int fifo;                /* 1 if the thread runs SCHED_FIFO */
    int priority;
    int mlocked;             /* 1 if mlockall succeeded */
    int dma_latency_held;    /* 1 if /dev/cpu_dma_latency is held at 0 */
    int pinned;              /* 1 if the affinity was set */
    int degraded;            /* 1 if running without FIFO or mlockall */
    char message[320];       /* what was refused and what to grant */
} fr_rt_info;

/* start the thread; the loop ticks on it until fr_rt_stop.         setup */
int fr_rt_start(fr_loop *L, const fr_rt_params *rp, fr_rt_info *info);
/* stop: one last tick writes zero torque (IDLE), then join.       setup */
int fr_rt_stop(fr_loop *L);
/* ask the thread to stop (its last tick writes zero torque) and return at
 * once; fr_rt_alive turns 0 when it has, fr_rt_stop then joins.  A caller
 * can so wait in small steps (signals are handled) or give up on a thread
 * stuck in the backend.                                               any */
void fr_rt_request_stop(fr_loop *L);
int fr_rt_alive(const fr_loop *L);
/* why the thread ended on its own (FR_*), 0 if it did not.          any */
int fr_rt_error(const fr_loop *L);

/* FR_CDEF_END */

#endif /* FURUTA_H */
