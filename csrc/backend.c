/* backend.c -- the calls that work on any backend. */
#include "backend.h"

void fr_backend_close(fr_backend *b)
{
    if (!b)
        return;
    b->ops->safe_off(b); /* zero torque before the device goes */
    b->ops->close(b);
}

int fr_backend_safe_off(fr_backend *b) { return b->ops->safe_off(b); }

double fr_backend_last_tau(const fr_backend *b) { return b->last_tau; }

int fr_backend_timed_io(const fr_backend *b) { return (b->ops->caps & FR_BK_TIMED_IO) != 0; }

int fr_backend_read(fr_backend *b, double q_m[2], double q_true[2])
{
    return b->ops->read(b, q_m, q_true);
}

int fr_backend_write(fr_backend *b, double tau_nm)
{
    return b->ops->write(b, tau_nm);
}
