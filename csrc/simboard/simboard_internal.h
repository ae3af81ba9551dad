/* simboard_internal.h -- what the simulated board's C files share, and
 * nothing that leaves the library.
 *
 * What the board simulates, and how, is in simboard.h.  The structure
 * follows the real stack, one file per layer:
 *   comedilib.c    comedi_* are comedilib's thin wrappers (lib/comedi.c,
 *                  lib/data.c, lib/get.c, lib/range.c, lib/error.c): opening,
 *                  instructions, queries, the process-global error and the
 *                  validators;
 *   s626_driver.c  sb_run_insn and parse_insn are the comedi core's
 *                  instruction path (drivers/comedi/comedi_fops.c:
 *                  do_insnlist_ioctl, do_insn_ioctl, parse_insn,
 *                  check_insn_config_length), and the per-subdevice
 *                  functions are the s626 driver's
 *                  (drivers/comedi/drivers/s626.c);
 *   board.c        the board itself: a struct in a file mapped MAP_SHARED,
 *                  guarded by a robust process-shared mutex (the device
 *                  mutex under which the kernel runs every ioctl), the plant
 *                  behind it, the subdevice locks' holders, and the
 *                  simboard_* functions that create, watch and break it.
 *
 * The library's ABI is comedi_abi.h's comedilib functions and simboard.h's
 * simboard_* functions (and the fr_* of model.c and plant.c linked in).
 * Everything declared here is SB_HIDDEN: shared between the files above but
 * not exported from the .so, so splitting the source changes no symbol of
 * `nm -D --defined-only`.
 *
 * Include this file first: it sets the feature-test macro before any system
 * header. */
#ifndef FURUTA_SIMBOARD_INTERNAL_H
#define FURUTA_SIMBOARD_INTERNAL_H

#ifndef _GNU_SOURCE
#define _GNU_SOURCE 1 /* robust mutexes, O_CLOEXEC, strtok_r, kill */
#endif
#define COMEDI_ABI_DECLARE_FUNCTIONS 1

#include <errno.h>
#include <pthread.h>
#include <stdint.h>
#include <sys/types.h>
#include <time.h>

#include "comedi_abi.h"
#include "simboard.h"

/* shared between the board's files, not exported from the library */
#define SB_HIDDEN __attribute__((visibility("hidden")))

#define SB_MAGIC 0x42535246u          /* "FRSB" */
#define SB_HANDLE_MAGIC 0xc001dafeu   /* comedilib's COMEDILIB_MAGIC */
#define SB_MAX_SAMPLES 256            /* the core's MAX_SAMPLES */
#define SB_STEP_S 1e-3
#define SB_DEFAULT_CATCHUP_S 10.0
#define SB_SHM_PREFIX "/dev/shm/furuta-simboard-"

/* ---- the state file ---------------------------------------------------------- */
struct sb_shm {
    uint32_t magic;
    uint32_t version;
    uint32_t size;
    uint32_t _pad0;
    pthread_mutex_t mutex;           /* robust, process-shared */
    simboard_params params;          /* as given (max_catchup_s resolved) */
    fr_plant plant;                  /* the true state and its time */
    int64_t last_ns;                 /* CLOCK_MONOTONIC of the last catch-up */
    uint64_t next_token;             /* open-file tokens handed out */
    int32_t ao_dacdata[SIMBOARD_N_AO];   /* signed setpoint, -8191..8191 */
    uint32_t ao_readback[SIMBOARD_N_AO];
    uint32_t ao_written[SIMBOARD_N_AO];
    uint32_t dio_state[SIMBOARD_N_DIO_GROUPS];
    uint32_t dio_io_bits[SIMBOARD_N_DIO_GROUPS];
    uint32_t counter[SIMBOARD_N_COUNTERS];
    int64_t joint_index[2];          /* round(q / D) at the last update */
    uint64_t lock_token[SIMBOARD_N_SUBDEV];
    int32_t lock_pid[SIMBOARD_N_SUBDEV];
    uint64_t lock_start[SIMBOARD_N_SUBDEV];  /* holder's start time (/proc) */
    int32_t fail_insn_index;         /* -1: none */
    int32_t fail_every_list;
    int32_t fail_err;
    uint32_t stuck_mask;
    int32_t glitch_counts[SIMBOARD_N_COUNTERS];
    uint32_t glitch_sticky_mask;
    int32_t vanished;
    uint64_t n_insnlists, n_single, n_insns, n_failed, n_time_skips;
    double skipped_s;
    double enable_edge_t;            /* plant time of the last edge on the
                                        amplifier-enable input (the pump) */
    int32_t enable_seen;             /* 1 once an edge was seen */
    int32_t _pad1;
    /* a hand on the rig (simboard_push, simboard_hold) */
    double push_tau[2];              /* external torque on arm, pendulum (N*m) */
    double push_until_t;             /* plant time the push ends */
    uint32_t hold_mask;              /* bit j: joint j held at hold_q[j], at rest */
    int32_t _pad2;
    double hold_q[2];
};

/* one comedi_open */
struct comedi_t_struct {
    uint32_t magic;
    int fd;
    struct sb_shm *shm;
    uint64_t token;
};

/* ---- small helpers ---------------------------------------------------------------- */
static inline int64_t sb_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static inline int sb_shm_lock(struct sb_shm *s)
{
    int r = pthread_mutex_lock(&s->mutex);
    if (r == EOWNERDEAD) {
        /* a process died inside a call; the board is as it left it */
        pthread_mutex_consistent(&s->mutex);
        r = 0;
    }
    return r;
}

static inline void sb_shm_unlock(struct sb_shm *s)
{
    pthread_mutex_unlock(&s->mutex);
}

/* ---- comedilib.c ------------------------------------------------------------------ */
/* a diagnostic on stderr when COMEDILIB_LOGLEVEL >= 2 (comedilib's default is 1) */
SB_HIDDEN __attribute__((format(printf, 1, 2))) void sb_log(const char *fmt, ...);

/* ---- s626_driver.c: the board's fixed layout (s626_auto_attach) -------------------- */
struct sb_subdev_desc {
    int type;
    unsigned n_chan;
    lsampl_t maxdata;
    unsigned n_range;
    comedi_range *ranges;
};
SB_HIDDEN extern const struct sb_subdev_desc sb_subdev[SIMBOARD_N_SUBDEV];
#define SD_AI 0
#define SD_AO 1
#define SD_DIO0 2
#define SD_COUNTER 5

/* copy in, parse, copy out (do_insnlist_ioctl's body for one insn); the board
 * is locked.  clamp_n: an n above SB_MAX_SAMPLES is clamped (comedi_do_insn)
 * instead of refused (a list).  Returns >= 0 or -errno. */
SB_HIDDEN int sb_run_insn(const comedi_t *h, struct sb_shm *s, const comedi_insn *user,
                          int clamp_n);
/* an injected instruction failure for a list of n instructions: its index or -1 */
SB_HIDDEN int sb_take_fault(struct sb_shm *s, unsigned n, int *err);

/* ---- board.c ------------------------------------------------------------------------ */
/* the state file */
SB_HIDDEN int sb_map_board(const char *path, int *fd_out, struct sb_shm **out, int quiet);
SB_HIDDEN void sb_unmap_board(int fd, struct sb_shm *s);
/* the plant: integrate `seconds` with the DAC torque held; bring it to now */
SB_HIDDEN void sb_integrate(struct sb_shm *s, double seconds);
SB_HIDDEN void sb_catch_up(struct sb_shm *s);
/* a DIO group's outputs were `before`: note an edge on the enable input */
SB_HIDDEN void sb_dio_changed(struct sb_shm *s, int g, uint32_t before);
/* lock holders */
SB_HIDDEN uint64_t sb_proc_start_time(pid_t pid, int *zombie);
SB_HIDDEN int sb_holder_alive(const struct sb_shm *s, int sd);
SB_HIDDEN void sb_clear_lock(struct sb_shm *s, int sd);
SB_HIDDEN int sb_lock_check(const comedi_t *h, struct sb_shm *s, int sd);

#endif
