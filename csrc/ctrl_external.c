/* ctrl_external.c -- FR_CTRL_EXTERNAL: the torque an agent outside the
 * process writes into the action slot (action.h), taken in the tick.
 *
 * Each tick reads the slot; a new count is a new action, taken and acked.
 * No new action for more than stale_ticks ticks (since the last one, or
 * since the kind was reset at engagement or at a catch, when the action is
 * 0 until a new one comes) is a dead or late writer: zero torque and the
 * trip FR_TRIP_ACTION_STALE, by name, in that tick.  Without a slot
 * attached the kind trips at once.  A "hanging" kind: the tick skips the
 * upright q2 limit (a policy may swing the pendulum); every other limit and
 * the torque clamp stay the tick's. */
#include "action.h"
#include "controller.h"

static int ext_check(const fr_ctrl_params *c)
{
    return c->ext.stale_ticks > 0 ? FR_OK : FR_EINVAL;
}

static void ext_reset(const fr_ctrl_params *c, fr_ctrl_state *s, double T)
{
    (void)c, (void)T;
    fr_ext_state *e = &s->ext;
    const fr_action_slot *slot = __atomic_load_n(&e->slot, __ATOMIC_ACQUIRE);
    double tau;
    int64_t t;
    uint64_t n = 0;
    if (slot && fr_action_read(slot, &tau, &n, &t) != FR_OK)
        n = e->seen; /* mid-write: the next read takes it as new */
    e->seen = n;
    e->age = 0;
    e->tau_nm = 0.0;
}

static double ext_step(const fr_params *p, const fr_ctrl_params *c, fr_ctrl_state *s,
                       const fr_ctrl_in *in, double *y)
{
    (void)p, (void)in, (void)y;
    fr_ext_state *e = &s->ext;
    fr_action_slot *slot = __atomic_load_n(&e->slot, __ATOMIC_ACQUIRE);
    double tau;
    uint64_t n;
    int64_t t;
    if (slot && fr_action_read(slot, &tau, &n, &t) == FR_OK && n != e->seen) {
        e->seen = n;
        e->age = 0;
        e->tau_nm = tau; /* a non-finite one trips in the tick's clamp */
        fr_action_ack(slot, n);
    } else if (e->age < UINT32_MAX) {
        e->age++;
    }
    if (!slot || e->age > c->ext.stale_ticks) {
        s->trip = FR_TRIP_ACTION_STALE;
        return 0.0;
    }
    return e->tau_nm;
}

static const fr_ctrl_ops external_ops = {FR_CTRL_EXTERNAL, 1, ext_check, ext_reset, ext_step};
FR_CTRL_REGISTER(external_ops);
