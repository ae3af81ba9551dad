/* reference.c -- the desired arm trajectory q_d1(t) with analytic
 * derivatives.  New shapes go here as another FR_REF_* case. */
#include <math.h>

#include "furuta.h"

int fr_ref_check(const fr_ref_params *r)
{
    if (!isfinite(r->amplitude_rad) || !isfinite(r->omega_rad_s) ||
        !isfinite(r->offset_rad))
        return FR_EINVAL;
    switch (r->shape) {
    case FR_REF_SINE:
    case FR_REF_CONSTANT:
        return FR_OK;
    case FR_REF_MULTISINE:
        if (r->n_tones < 1 || r->n_tones > FR_REF_MAX_TONES)
            return FR_EINVAL;
        for (int k = 0; k < r->n_tones; k++)
            if (!isfinite(r->tone_amp_rad[k]) || !isfinite(r->tone_omega_rad_s[k]) ||
                !isfinite(r->tone_phase_rad[k]))
                return FR_EINVAL;
        return FR_OK;
    default:
        return FR_EINVAL;
    }
}

void fr_ref_eval(const fr_ref_params *r, double t, fr_ref_out *out)
{
    switch (r->shape) {
    case FR_REF_SINE: {
        double w = r->omega_rad_s, a = r->amplitude_rad;
        double s = sin(w * t), c = cos(w * t);
        out->qd1 = r->offset_rad + a * s;
        out->dqd1 = a * w * c;
        out->ddqd1 = -a * w * w * s;
        break;
    }
    case FR_REF_MULTISINE: {
        double q = r->offset_rad, dq = 0.0, ddq = 0.0;
        for (int k = 0; k < r->n_tones; k++) {
            double w = r->tone_omega_rad_s[k], a = r->tone_amp_rad[k];
            double ph = w * t + r->tone_phase_rad[k];
            double s = sin(ph), c = cos(ph);
            q += a * s;
            dq += a * w * c;
            ddq -= a * w * w * s;
        }
        out->qd1 = q;
        out->dqd1 = dq;
        out->ddqd1 = ddq;
        break;
    }
    default: /* FR_REF_CONSTANT; fr_ref_check rejects anything else */
        out->qd1 = r->offset_rad;
        out->dqd1 = 0.0;
        out->ddqd1 = 0.0;
        break;
    }
}

void fr_ref_blend(const fr_ref_params *from, const fr_ref_params *to,
                  double t_start, double ramp_s, double t, fr_ref_out *out)
{
    fr_ref_eval(to, t, out);
    double u = ramp_s > 0.0 ? (t - t_start) / ramp_s : 1.0;
    if (u >= 1.0)
        return;
    if (u < 0.0)
        u = 0.0;
    fr_ref_out a;
    fr_ref_eval(from, t, &a);
    /* s = 10u^3 - 15u^4 + 6u^5 (C2), and its time derivatives */
    double s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
    double ds = 30.0 * u * u * (1.0 - u) * (1.0 - u) / ramp_s;
    double dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (ramp_s * ramp_s);
    double f = out->qd1 - a.qd1, df = out->dqd1 - a.dqd1, ddf = out->ddqd1 - a.ddqd1;
    out->qd1 = a.qd1 + s * f;
    out->dqd1 = a.dqd1 + ds * f + s * df;
    out->ddqd1 = a.ddqd1 + dds * f + 2.0 * ds * df + s * ddf;
}
