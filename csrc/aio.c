/* aio.c -- the mailbox between an asynchronous backend's I/O thread and the
 * tick (furuta.h, "asynchronous backends").
 *
 * Samples: the I/O thread is the only writer.  It publishes each sample as a
 * seqlock (odd while it copies), every payload word a relaxed atomic ordered
 * by the fences around the sequence, as the loop's own seqlock
 * (loop_internal.h; Boehm, MSPC 2012).  The tick reads the latest sample in
 * a bounded number of attempts: a writer preempted mid-copy costs the tick at
 * most FR_AIO_TRIES short copies, never a wait; after them the tick keeps
 * its previous sample (FR_EAGAIN) and the backend's staleness rule decides.
 *
 * Torque: the tick is the only writer of the command word (its bits in one
 * 8-byte atomic, then a sequence bump); the I/O thread takes it when the
 * sequence moved.  No lock anywhere, nothing allocated. */
#include <math.h>
#include <string.h>

#include "aio.h"

#define FR_AIO_TRIES 4

_Static_assert(__atomic_always_lock_free(sizeof(uint64_t), 0),
               "the mailbox needs lock-free 8-byte atomics");

static uint64_t bits_of(double x)
{
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static double double_of(uint64_t u)
{
    double x;
    memcpy(&x, &u, sizeof x);
    return x;
}

void fr_aio_init(fr_aio *m)
{
    memset(m, 0, sizeof *m);
    m->q_bits[0] = m->q_bits[1] = bits_of(NAN);
    m->tau_bits = bits_of(0.0);
    __atomic_thread_fence(__ATOMIC_SEQ_CST);
}

void fr_aio_publish(fr_aio *m, const double q[2], int64_t t_ns)
{
    uint32_t s = __atomic_load_n(&m->seq, __ATOMIC_RELAXED);
    __atomic_store_n(&m->seq, s + 1u, __ATOMIC_RELAXED); /* odd */
    __atomic_thread_fence(__ATOMIC_RELEASE);             /* odd before the payload */
    __atomic_store_n(&m->q_bits[0], bits_of(q[0]), __ATOMIC_RELAXED);
    __atomic_store_n(&m->q_bits[1], bits_of(q[1]), __ATOMIC_RELAXED);
    __atomic_store_n(&m->t_ns, t_ns, __ATOMIC_RELAXED);
    uint64_t n = __atomic_load_n(&m->count, __ATOMIC_RELAXED);
    __atomic_store_n(&m->count, n + 1u, __ATOMIC_RELAXED);
    __atomic_store_n(&m->seq, s + 2u, __ATOMIC_RELEASE); /* even */
}

int fr_aio_latest(fr_aio *m, fr_aio_sample *out)
{
    for (int i = 0; i < FR_AIO_TRIES; i++) {
        uint32_t s0 = __atomic_load_n(&m->seq, __ATOMIC_ACQUIRE);
        if (s0 & 1u)
            continue;
        uint64_t q0 = __atomic_load_n(&m->q_bits[0], __ATOMIC_RELAXED);
        uint64_t q1 = __atomic_load_n(&m->q_bits[1], __ATOMIC_RELAXED);
        int64_t t = __atomic_load_n(&m->t_ns, __ATOMIC_RELAXED);
        uint64_t n = __atomic_load_n(&m->count, __ATOMIC_RELAXED);
        __atomic_thread_fence(__ATOMIC_ACQUIRE); /* the payload before the recheck */
        if (__atomic_load_n(&m->seq, __ATOMIC_RELAXED) != s0)
            continue;
        if (n == 0)
            return FR_EAGAIN; /* nothing received yet */
        out->q[0] = double_of(q0);
        out->q[1] = double_of(q1);
        out->t_ns = t;
        out->count = n;
        return FR_OK;
    }
    return FR_EAGAIN;
}

void fr_aio_post_tau(fr_aio *m, double tau_nm)
{
    __atomic_store_n(&m->tau_bits, bits_of(tau_nm), __ATOMIC_RELAXED);
    __atomic_fetch_add(&m->tau_seq, 1u, __ATOMIC_RELEASE);
}

int fr_aio_take_tau(fr_aio *m, uint32_t *seen, double *tau_nm)
{
    uint32_t s = __atomic_load_n(&m->tau_seq, __ATOMIC_ACQUIRE);
    if (s == *seen)
        return 0;
    *tau_nm = double_of(__atomic_load_n(&m->tau_bits, __ATOMIC_RELAXED));
    *seen = s;
    return 1;
}
