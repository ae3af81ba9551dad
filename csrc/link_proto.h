/* link_proto.h -- the serial link's wire protocol (docs/link-protocol.md):
 * frame layout, message payloads, CRC-16, the encoder and an incremental
 * parser.  Portable C11, no OS, no allocation: the host backend
 * (backend_link.c) and the firmware (firmware/core) compile the same file.
 *
 * Frame: 0xA5 | version | type | length | seq (u16 LE) | payload | crc (u16 LE)
 * crc: CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over version..payload.
 * All multi-byte fields little-endian.                                   */
#ifndef FURUTA_LINK_PROTO_H
#define FURUTA_LINK_PROTO_H

#include <stddef.h>
#include <stdint.h>

#define FL_SYNC 0xA5u
#define FL_VERSION 1u
#define FL_HEADER 6u           /* sync, version, type, length, seq */
#define FL_OVERHEAD 8u         /* header + crc */
#define FL_MAX_PAYLOAD 64u
#define FL_MAX_FRAME (FL_OVERHEAD + FL_MAX_PAYLOAD)

/* message types: host -> device below 0x80, device -> host from 0x80 */
#define FL_T_HELLO 0x01u       /* fl_hello: start a session, ask for identity */
#define FL_T_CMD 0x02u         /* fl_cmd: the output for this tick */
#define FL_T_IDENT 0x81u       /* fl_ident: the answer to HELLO */
#define FL_T_SAMPLE 0x82u      /* fl_sample: the answer to every CMD */

/* fl_cmd.flags */
#define FL_CMD_ENABLE 1u       /* amplifier enable on, output applied */
#define FL_CMD_VOLTAGE 2u      /* output is a voltage (else a torque) */
#define FL_CMD_CLEAR 4u        /* clear a latched FAULT (with ENABLE off) */

/* device states (fl_sample.state) */
#define FL_ST_BOOT_SAFE 0u     /* after reset: output 0, enable off, until HELLO */
#define FL_ST_IDLE 1u          /* session open: output 0, enable off */
#define FL_ST_ARMED 2u         /* enable on, output = clamp(command) */
#define FL_ST_FAULT 3u         /* latched: output 0, enable off, until CLEAR */

/* fault bits (fl_sample.faults; latched causes of FAULT, and events) */
#define FL_F_WATCHDOG 1u       /* no valid command within the watchdog */
#define FL_F_ARM_LIMIT 2u      /* |q1| beyond the device's arm limit */
#define FL_F_CLAMPED 4u        /* this command was clamped (not a fault) */
#define FL_F_RESET 8u          /* the device rebooted since the last HELLO */
#define FL_F_RX_ERROR 16u      /* a bad frame arrived since the last sample */
#define FL_F_SEQ_GAP 32u       /* a command sequence gap since the last sample */
#define FL_F_ENABLE_REFUSED 64u /* enable asked in BOOT_SAFE or FAULT */

typedef struct {
    uint8_t version;           /* the protocol version the host speaks */
    uint8_t flags;             /* 0 */
    uint16_t period_us;        /* the host's nominal period */
    uint32_t watchdog_us;      /* asked watchdog; 0 = the device's default */
} fl_hello;                    /* 8 bytes */

typedef struct {
    uint32_t host_tick;        /* the host's tick index (echoed) */
    int16_t output;            /* output in LSBs of fl_ident.output_lsb */
    uint8_t flags;             /* FL_CMD_* */
    uint8_t reserved;
} fl_cmd;                      /* 8 bytes */

typedef struct {
    uint32_t t_us;             /* device clock at the sample, us (wraps) */
    int32_t count[2];          /* arm, pendulum encoder counts since boot */
    uint32_t host_tick;        /* the command this answers */
    int16_t applied;           /* the output applied now (after clamp), LSBs */
    uint8_t state;             /* FL_ST_* */
    uint8_t faults;            /* FL_F_* */
} fl_sample;                   /* 20 bytes */

typedef struct {
    uint8_t version;           /* the protocol version the device speaks */
    uint8_t fw_major, fw_minor, fw_patch;
    char board[16];            /* identity, NUL-padded */
    uint32_t serial;           /* board serial / unique id (low 32 bits) */
    uint32_t counts_per_rev[2];
    float output_lsb;          /* N*m (torque) or V (voltage) per LSB */
    float output_max;          /* the clamp the device enforces, same unit */
    float arm_limit_rad;       /* |q1| the device trips beyond (0 = off) */
    uint32_t watchdog_us;      /* the watchdog in force */
    uint8_t output_kind;       /* 0 torque (N*m), 1 voltage (V) */
    uint8_t reserved[3];
} fl_ident;                    /* 52 bytes */

/* CRC-16/CCITT-FALSE of n bytes, continuing from crc (start 0xFFFF). */
uint16_t fl_crc16(uint16_t crc, const uint8_t *p, size_t n);

/* the whole frame into out (>= FL_OVERHEAD + len); returns its length */
size_t fl_frame(uint8_t *out, uint8_t type, uint16_t seq, const uint8_t *payload,
                uint8_t len);

/* payload codecs (little-endian, packed); encode returns the length */
uint8_t fl_put_hello(uint8_t *p, const fl_hello *m);
uint8_t fl_put_cmd(uint8_t *p, const fl_cmd *m);
uint8_t fl_put_sample(uint8_t *p, const fl_sample *m);
uint8_t fl_put_ident(uint8_t *p, const fl_ident *m);
int fl_get_hello(const uint8_t *p, uint8_t len, fl_hello *m);   /* 0 ok, -1 bad length */
int fl_get_cmd(const uint8_t *p, uint8_t len, fl_cmd *m);
int fl_get_sample(const uint8_t *p, uint8_t len, fl_sample *m);
int fl_get_ident(const uint8_t *p, uint8_t len, fl_ident *m);

/* the incremental parser: feed bytes one at a time */
typedef struct {
    uint8_t buf[FL_MAX_FRAME];
    uint8_t n;                 /* bytes in buf */
    uint32_t crc_errors;       /* frames whose crc did not match */
    uint32_t junk_bytes;       /* bytes outside any frame */
    uint32_t bad_version;      /* frames of another protocol version */
    uint32_t frames;           /* good frames */
    uint8_t other_version;     /* the version of the last such frame */
} fl_parser;

typedef struct {
    uint8_t type;
    uint8_t len;
    uint16_t seq;
    const uint8_t *payload;    /* into the parser's buffer: valid until the next feed */
} fl_msg;

void fl_parser_init(fl_parser *ps);
/* 1 when byte b completed a good frame (msg filled), 0 otherwise */
int fl_parser_feed(fl_parser *ps, uint8_t b, fl_msg *msg);

#endif
