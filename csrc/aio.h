/*
 * aio.h -- the mailbox of an asynchronous backend (aio.c): the contract of
 * the module, RT or setup per function as marked; between the markers also
 * the cffi cdef, after furuta.h.
 */
#ifndef FR_AIO_H
#define FR_AIO_H

#include "furuta.h"

/* FR_CDEF_BEGIN */

/* asynchronous backends (aio.c)
 * For a board on a slow or jittery bus (USB serial, CAN), whose reply may
 * take longer than the tick may wait: the backend owns an I/O thread (or a
 * non-blocking fd it polls) that talks to the device and meets the tick only
 * in this mailbox.  The I/O thread publishes every sample it receives; the
 * tick's read takes the latest one (with its receive time and count, so the
 * backend can report a stale or missing sample as FR_EIO) and its write posts
 * the torque, which the I/O thread sends.  Neither side ever waits for the
 * other: the samples are a seqlock with one writer (the I/O thread), the
 * command a single atomic word with one writer (the tick).  Every field is
 * accessed with atomic builtins only (aio.c); treat the struct as opaque.
 * docs/design.md, "Adding a backend", has the pattern.                     */
typedef struct {
    uint32_t seq;          /* even: the sample below is whole */
    uint32_t tau_seq;      /* bumped by every fr_aio_post_tau */
    uint64_t q_bits[2];    /* positions (rad), as double bits */
    int64_t t_ns;          /* when the I/O thread received it (CLOCK_MONOTONIC) */
    uint64_t count;        /* samples published so far */
    uint64_t tau_bits;     /* the last torque posted (N*m), as double bits */
} fr_aio;
typedef struct {
    double q[2];
    int64_t t_ns;
    uint64_t count;
} fr_aio_sample;
void fr_aio_init(fr_aio *m);                                          /* setup */
/* the I/O thread (the only publisher): one received sample.            any */
void fr_aio_publish(fr_aio *m, const double q[2], int64_t t_ns);
/* the tick: the latest whole sample; FR_EAGAIN if none was published yet or
 * the publisher was mid-copy on every one of a few bounded attempts (out
 * is then untouched: keep the previous one).                            RT */
int fr_aio_latest(fr_aio *m, fr_aio_sample *out);
/* the tick (the only poster): the torque to send.                      RT */
void fr_aio_post_tau(fr_aio *m, double tau_nm);
/* the I/O thread: 1 and *tau_nm if a torque was posted since *seen (which
 * it updates), else 0.                                                  any */
int fr_aio_take_tau(fr_aio *m, uint32_t *seen, double *tau_nm);

/* FR_CDEF_END */

#endif
