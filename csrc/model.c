/* model.c -- eqs. (1)-(4): the Furuta pendulum dynamics, written once.
 * Used by the plant (plant.c) and by the model-based controllers. */
#include <math.h>

#include "furuta.h"

#define TH(i) (p->theta[(i) - 1])

/* tanh, 80 times per plant tick, where libm's (or expm1) was the longest
 * part of a model evaluation.  The method of Cody and Waite ("Software
 * Manual for the Elementary Functions", 1980, ch. 13): for |x| <= ln(3)/2,
 * x + x g P(g)/Q(g) with g = x^2 and their rational approximation for 53-bit
 * doubles; above, 1 - 2/(e^2|x| + 1) (tanh >= 1/2 there: nothing cancels);
 * exactly +-1 beyond 20.  Within 1e-15 relative of numpy's tanh on every
 * branch (tests/test_model.py). */
static inline double fr_tanh(double x)
{
    double a = fabs(x);
    if (a > 20.0)
        return copysign(1.0, x);
    if (a > 0.54930614433405484570) /* ln(3)/2 */
        return copysign(1.0 - 2.0 / (exp(2.0 * a) + 1.0), x);
    double g = a * a;
    double pg = ((-0.96437492777225469787e+0 * g - 0.99225929672236083313e+2) * g -
                 0.16134119023996228053e+4) * g;
    double qg = ((g + 0.11274474380534949335e+3) * g + 0.22337720718962312926e+4) * g +
                0.48402357071988688686e+4;
    return copysign(a + a * (pg / qg), x);
}

void fr_model_M(const fr_params *p, const double q[2], double M[4])
{
    double s = sin(q[1]), c = cos(q[1]);
    M[0] = TH(1) + TH(2) * s * s;
    M[1] = TH(3) * c;
    M[2] = M[1];
    M[3] = TH(4);
}

void fr_model_C(const fr_params *p, const double q[2], const double dq[2],
                double C[4])
{
    double s2 = sin(2.0 * q[1]);
    C[0] = 0.5 * TH(2) * dq[1] * s2;
    C[1] = -TH(3) * dq[1] * sin(q[1]) + 0.5 * TH(2) * dq[0] * s2;
    C[2] = -0.5 * TH(2) * dq[0] * s2;
    C[3] = 0.0;
}

void fr_model_g(const fr_params *p, const double q[2], double g[2])
{
    g[0] = 0.0;
    g[1] = -TH(5) * sin(q[1]);
}

void fr_model_fv(const fr_params *p, const double dq[2], double fv[2])
{
    fv[0] = TH(6) * dq[0];
    fv[1] = TH(7) * dq[1];
}

void fr_model_fc(const fr_params *p, const double dq[2], double fc[2])
{
    fc[0] = TH(8) * fr_tanh(p->beta * dq[0]);
    fc[1] = TH(9) * fr_tanh(p->beta * dq[1]);
}

/* f_z and g_z with every term of M, C, g, f_v, f_c written out, so that
 * sin q2 and cos q2 are computed once: this runs 40 times per plant tick.
 * The terms are grouped so that little waits on sin and cos (the last
 * inputs to be ready in the plant's RK4 chain): C dq = [s (c P - R),
 * -Q s c] with P = 2 theta2 dq1 dq2, R = theta3 dq2^2, Q = theta2 dq1^2, and
 * det M = theta1 theta4 + theta2 theta4 s^2 - theta3^2 c^2 (> 0: theta1
 * theta4 > theta3^2).  The separate M, C, g, f_v, f_c above are the same
 * terms as printed, for tests and analysis; tests check the two against
 * each other and against numpy. */
void fr_model_fz_gz(const fr_params *p, const double q[2], const double dq[2],
                    double fz[2], double gz[2])
{
    fr_model_fz_gz_sc(p, sin(q[1]), cos(q[1]), dq, fz, gz);
}

void fr_model_fz_gz_sc(const fr_params *p, double s, double c,
                       const double dq[2], double fz[2], double gz[2])
{
    /* the parts without q2 first: they are ready before sin and cos are */
    double w0 = dq[0], w1 = dq[1];
    double P = 2.0 * TH(2) * w0 * w1, R = TH(3) * w1 * w1, Q = TH(2) * w0 * w0;
    double v0 = -TH(6) * w0 - TH(8) * fr_tanh(p->beta * w0);
    double v1 = -TH(7) * w1 - TH(9) * fr_tanh(p->beta * w1);
    double det0 = TH(1) * TH(4), kss = TH(2) * TH(4), kcc = TH(3) * TH(3);

    /* b = -C dq - g - f_v - f_c, with C dq = [s (c P - R), -Q s c] */
    double b0 = v0 - s * (c * P - R);
    double b1 = v1 + s * (Q * c + TH(5));
    double M11 = TH(1) + TH(2) * (s * s), M12 = TH(3) * c, M22 = TH(4);
    double inv_det = 1.0 / (det0 + (kss * (s * s) - kcc * (c * c)));

    /* M^-1 = [M22 -M12; -M12 M11] / det */
    fz[0] = (M22 * b0 - M12 * b1) * inv_det;
    fz[1] = (M11 * b1 - M12 * b0) * inv_det;
    gz[0] = M22 * inv_det;
    gz[1] = -M12 * inv_det;
}

void fr_model_accel(const fr_params *p, const double q[2], const double dq[2],
                    double tau, double ddq[2])
{
    double fz[2], gz[2];
    fr_model_fz_gz(p, q, dq, fz, gz);
    ddq[0] = fz[0] + gz[0] * tau;
    ddq[1] = fz[1] + gz[1] * tau;
}
