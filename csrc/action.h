/*
 * action.h -- the action slot: a torque written from outside the process
 * into the 1 ms tick (FR_CTRL_EXTERNAL, ctrl_external.c), in POSIX shared
 * memory (setup contract; between the markers also the cffi cdef, after
 * furuta.h).
 *
 * One writer (the agent: furuta_rt/rig), one reader (the tick).  The writer
 * publishes the torque, its own CLOCK_MONOTONIC time and a count under a
 * seqlock (seq odd while it writes); the tick takes the newest whole action
 * and never waits: a write in progress on each of a few bounded attempts is
 * "nothing new" for that tick.  The tick writes back the count it took last
 * (ack_count), so the writer can see its action went in.  Every shared field
 * is accessed with atomic builtins only (action.c).  Only one process may
 * write: fr_action_claim takes the slot for a pid, fr_action_release gives it
 * back.
 *
 * Permissions: fr_action_create makes the segment O_EXCL with mode 0600, so
 * only the daemon's user (and root) can open it; fr_action_open refuses a
 * segment that is not a regular file or that group or others may read or
 * write (docs/safety.md, "The action slot").
 */
#ifndef FR_ACTION_H
#define FR_ACTION_H

#include "furuta.h"

/* FR_CDEF_BEGIN */

#define FR_ACTION_MAGIC 1179796052   /* "FRAT" */
#define FR_ACTION_VERSION 1
struct fr_action_slot {
    uint32_t magic, version;
    uint32_t seq;          /* the writer's seqlock: odd while it writes */
    int32_t writer_pid;    /* the claimed writer (0: none) */
    uint64_t count;        /* actions written so far */
    uint64_t tau_bits;     /* the torque (N*m), as double bits */
    int64_t t_ns;          /* the writer's CLOCK_MONOTONIC at the write */
    uint64_t ack_count;    /* the tick: the count it took last */
    uint32_t mapped;       /* 1: in shared memory (munmap on close) */
    uint32_t _pad;
};

/* shm_name "/furuta-act-..." (NULL: private memory, for tests).     setup */
int fr_action_create(const char *shm_name, fr_action_slot **out);
/* open the daemon's slot to write it: FR_ESTATE if there is none,
 * FR_EINVAL if it is not one or group/others may access it; *owner gets
 * the segment's uid.                                                  setup */
int fr_action_open(const char *shm_name, fr_action_slot **out, uint32_t *owner);
void fr_action_close(fr_action_slot *s);                             /* setup */
int fr_action_unlink(const char *shm_name);                          /* setup */
/* take the slot for writer pid: FR_OK, or FR_ESTATE with *holder the pid
 * that holds it (claim again with expect = that pid once it is gone). any */
int fr_action_claim(fr_action_slot *s, int32_t pid, int32_t expect, int32_t *holder);
void fr_action_release(fr_action_slot *s, int32_t pid);               /* any */
/* the writer: one action (torque N*m, its time ns); returns its count. any */
uint64_t fr_action_write(fr_action_slot *s, double tau_nm, int64_t t_ns);
/* the tick: the newest whole action; FR_EAGAIN when the writer was mid-write
 * on every one of a few attempts (nothing new this tick).                RT */
int fr_action_read(const fr_action_slot *s, double *tau_nm, uint64_t *count, int64_t *t_ns);
void fr_action_ack(fr_action_slot *s, uint64_t count);                 /* RT */
uint64_t fr_action_acked(const fr_action_slot *s);                     /* any */
/* FR_CTRL_EXTERNAL of this loop reads this slot (NULL detaches); may be
 * called while the RT thread runs.  The slot must outlive the loop.  any */
void fr_loop_attach_action(fr_loop *L, fr_action_slot *s);

/* FR_CDEF_END */

#endif
