/* ctrl_swingup.c -- swing-up by energy control (Astrom & Furuta, "Swinging
 * up a pendulum by energy control", Automatica 36(2), 2000), realised
 * through the arm by collocated partial feedback linearisation, and the
 * conditions the loop switches modes on (catch, fall-back, rest).  All RT
 * except fr_swingup_check (any).  The mode switch itself is in loop.c. */
#include <math.h>

#include "furuta.h"

#define TH(i) (p->theta[(i) - 1])

static const double FR_PI = 3.14159265358979323846;

/* Within 9 rad, where floor((q + pi) / 2 pi) is 1 above pi and -1 below
 * -pi, the same number without the division (a pendulum hanging at pi
 * wraps in every other tick of the loop).                               RT */
double fr_wrap_pi(double q)
{
    if (q > FR_PI && q < 9.0)
        return q - 2.0 * FR_PI;
    if (q < -FR_PI && q > -9.0)
        return q + 2.0 * FR_PI;
    if (q > FR_PI || q <= -FR_PI)
        q -= 2.0 * FR_PI * floor((q + FR_PI) / (2.0 * FR_PI));
    return q;
}

static int ok_pos(double x) { return isfinite(x) && x > 0.0; }
static int ok_nonneg(double x) { return isfinite(x) && x >= 0.0; }

/* x within [-lim, lim] */
static double clamp_sym(double x, double lim)
{
    return x > lim ? lim : (x < -lim ? -lim : x);
}

/* the arm's travel: a term that pushes the arm further out (term * q1 > 0)
 * fades to zero at the travel; the centring terms pull it back */
static double travel_fade(double term, double q1, double travel)
{
    double r = fabs(q1) / travel;
    if (term * q1 > 0.0)
        term *= r < 1.0 ? 1.0 - r * r : 0.0;
    return term;
}

int fr_swingup_check(const fr_swingup_params *s)
{
    if ((s->start != FR_SU_OFF && s->start != FR_SU_START) ||
        (s->let_down != 0 && s->let_down != 1))
        return FR_EINVAL;
    const double nonneg[] = {s->kp_arm, s->kd_arm, s->kick_speed_rad_s,
                             s->energy_top_q2_rad, s->target_energy_j,
                             s->let_down_damping,
                             s->let_down_k_energy, s->let_down_kp_arm,
                             s->let_down_kd_arm,
                             s->kick_energy_j, s->catch_ramp_s,
                             s->fall_back_q2_rad, s->rest_energy_j,
                             s->rest_speed_rad_s, s->catch_q2_rad,
                             s->catch_energy_j, s->k_energy,
                             s->accel_max_rad_s2, s->travel_rad, s->tau_max_nm};
    for (unsigned i = 0; i < sizeof nonneg / sizeof nonneg[0]; i++)
        if (!ok_nonneg(nonneg[i]))
            return FR_EINVAL;
    int used = s->start || s->let_down || s->fall_back_q2_rad > 0.0;
    if (!used)
        return FR_OK; /* all zeros: no swing-up configured */
    if (!ok_pos(s->k_energy) || !ok_pos(s->accel_max_rad_s2) ||
        !ok_pos(s->travel_rad) || !ok_pos(s->tau_max_nm) ||
        !ok_pos(s->catch_q2_rad) || !ok_pos(s->catch_energy_j))
        return FR_EINVAL;
    if (s->fall_back_q2_rad > 0.0 && !(s->fall_back_q2_rad > s->catch_q2_rad))
        return FR_EINVAL;
    return FR_OK;
}

void fr_swingup_reset(fr_swingup_state *st)
{
    st->e_hold = 0.0;
    st->q2_prev = 0.0;
    st->c_prev = 1.0;
    st->a1_prev = 0.0;
    st->m_prev = 0.0;
    st->d_min = 4.0; /* above any |q2| in (-pi, pi]: nothing seen yet */
    st->approaching = 0;
    st->e_at_min = 0.0;
    st->e_min = 0.0;
    st->sgn_min = 0;
    st->primed = 0;
    /* and what was learnt: a fall swings up from near the top, spinning
     * over it, not from hanging as the bias was learnt, and a bias kept
     * held the estimate at the target while the pendulum went round with
     * +0.1 J (the map: Table I's model, filtered, 97.3 % of the pushes
     * re-caught with it kept, 99.6 % cleared; the let-down's E is not the
     * swing-up's Er) */
    st->e_bias = 0.0;
    st->path = 0.0;
    st->path_swing = 0.0;
}

double fr_swingup_energy(const fr_params *p, double q2, double dq2)
{
    return 0.5 * TH(4) * dq2 * dq2 + TH(5) * (cos(q2) - 1.0);
}

double fr_swingup_reduced_energy(const fr_params *p, double q2, double dq2)
{
    double c = cos(q2), M11 = TH(1) + TH(2) * (1.0 - c * c);
    return 0.5 * (TH(4) - TH(3) * TH(3) * c * c / M11) * dq2 * dq2 + TH(5) * (c - 1.0);
}

/* a closest approach to upright counts once |q2| has grown this far past it
 * (a few counts of a 1000-count encoder: a quantised position that sits on
 * a count edge does not make one) */
#define FR_SU_TURN_HYST_RAD 0.02
/* the bias is learnt from closest approaches within this of upright, and
 * held within +-FR_SU_BIAS_MAX_J */
#define FR_SU_LEARN_Q2_RAD 0.8
#define FR_SU_BIAS_MAX_J 0.1

/* the energy estimate of the tick (see furuta.h) */
static double energy_estimate(const fr_params *p, const fr_swingup_params *s,
                              fr_swingup_state *st, double qw, double c,
                              const double dq[2], double E, double extra)
{
    double d = fabs(qw);
    int sg = qw >= 0.0 ? 1 : -1;
    if (!st->primed) {
        st->e_hold = E;
        st->primed = 1;
    } else {
        /* the work of the arm (the acceleration the model makes of the
         * last torque) and of the pendulum's friction over the step */
        double dq2 = fr_wrap_pi(qw - st->q2_prev);
        double cm = 0.5 * (c + st->c_prev);
        st->path += fabs(dq2);
        st->e_hold += extra + dq2 * (-TH(3) * cm * st->a1_prev - TH(7) * dq[1] -
                                     TH(9) * tanh(p->beta * dq[1]));
    }
    if (!st->approaching) {
        /* going down: its farthest point from upright (d_min holds it) */
        if (d >= st->d_min || st->d_min > FR_PI)
            st->d_min = d;
        else if (d < st->d_min - FR_SU_TURN_HYST_RAD) {
            st->approaching = 1;
            st->d_min = 4.0;
            st->sgn_min = sg; /* the side it comes from */
        }
    }
    if (st->approaching) {
        if (d <= st->d_min) { /* still approaching upright */
            st->d_min = d;
            st->e_at_min = st->e_hold;
            st->e_min = E;
        } else if (d > st->d_min + FR_SU_TURN_HYST_RAD) {
            /* past the closest point: on the same side after it a turning
             * point (its height), over the top the model's energy there
             * (nearly all kinetic) */
            double e = sg == st->sgn_min ? TH(5) * (cos(st->d_min) - 1.0) : st->e_min;
            /* what the estimate missed over the swing before (the model's
             * theta3, friction or arm off the rig's) is about what the next
             * one misses: learnt from the swings that ended near the top,
             * half of it each time */
            if (st->d_min < FR_SU_LEARN_Q2_RAD) {
                st->e_bias = 0.5 * st->e_bias + 0.5 * (st->e_at_min - e);
                if (st->e_bias > FR_SU_BIAS_MAX_J)
                    st->e_bias = FR_SU_BIAS_MAX_J;
                else if (st->e_bias < -FR_SU_BIAS_MAX_J)
                    st->e_bias = -FR_SU_BIAS_MAX_J;
            }
            st->e_hold = e + (st->e_hold - st->e_at_min);
            st->approaching = 0;
            /* the next approach: about the way down and up again away */
            st->path = d - st->d_min;
            st->path_swing = 2.0 * (FR_PI - st->d_min);
            st->d_min = d;
        }
    }
    if (d <= s->energy_top_q2_rad)
        st->e_hold = E;
    st->q2_prev = qw;
    st->c_prev = c;
    /* the bias is what a whole swing misses: taken off as the swing goes */
    double f = st->path_swing > 0.0 ? st->path / st->path_swing : 1.0;
    return st->e_hold - st->e_bias * (f < 1.0 ? f : 1.0);
}

/* the swing-up (FR_SU_PUMP): energy control of the reduced pendulum in
 * torque, no PFL.  With the arm's momentum about the vertical axis
 * p1 = M11 dq1 + theta3 cos q2 dq2 (dp1/dt = tau - the arm's friction: q1 is
 * cyclic) the total energy is H = p1^2 / (2 M11) + Er with
 * Er = 1/2 (theta4 - theta3^2 cos^2 q2 / M11) dq2^2 + theta5 (cos q2 - 1),
 * and dEr/dt = -theta3 cos q2 dq2 (tau - f1) / M11 + p1^2 dM11/dt / (2 M11^2)
 * - the pendulum's friction: the torque pumps Er directly, whatever the
 * arm does, so nothing needs holding the arm against the pendulum */
/* the swing-up (FR_SU_PUMP): energy control of the reduced pendulum in
 * torque, no PFL (docs/swing-up.md, "The law").  q1 is cyclic, so the arm's
 * momentum about the vertical axis p1 = M11 dq1 + theta3 cos q2 dq2 changes
 * only by the torque and the arm's friction f1 (dp1/dt = tau - f1), and the
 * total energy is H = p1^2 / (2 M11) + Er with the reduced pendulum's
 *   Er = 1/2 (theta4 - theta3^2 cos^2 q2 / M11) dq2^2 + theta5 (cos q2 - 1),
 *   dEr/dt = -theta3 cos q2 dq2 (tau - f1) / M11 + p1^2 dM11/dt / (2 M11^2)
 *            - the pendulum's friction:
 * the torque pumps Er directly whatever the arm does, so nothing holds the
 * arm against the pendulum's reaction (the PFL's torque at the bottom of a
 * fast swing, beyond 2 N·m on heavy rigs) and nothing swaps with the arm.
 * The energy term saturates at the torque that gives the arm alone
 * accel_max (theta1 a_max, within tau_max); the centring acts on p1 and q1
 * (tau = f1 + energy term - kd p1 - kp_arm M11 q1: on the arm's mean
 * motion dq1 = p1 / M11 the PD of kp_arm, kd; kd = kd_arm below horizontal,
 * kd_arm (1 + 2 cos^2 q2) above it). */
#define FR_SU_TOP_DAMPING 2.0
static double pump_step(const fr_params *p, const fr_swingup_params *s,
                        fr_swingup_state *st, const double q[2], const double dq[2])
{
    double sn = sin(q[1]), c = cos(q[1]);
    double M11 = TH(1) + TH(2) * sn * sn;
    double Er = 0.5 * (TH(4) - TH(3) * TH(3) * c * c / M11) * dq[1] * dq[1] +
                TH(5) * (c - 1.0);
    double p1 = M11 * dq[0] + TH(3) * c * dq[1];
    double f1 = TH(6) * dq[0] + TH(8) * tanh(p->beta * dq[0]);
    /* the arm's rotation energy p1^2 / (2 M11) the pendulum's sweep moves
     * into Er over the step */
    double sweep = st->m_prev > 0.0 ? 0.5 * p1 * p1 / (M11 * M11) * (M11 - st->m_prev) : 0.0;
    st->m_prev = M11;
    double eh = energy_estimate(p, s, st, fr_wrap_pi(q[1]), c, dq, Er, sweep);
    double tm = s->tau_max_nm;
    double te_max = s->accel_max_rad_s2 * TH(1);
    if (te_max > tm)
        te_max = tm;
    double tE;
    if (Er + 2.0 * TH(5) < s->kick_energy_j && fabs(dq[1]) < s->kick_speed_rad_s) {
        tE = te_max; /* hanging at rest: nothing to pump with yet */
    } else {
        double w = dq[1] * c;
        double sg = (w > 0.0) - (w < 0.0);
        tE = clamp_sym(s->k_energy * TH(1) * (eh - s->target_energy_j) * sg, te_max);
    }
    tE = travel_fade(tE, q[0], s->travel_rad);
    /* above horizontal the momentum is damped up to 1 + FR_SU_TOP_DAMPING
     * times harder: the catch finds the arm slow, not flung */
    double kd = s->kd_arm * (c > 0.0 ? 1.0 + FR_SU_TOP_DAMPING * c * c : 1.0);
    double tau = clamp_sym(f1 + tE - kd * p1 - s->kp_arm * M11 * q[0], tm);
    /* the next step's energy balance: (tau - f1) / M11 in the place of the
     * let-down's arm acceleration */
    st->a1_prev = (tau - f1) / M11;
    return tau;
}

double fr_swingup_step(const fr_params *p, const fr_swingup_params *s,
                       fr_swingup_state *st, int mode, const double q[2],
                       const double dq[2], double *v_out)
{
    if (mode == FR_SU_PUMP) {
        double tau = pump_step(p, s, st, q, dq);
        if (v_out)
            *v_out = st->a1_prev;
        return tau;
    }
    double sn = sin(q[1]), c = cos(q[1]);
    double E = 0.5 * TH(4) * dq[1] * dq[1] + TH(5) * (c - 1.0);
    double E_hang = -2.0 * TH(5);
    double eh = energy_estimate(p, s, st, fr_wrap_pi(q[1]), c, dq, E, 0.0);
    double amax = s->accel_max_rad_s2;
    double kE = s->let_down_k_energy;
    double kp = s->let_down_kp_arm;
    double kd = s->let_down_kd_arm;
    double err = eh - E_hang;
    double w = dq[1] * c;
    double sg = (w > 0.0) - (w < 0.0);
    double pump = clamp_sym(kE * err * sg + s->let_down_damping * w, amax);
    pump = travel_fade(pump, q[0], s->travel_rad);
    double v = pump - kp * q[0] - kd * dq[0];
    if (v_out)
        *v_out = v;
    /* collocated PFL: ddq1 = f_z1 + g_z1 tau = v, with g_z1 = theta4/det > 0 */
    double fz[2], gz[2];
    fr_model_fz_gz_sc(p, sn, c, dq, fz, gz);
    double tau = clamp_sym((v - fz[0]) / gz[0], s->tau_max_nm);
    /* the arm's acceleration the model makes of the torque (v, or what the
     * limit leaves of it): the next step's energy balance */
    st->a1_prev = fz[0] + gz[0] * tau;
    return tau;
}

int fr_swingup_caught(const fr_params *p, const fr_swingup_params *s,
                      double q2, double dq2)
{
    double qw = fr_wrap_pi(q2);
    /* inside the window and not leaving it: a pendulum that is already
     * moving away from upright would be caught on its way down */
    if (!(fabs(qw) <= s->catch_q2_rad) || qw * dq2 > 0.0)
        return 0;
    return fabs(fr_swingup_reduced_energy(p, qw, dq2)) <= s->catch_energy_j;
}

int fr_swingup_fell(const fr_swingup_params *s, double q2)
{
    return s->fall_back_q2_rad > 0.0 && fabs(fr_wrap_pi(q2)) > s->fall_back_q2_rad;
}

int fr_swingup_rested(const fr_params *p, const fr_swingup_params *s,
                      const double q[2], const double dq[2])
{
    double E = fr_swingup_energy(p, q[1], dq[1]);
    return fabs(E + 2.0 * TH(5)) <= s->rest_energy_j &&
           fabs(dq[0]) <= s->rest_speed_rad_s && fabs(dq[1]) <= s->rest_speed_rad_s;
}
