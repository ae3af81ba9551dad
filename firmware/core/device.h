/* device.h -- the device side of the serial link, portable C11, no OS, no
 * allocation: the protocol session, the state machine BOOT_SAFE -> IDLE ->
 * ARMED -> FAULT, the command watchdog, the output clamp, the arm-angle
 * limit and the encoder bookkeeping.  A port (firmware/ports/...) supplies
 * the clock, the encoders, the output stage and the byte transmitter
 * through fd_port, and feeds received bytes and the time in.
 *
 * Safety (docs/safety.md): the output is zero and the amplifier enable off
 * in every state but ARMED; ARMED is entered only by a valid command with
 * ENABLE after a HELLO; the watchdog, the arm limit and a reset leave it. */
#ifndef FURUTA_FW_DEVICE_H
#define FURUTA_FW_DEVICE_H

#include <stdint.h>

#include "link_proto.h"

#define FD_FW_MAJOR 1
#define FD_FW_MINOR 0
#define FD_FW_PATCH 0

typedef struct {
    void *ctx;
    /* the encoders now, counts since boot (fd_enc_extend for 16-bit timers) */
    void (*read_counts)(void *ctx, int32_t counts[2]);
    /* drive the output stage: output in the unit of output_kind; enable 0
     * must cut the drive by itself (the amplifier's enable input) */
    void (*apply)(void *ctx, float output, int enable);
    /* queue bytes for the host (never blocks for long: a UART FIFO or USB) */
    void (*send)(void *ctx, const uint8_t *p, uint32_t n);
} fd_port;

typedef struct {
    char board[16];
    uint32_t serial;
    uint32_t counts_per_rev[2];
    float output_lsb;           /* output unit per LSB */
    float output_max;           /* the clamp, output unit */
    float arm_limit_rad;        /* 0 = off */
    uint32_t watchdog_us;       /* default */
    uint32_t watchdog_min_us, watchdog_max_us; /* a HELLO's ask is held to these */
    uint8_t output_kind;        /* 0 torque N*m, 1 voltage V */
    uint8_t version;            /* the protocol version spoken (FL_VERSION;
                                   else only for tests of a wrong device) */
} fd_config;

typedef struct {
    int32_t count;              /* extended count */
    uint16_t last;              /* the last raw reading */
    int primed;
} fd_enc;

typedef struct {
    fd_config cfg;
    fd_port port;
    uint8_t state;              /* FL_ST_* */
    uint8_t latched;            /* FL_F_WATCHDOG / ARM_LIMIT that caused FAULT */
    uint8_t events;             /* reported once in the next sample */
    uint32_t watchdog_us;
    uint32_t last_cmd_us;
    int16_t applied;
    uint16_t tx_seq, rx_expect;
    int rx_primed;
    uint32_t rx_bad_seen;
    fl_parser ps;
    /* counters for ports and tests */
    uint32_t n_cmds, n_watchdog, n_arm_limit, n_refused;
} fd_device;

/* boot: BOOT_SAFE, output zero and enable off at once.                     */
void fd_init(fd_device *d, const fd_config *cfg, const fd_port *port);
/* one received byte at time now_us (a complete frame is acted on here).    */
void fd_rx_byte(fd_device *d, uint8_t b, uint32_t now_us);
/* a frame the port parsed itself (with d->ps), acted on.                  */
void fd_handle(fd_device *d, const fl_msg *m, uint32_t now_us);
/* the periodic check (call at least every watchdog/4): watchdog, arm limit. */
void fd_poll(fd_device *d, uint32_t now_us);
/* a 16-bit hardware counter extended to 32 bits (call faster than half a
 * wrap: 32768 counts).                                                     */
int32_t fd_enc_extend(fd_enc *e, uint16_t raw);
const char *fd_state_name(uint8_t state);

#endif
