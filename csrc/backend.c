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
