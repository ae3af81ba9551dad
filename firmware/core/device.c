/* device.c -- the device's session, state machine, watchdog and limits
 * (device.h is the contract). */
#include <string.h>

#include "device.h"

static const float FD_2PI = 6.2831853f;

static void drive_off(fd_device *d)
{
    d->applied = 0;
    d->port.apply(d->port.ctx, 0.0f, 0);
}

static void fault(fd_device *d, uint8_t cause)
{
    d->state = FL_ST_FAULT;
    d->latched |= cause;
    drive_off(d);
}

void fd_init(fd_device *d, const fd_config *cfg, const fd_port *port)
{
    memset(d, 0, sizeof *d);
    d->cfg = *cfg;
    d->port = *port;
    d->state = FL_ST_BOOT_SAFE;
    d->events = FL_F_RESET;
    d->watchdog_us = cfg->watchdog_us;
    fl_parser_init(&d->ps);
    drive_off(d); /* first thing: whatever the pins held, zero and disabled */
}

int32_t fd_enc_extend(fd_enc *e, uint16_t raw)
{
    if (!e->primed) {
        e->primed = 1;
        e->last = raw;
        e->count = 0;
        return 0;
    }
    int16_t delta = (int16_t)(uint16_t)(raw - e->last);
    e->last = raw;
    e->count += delta;
    return e->count;
}

const char *fd_state_name(uint8_t state)
{
    switch (state) {
    case FL_ST_BOOT_SAFE: return "BOOT_SAFE";
    case FL_ST_IDLE: return "IDLE";
    case FL_ST_ARMED: return "ARMED";
    case FL_ST_FAULT: return "FAULT";
    default: return "?";
    }
}

static void send(fd_device *d, uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint8_t f[FL_MAX_FRAME];
    size_t n = fl_frame(f, type, d->tx_seq++, payload, len);
    if (d->cfg.version != FL_VERSION) {
        f[1] = d->cfg.version; /* a device of another version (tests) */
        uint16_t c = fl_crc16(0xFFFFu, f + 1, (size_t)FL_HEADER - 1 + len);
        f[FL_HEADER + len] = (uint8_t)c;
        f[FL_HEADER + len + 1] = (uint8_t)(c >> 8);
    }
    d->port.send(d->port.ctx, f, (uint32_t)n);
}

static int arm_beyond(const fd_device *d, const int32_t c[2])
{
    if (!(d->cfg.arm_limit_rad > 0.0f) || d->cfg.counts_per_rev[0] == 0)
        return 0;
    float q1 = (float)c[0] * FD_2PI / (float)d->cfg.counts_per_rev[0];
    return q1 > d->cfg.arm_limit_rad || q1 < -d->cfg.arm_limit_rad;
}

static void on_hello(fd_device *d, const fl_hello *h)
{
    uint32_t w = h->watchdog_us ? h->watchdog_us : d->cfg.watchdog_us;
    if (w < d->cfg.watchdog_min_us)
        w = d->cfg.watchdog_min_us;
    if (w > d->cfg.watchdog_max_us)
        w = d->cfg.watchdog_max_us;
    d->watchdog_us = w;
    /* a new session starts disarmed, its faults cleared */
    d->state = FL_ST_IDLE;
    d->latched = 0;
    d->events = 0;
    d->rx_primed = 0;
    drive_off(d);
    fl_ident id;
    memset(&id, 0, sizeof id);
    id.version = d->cfg.version;
    id.fw_major = FD_FW_MAJOR;
    id.fw_minor = FD_FW_MINOR;
    id.fw_patch = FD_FW_PATCH;
    memcpy(id.board, d->cfg.board, sizeof id.board);
    id.serial = d->cfg.serial;
    id.counts_per_rev[0] = d->cfg.counts_per_rev[0];
    id.counts_per_rev[1] = d->cfg.counts_per_rev[1];
    id.output_lsb = d->cfg.output_lsb;
    id.output_max = d->cfg.output_max;
    id.arm_limit_rad = d->cfg.arm_limit_rad;
    id.watchdog_us = d->watchdog_us;
    id.output_kind = d->cfg.output_kind;
    uint8_t p[FL_MAX_PAYLOAD];
    send(d, FL_T_IDENT, p, fl_put_ident(p, &id));
}

static void on_cmd(fd_device *d, const fl_cmd *c, uint16_t seq, uint32_t now)
{
    d->n_cmds++;
    if (d->rx_primed && seq != d->rx_expect)
        d->events |= FL_F_SEQ_GAP;
    d->rx_expect = (uint16_t)(seq + 1);
    d->rx_primed = 1;
    d->last_cmd_us = now; /* a valid command feeds the watchdog */

    int enable = (c->flags & FL_CMD_ENABLE) != 0;
    if ((c->flags & FL_CMD_CLEAR) && !enable && d->state == FL_ST_FAULT) {
        d->state = FL_ST_IDLE;
        d->latched = 0;
    }
    if (enable && d->state == FL_ST_IDLE)
        d->state = FL_ST_ARMED;
    else if (enable && d->state != FL_ST_ARMED) {
        d->events |= FL_F_ENABLE_REFUSED; /* BOOT_SAFE needs a HELLO, FAULT a CLEAR */
        d->n_refused++;
    } else if (!enable && d->state == FL_ST_ARMED)
        d->state = FL_ST_IDLE;
    if ((c->flags & FL_CMD_VOLTAGE) != (d->cfg.output_kind ? FL_CMD_VOLTAGE : 0u) &&
        d->state == FL_ST_ARMED) {
        d->events |= FL_F_ENABLE_REFUSED; /* the other unit than this device drives */
        d->n_refused++;
        d->state = FL_ST_IDLE;
    }

    int32_t counts[2];
    d->port.read_counts(d->port.ctx, counts);
    if (d->state == FL_ST_ARMED && arm_beyond(d, counts)) {
        d->n_arm_limit++;
        fault(d, FL_F_ARM_LIMIT);
    }
    if (d->state == FL_ST_ARMED) {
        int32_t lim = (int32_t)(d->cfg.output_max / d->cfg.output_lsb);
        int32_t out = c->output;
        if (out > lim || out < -lim) {
            out = out > 0 ? lim : -lim;
            d->events |= FL_F_CLAMPED;
        }
        d->applied = (int16_t)out;
        d->port.apply(d->port.ctx, (float)out * d->cfg.output_lsb, 1);
    } else {
        drive_off(d);
    }
    if (d->ps.crc_errors + d->ps.bad_version != d->rx_bad_seen) {
        d->rx_bad_seen = d->ps.crc_errors + d->ps.bad_version;
        d->events |= FL_F_RX_ERROR;
    }
    fl_sample s = {now, {counts[0], counts[1]}, c->host_tick, d->applied, d->state,
                   (uint8_t)(d->latched | d->events)};
    d->events = 0;
    uint8_t p[FL_MAX_PAYLOAD];
    send(d, FL_T_SAMPLE, p, fl_put_sample(p, &s));
}

void fd_rx_byte(fd_device *d, uint8_t b, uint32_t now_us)
{
    fl_msg m;
    if (fl_parser_feed(&d->ps, b, &m))
        fd_handle(d, &m, now_us);
}

void fd_handle(fd_device *d, const fl_msg *mp, uint32_t now_us)
{
    fl_msg m = *mp;
    if (m.type == FL_T_HELLO) {
        fl_hello h;
        if (fl_get_hello(m.payload, m.len, &h) == 0)
            on_hello(d, &h);
    } else if (m.type == FL_T_CMD) {
        fl_cmd c;
        if (fl_get_cmd(m.payload, m.len, &c) == 0)
            on_cmd(d, &c, m.seq, now_us);
    }
}

void fd_poll(fd_device *d, uint32_t now_us)
{
    if (d->state != FL_ST_ARMED)
        return;
    if ((uint32_t)(now_us - d->last_cmd_us) > d->watchdog_us) {
        d->n_watchdog++;
        fault(d, FL_F_WATCHDOG);
        return;
    }
    int32_t counts[2];
    d->port.read_counts(d->port.ctx, counts);
    if (arm_beyond(d, counts)) {
        d->n_arm_limit++;
        fault(d, FL_F_ARM_LIMIT);
    }
}
