/* kalman.c -- the steady-state Kalman velocity estimate (FR_VEL_KALMAN).
 *
 * Per joint, the constant-acceleration model x = [q, dq, ddq] sampled at the
 * periods that passed, h = n T:
 *   x- = F(h) x,  F(h) = [[1, h, h^2/2], [0, 1, h], [0, 0, 1]]  (= F(T)^n)
 *   x  = x- + K r,  r = q_m - q-  (wrapped into (-pi, pi])
 * with K the steady-state gain computed outside the tick
 * (furuta_rt/kalman.py: the discrete Riccati equation of the sampled
 * white-jerk model, R = Delta^2/12 from the encoder resolution).  A late
 * tick predicts over every period that passed and corrects once with the
 * steady-state gain.  A handful of multiply-adds per joint, no division.
 *
 * With the plant model (FR_KMODEL_PLANT) the state is q, dq alone and the
 * acceleration of the prediction is u = f_z + g_z tau of eqs. (2)-(4) at the
 * last estimate and the torque held until the next sample
 * (fr_vel_model_input, after the tick's write); x[2] then holds that u,
 * and K2 = 0.
 *
 * RT: fr_kalman_step, fr_vel_model_input.  any: fr_kalman_check.
 */
#include <math.h>

#include "furuta.h"

static const double FR_PI = 3.14159265358979323846;

int fr_kalman_check(const double K[3])
{
    /* a steady-state gain of this model: 0 < K0 <= 1, K1, K2 >= 0, finite */
    return isfinite(K[0]) && isfinite(K[1]) && isfinite(K[2]) && K[0] > 0.0 &&
           K[0] <= 1.0 && K[1] >= 0.0 && K[2] >= 0.0;
}

void fr_kalman_step(fr_vel_state *s, int j, double z, uint64_t periods)
{
    double *x = s->x[j];
    const double *K = s->K[j];
    double h = s->T * (double)(periods ? periods : 1);
    /* predict over the periods that passed, the acceleration held: the
     * estimated one, or the plant's */
    double a = s->model == FR_KMODEL_PLANT ? s->u[j] : x[2];
    double q = x[0] + h * x[1] + 0.5 * h * h * a;
    double v = x[1] + h * a;
    /* the innovation, wrapped: a wrapped angle (q2) crossing +-pi moves the
     * prediction to the measurement's side */
    double r = z - q;
    if (r > FR_PI || r <= -FR_PI) {
        double k = floor((r + FR_PI) / (2.0 * FR_PI));
        r -= 2.0 * FR_PI * k;
        q += 2.0 * FR_PI * k;
    }
    x[0] = q + K[0] * r;
    x[1] = v + K[1] * r;
    x[2] = a + K[2] * r;
}

void fr_vel_model_input(fr_vel_state *s, const fr_params *model, double tau)
{
    if (s->method != FR_VEL_KALMAN || s->model != FR_KMODEL_PLANT)
        return;
    double q[2] = {s->x[0][0], s->x[1][0]}, dq[2] = {s->x[0][1], s->x[1][1]};
    double fz[2], gz[2];
    fr_model_fz_gz(model, q, dq, fz, gz);
    if (!isfinite(tau))
        tau = 0.0;
    for (int j = 0; j < 2; j++) {
        double u = fz[j] + gz[j] * tau;
        s->u[j] = isfinite(u) ? u : 0.0;
    }
}
