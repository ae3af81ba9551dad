/*
 * backend_link.h -- the public contract of the serial-link backend
 * (backend_link.c): its parameters, the device's identity, its statistics.
 *
 * Kept apart from furuta.h (the core's contract) as one backend's own; the
 * section between FR_CDEF_BEGIN and FR_CDEF_END is part of the cffi cdef
 * (furuta_rt/_build.py reads it after furuta.h's), under the same rules:
 * plain C declarations, integer #defines only.
 */
#ifndef FURUTA_BACKEND_LINK_H
#define FURUTA_BACKEND_LINK_H

#include "furuta.h"

/* FR_CDEF_BEGIN */
/* ---- the serial-link backend (backend_link.c) -------------------------------
 * A microcontroller board (or the emulated device, firmware/ports/host) over
 * a serial line: the protocol of docs/link-protocol.md, raw termios, a
 * non-blocking fd.  A receive thread timestamps and parses the device's
 * frames; the tick takes the sample that answers its last command without
 * waiting (a sample not there by the next tick is missed), so the round
 * trip of every command is measured.  Faults are counted and trip by name
 * (fr_link_fault_name): a latched link fault makes read() fail (FR_EIO, the
 * loop trips "backend") until the backend is reopened.                    */
#define FR_LINK_PROTOCOL 1       /* the protocol version this host speaks */
#define FR_LINK_F_NONE 0
#define FR_LINK_F_CRC 1          /* "crc": bad frames beyond max_crc_errors */
#define FR_LINK_F_SEQ_GAP 2      /* "sequence_gap": device frames lost beyond max_seq_gaps */
#define FR_LINK_F_STALE_CLOCK 3  /* "stale_clock": the device clock stood still */
#define FR_LINK_F_MISSED 4       /* "missed_frames": more than max_missed in a row */
#define FR_LINK_F_GONE 5         /* "device_gone": the line closed or failed */
#define FR_LINK_F_DEVICE_FAULT 6 /* "device_fault": the device latched its own fault */
#define FR_LINK_F_DEVICE_RESET 7 /* "device_reset": the device rebooted */
#define FR_LINK_F_REFUSED 8      /* "device_refused": the device refused to enable */
#define FR_LINK_HIST 2000        /* round-trip histogram: 1 us buckets */
typedef struct {
    char device[256];            /* the serial device (/dev/ttyACM0, a pty link) */
    uint32_t baud;               /* 0: leave the speed (USB CDC, pty) */
    double period_s;             /* the loop period (the device is told) */
    uint32_t watchdog_us;        /* asked of the device (0: its default) */
    double handshake_timeout_s;  /* the device must answer within this */
    int32_t enc_sign[2];         /* +1 or -1 */
    double zero_rad[2];          /* each joint's angle at open */
    int wrap_q2;                 /* 1: q2 wrapped into (-pi, pi] */
    int32_t torque_sign;         /* -1: the motor turns against the output's sign */
    uint32_t max_missed;         /* more than this many missed samples in a row trip */
    uint32_t max_crc_errors;     /* more than this many bad frames trip */
    uint32_t max_seq_gaps;       /* more than this many device frames lost trip */
    uint32_t max_stale;          /* more than this many samples in a row with the
                                    device clock standing still trip */
    int lockstep;                /* 1: free-run/stepped with a device on the ticks
                                    time base: read waits for the reply */
    double lockstep_timeout_s;   /* ... at most this long (then missed) */
    int rx_priority;             /* SCHED_FIFO priority of the receive thread (0: none) */
    uint32_t expect_counts_per_rev[2]; /* the device must report these (0: any) */
    /* the two crossings of the round trip (the emulated device, whose clock
     * is this host's CLOCK_MONOTONIC less its origin): */
    int64_t clock_origin_ns;     /* CLOCK_MONOTONIC at device clock 0 (0: not
                                    known, a real board: no split) */
    uint64_t rx_cpu_mask;        /* CPUs the receive thread may run on (0: any) */
} fr_link_params;

typedef struct {
    uint8_t version, fw_major, fw_minor, fw_patch;
    char board[16];
    uint32_t serial;
    uint32_t counts_per_rev[2];
    double output_lsb;           /* N*m (or V) per LSB */
    double output_max;           /* the device's clamp */
    double arm_limit_rad;        /* the device's arm limit (0 = off) */
    uint32_t watchdog_us;        /* the watchdog in force */
    int output_kind;             /* 0 torque, 1 voltage */
} fr_link_ident;

typedef struct {
    uint64_t sent, received, missed, late;   /* late: answers after their tick */
    uint64_t crc_errors, junk_bytes, seq_gaps, stale_clock;
    uint64_t rtt_n;
    int64_t rtt_last_ns, rtt_min_ns, rtt_max_ns;
    double rtt_sum_ns;
    double cost_sum_ns;          /* host time in read + write (not lockstep waits) */
    int64_t cost_max_ns;
    uint64_t cost_n;
    uint32_t consecutive_missed, fault;      /* FR_LINK_F_* latched */
    uint32_t device_state, device_faults;    /* of the last sample */
    /* the round trip split at the device's sample time (clock_origin_ns
     * given): up = command sent -> the device took it, down = the device
     * took it -> its answer received here (the device's own work included) */
    uint64_t split_n;
    double up_sum_ns, down_sum_ns;
    int64_t up_max_ns, down_max_ns;
    /* missed answers that came later (within 64 ticks), by where they lost
     * the time: the command reached the device after the deadline (up), or
     * in time and the answer came back after it (down) */
    uint64_t missed_up, missed_down;
    /* the host's cost per tick: read + write of one tick (cost_hist) */
    double cost_read_sum_ns, cost_write_sum_ns;
    int64_t cost_read_max_ns, cost_write_max_ns, cost_tick_max_ns;
    uint64_t rtt_hist[2000];     /* FR_LINK_HIST buckets of 1 us, the last >= */
    uint64_t up_hist[2000];      /* the same for the crossings */
    uint64_t down_hist[2000];
    uint64_t cost_hist[2000];    /* read + write per tick, 100 ns buckets */
} fr_link_stats;

/* open the line, handshake, read the first sample; err says why not. setup */
int fr_link_open(const fr_link_params *p, fr_backend **out, char *err,
                 size_t errlen);
int fr_link_get_ident(const fr_backend *b, fr_link_ident *out);     /* any */
int fr_link_get_stats(const fr_backend *b, fr_link_stats *out);     /* any */
/* counts since boot of the last sample (not while a loop runs). non-RT */
int fr_link_counts(const fr_backend *b, int32_t counts[2]);
/* the name of a link fault, e.g. "crc".                               any */
const char *fr_link_fault_name(uint32_t fault);

/* FR_CDEF_END */

#endif /* FURUTA_BACKEND_LINK_H */
