/* status.h -- what the host port publishes in its --status file (mmap'ed,
 * a seqlock: even seq = consistent), for tests and tools that check the
 * device's own output independently of the host. */
#ifndef FURUTA_FW_HOST_STATUS_H
#define FURUTA_FW_HOST_STATUS_H

#include <stdint.h>

typedef struct {
    uint32_t seq;
    uint32_t state;        /* FL_ST_* */
    uint32_t latched;      /* FL_F_* causes of FAULT */
    uint32_t enable;       /* the amplifier enable output */
    float output;          /* the output driven (0 when enable is off) */
    uint32_t t_us;         /* device clock at this update */
    uint32_t last_cmd_us;  /* device clock of the last valid command */
    uint32_t n_cmds, n_watchdog, n_arm_limit, n_refused;
    uint32_t watchdog_us;
    uint32_t unplugged;
    uint32_t fault_us;     /* device clock when FAULT was last entered */
    uint32_t hand_seq;     /* the last --hand turn applied */
    uint32_t pad;
    double x[4];           /* the plant's true state */
    /* the link's timing seen from the device (tools/bench_link.py splits
     * the round trip with it): */
    uint64_t t0_ns;        /* CLOCK_MONOTONIC at device clock 0 (t_us = 0) */
    uint64_t proc_n;       /* commands answered */
    uint64_t proc_sum_ns;  /* poll() returned -> the answer written, summed */
    uint64_t proc_max_ns;  /* ... the longest */
} fd_status;               /* 64 + 32 + 32 bytes */

#endif
