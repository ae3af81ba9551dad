/* link_proto.c -- the serial link's frames: CRC, encoders, parser
 * (link_proto.h is the contract, docs/link-protocol.md the description). */
#include <string.h>

#include "link_proto.h"

uint16_t fl_crc16(uint16_t crc, const uint8_t *p, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        crc ^= (uint16_t)((uint16_t)p[i] << 8);
        for (int k = 0; k < 8; k++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (uint8_t)(v >> (8 * i));
}

static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static void putf(uint8_t *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    put32(p, u);
}

static float getf(const uint8_t *p)
{
    uint32_t u = get32(p);
    float f;
    memcpy(&f, &u, 4);
    return f;
}

size_t fl_frame(uint8_t *out, uint8_t type, uint16_t seq, const uint8_t *payload, uint8_t len)
{
    out[0] = FL_SYNC;
    out[1] = FL_VERSION;
    out[2] = type;
    out[3] = len;
    put16(out + 4, seq);
    if (len)
        memcpy(out + FL_HEADER, payload, len);
    put16(out + FL_HEADER + len, fl_crc16(0xFFFFu, out + 1, (size_t)FL_HEADER - 1 + len));
    return (size_t)FL_OVERHEAD + len;
}

uint8_t fl_put_hello(uint8_t *p, const fl_hello *m)
{
    p[0] = m->version;
    p[1] = m->flags;
    put16(p + 2, m->period_us);
    put32(p + 4, m->watchdog_us);
    return 8;
}

int fl_get_hello(const uint8_t *p, uint8_t len, fl_hello *m)
{
    if (len != 8)
        return -1;
    m->version = p[0];
    m->flags = p[1];
    m->period_us = get16(p + 2);
    m->watchdog_us = get32(p + 4);
    return 0;
}

uint8_t fl_put_cmd(uint8_t *p, const fl_cmd *m)
{
    put32(p, m->host_tick);
    put16(p + 4, (uint16_t)m->output);
    p[6] = m->flags;
    p[7] = m->reserved;
    return 8;
}

int fl_get_cmd(const uint8_t *p, uint8_t len, fl_cmd *m)
{
    if (len != 8)
        return -1;
    m->host_tick = get32(p);
    m->output = (int16_t)get16(p + 4);
    m->flags = p[6];
    m->reserved = p[7];
    return 0;
}

uint8_t fl_put_sample(uint8_t *p, const fl_sample *m)
{
    put32(p, m->t_us);
    put32(p + 4, (uint32_t)m->count[0]);
    put32(p + 8, (uint32_t)m->count[1]);
    put32(p + 12, m->host_tick);
    put16(p + 16, (uint16_t)m->applied);
    p[18] = m->state;
    p[19] = m->faults;
    return 20;
}

int fl_get_sample(const uint8_t *p, uint8_t len, fl_sample *m)
{
    if (len != 20)
        return -1;
    m->t_us = get32(p);
    m->count[0] = (int32_t)get32(p + 4);
    m->count[1] = (int32_t)get32(p + 8);
    m->host_tick = get32(p + 12);
    m->applied = (int16_t)get16(p + 16);
    m->state = p[18];
    m->faults = p[19];
    return 0;
}

uint8_t fl_put_ident(uint8_t *p, const fl_ident *m)
{
    p[0] = m->version;
    p[1] = m->fw_major;
    p[2] = m->fw_minor;
    p[3] = m->fw_patch;
    memcpy(p + 4, m->board, 16);
    put32(p + 20, m->serial);
    put32(p + 24, m->counts_per_rev[0]);
    put32(p + 28, m->counts_per_rev[1]);
    putf(p + 32, m->output_lsb);
    putf(p + 36, m->output_max);
    putf(p + 40, m->arm_limit_rad);
    put32(p + 44, m->watchdog_us);
    p[48] = m->output_kind;
    p[49] = p[50] = p[51] = 0;
    return 52;
}

int fl_get_ident(const uint8_t *p, uint8_t len, fl_ident *m)
{
    if (len < 1)
        return -1;
    m->version = p[0]; /* a device of another version: the caller says so */
    if (len != 52)
        return -1;
    m->fw_major = p[1];
    m->fw_minor = p[2];
    m->fw_patch = p[3];
    memcpy(m->board, p + 4, 16);
    m->board[15] = '\0';
    m->serial = get32(p + 20);
    m->counts_per_rev[0] = get32(p + 24);
    m->counts_per_rev[1] = get32(p + 28);
    m->output_lsb = getf(p + 32);
    m->output_max = getf(p + 36);
    m->arm_limit_rad = getf(p + 40);
    m->watchdog_us = get32(p + 44);
    m->output_kind = p[48];
    memset(m->reserved, 0, sizeof m->reserved);
    return 0;
}

void fl_parser_init(fl_parser *ps) { memset(ps, 0, sizeof *ps); }

/* drop the first byte of the buffer and restart at the next sync byte */
static void resync(fl_parser *ps)
{
    uint8_t i = 1;
    while (i < ps->n && ps->buf[i] != FL_SYNC)
        i++;
    ps->junk_bytes += i;
    memmove(ps->buf, ps->buf + i, (size_t)(ps->n - i));
    ps->n = (uint8_t)(ps->n - i);
}

/* 1: buf holds a complete good frame; 0: needs more bytes; -1: resync'd */
static int check(fl_parser *ps)
{
    if (ps->n >= 4) {
        if (ps->buf[3] > FL_MAX_PAYLOAD) {
            resync(ps);
            return -1;
        }
        size_t total = (size_t)FL_OVERHEAD + ps->buf[3];
        if (ps->n < total)
            return 0;
        uint16_t want = get16(ps->buf + FL_HEADER + ps->buf[3]);
        if (fl_crc16(0xFFFFu, ps->buf + 1, (size_t)FL_HEADER - 1 + ps->buf[3]) != want) {
            ps->crc_errors++;
            resync(ps);
            return -1;
        }
        if (ps->buf[1] != FL_VERSION) {
            ps->bad_version++;
            ps->other_version = ps->buf[1];
            ps->n = 0;
            return -1;
        }
        return 1;
    }
    return 0;
}

int fl_parser_feed(fl_parser *ps, uint8_t b, fl_msg *msg)
{
    if (ps->n == 0 && b != FL_SYNC) {
        ps->junk_bytes++;
        return 0;
    }
    ps->buf[ps->n++] = b;
    int r;
    while ((r = check(ps)) < 0)
        ; /* the bytes kept after a resync may hold a frame start */
    if (r == 0)
        return 0;
    msg->type = ps->buf[2];
    msg->len = ps->buf[3];
    msg->seq = get16(ps->buf + 4);
    msg->payload = ps->buf + FL_HEADER;
    ps->n = 0; /* valid until the next feed: the bytes stay in buf */
    ps->frames++;
    return 1;
}
