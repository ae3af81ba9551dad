/* rt.c -- the real-time clock: a SCHED_FIFO pthread that runs fr_loop_tick
 * on absolute deadlines, as rt-tests' cyclictest does: clock_nanosleep on
 * CLOCK_MONOTONIC with TIMER_ABSTIME, latency = wake - deadline, a wake a
 * period or more late counted as skipped periods (overruns) and the
 * deadline moved past them.  Nothing in the thread's loop allocates,
 * locks, prints or calls into Python. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>
#include <unistd.h>

#include "loop_internal.h"

#define NSEC 1000000000LL

static int64_t ts_ns(const struct timespec *ts)
{
    return (int64_t)ts->tv_sec * NSEC + ts->tv_nsec;
}

static struct timespec ns_ts(int64_t ns)
{
    struct timespec ts = {(time_t)(ns / NSEC), (long)(ns % NSEC)};
    return ts;
}

static int64_t mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts_ns(&ts);
}

static void prefault_stack(uint32_t stack_kib)
{
    /* touch most of the stack now so that no page fault happens later;
     * leave 64 KiB for the frames below this one */
    if (stack_kib <= 128)
        return;
    size_t n = ((size_t)stack_kib - 64) * 1024;
    volatile unsigned char *p = __builtin_alloca(n);
    for (size_t i = 0; i < n; i += 4096)
        p[i] = 0;
}

static void *rt_main(void *arg)
{
    fr_loop *L = arg;
    prefault_stack(L->rt_stack_kib);

    int64_t period = L->period_ns;
    int64_t deadline = mono_ns() + period;
    atomic_store(&L->rt_alive, 1);
    fr_record rec;
    int stopping = 0;
    for (;;) {
        struct timespec dl = ns_ts(deadline);
        int rc;
        do {
            rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &dl, NULL);
        } while (rc == EINTR);
        int64_t wake = mono_ns();
        int64_t late = wake - deadline;
        if (late < 0)
            late = 0;
        if (!atomic_load_explicit(&L->rt_run, memory_order_acquire)) {
            fr_loop_disarm(L); /* the last tick writes zero torque */
            stopping = 1;
        }
        fr_loop_tick(L, late, &rec);
        rec.compute_ns = mono_ns() - wake;
        fr_loop_emit(L, &rec);
        if (stopping)
            break;
        /* the next deadline after the periods this tick skipped */
        int64_t skipped = late >= period ? late / period : 0;
        deadline += (1 + skipped) * period;
    }
    atomic_store(&L->rt_alive, 0);
    return NULL;
}

static int dma_fd = -1;

static int hold_dma_latency(void)
{
    if (dma_fd >= 0)
        return 1;
    int fd = open("/dev/cpu_dma_latency", O_WRONLY | O_CLOEXEC);
    if (fd < 0)
        return 0;
    int32_t zero = 0;
    if (write(fd, &zero, sizeof zero) != (ssize_t)sizeof zero) {
        close(fd);
        return 0;
    }
    dma_fd = fd; /* the request holds while the file stays open */
    return 1;
}

static void release_dma_latency(void)
{
    if (dma_fd >= 0) {
        close(dma_fd);
        dma_fd = -1;
    }
}

int fr_rt_start(fr_loop *L, const fr_rt_params *rp, fr_rt_info *info)
{
    memset(info, 0, sizeof *info);
    if (L->rt_started)
        return FR_ESTATE;
    if (rp->priority < 1 || rp->priority > 99 || rp->stack_kib < 64 ||
        rp->stack_kib > 65536)
        return FR_EINVAL;
    L->rt_stack_kib = rp->stack_kib;

    char *msg = info->message;
    size_t msz = sizeof info->message;
    size_t used = 0;

    if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
        info->mlocked = 1;
    } else {
        int e = errno;
        used += (size_t)snprintf(msg + used, msz - used,
                                 "mlockall refused (%s): grant LimitMEMLOCK=infinity "
                                 "(systemd) or CAP_IPC_LOCK. ",
                                 strerror(e));
        if (rp->require_realtime)
            return FR_EPERM;
    }

    pthread_attr_t attr;
    pthread_attr_init(&attr);
    pthread_attr_setstacksize(&attr, (size_t)rp->stack_kib * 1024);
    pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
    pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
    struct sched_param sp = {.sched_priority = rp->priority};
    pthread_attr_setschedparam(&attr, &sp);
    if (rp->cpu >= 0) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(rp->cpu, &set);
        if (pthread_attr_setaffinity_np(&attr, sizeof set, &set) == 0)
            info->pinned = 1;
    }
    if (rp->hold_dma_latency)
        info->dma_latency_held = hold_dma_latency();

    atomic_store(&L->rt_run, 1);
    L->rt_rc = 0;
    /* the thread is made with every signal blocked (it inherits the mask):
     * no handler ever runs on the RT thread, and a signal for the process
     * goes to a thread that handles it (the supervisor's) */
    sigset_t all, old;
    sigfillset(&all);
    pthread_sigmask(SIG_SETMASK, &all, &old);
    int rc = pthread_create(&L->thread, &attr, rt_main, L);
    if (rc == 0) {
        info->fifo = 1;
        info->priority = rp->priority;
    } else if (rc == EPERM) {
        used += (size_t)snprintf(msg + used, msz - used,
                                 "SCHED_FIFO refused: grant LimitRTPRIO=%d (systemd) "
                                 "or CAP_SYS_NICE. ",
                                 rp->priority);
        if (rp->require_realtime) {
            pthread_sigmask(SIG_SETMASK, &old, NULL);
            pthread_attr_destroy(&attr);
            release_dma_latency();
            if (info->mlocked)
                munlockall();
            return FR_EPERM;
        }
        pthread_attr_setinheritsched(&attr, PTHREAD_INHERIT_SCHED);
        rc = pthread_create(&L->thread, &attr, rt_main, L);
    }
    pthread_sigmask(SIG_SETMASK, &old, NULL);
    pthread_attr_destroy(&attr);
    if (rc != 0) {
        release_dma_latency();
        errno = rc;
        return FR_ESYS;
    }
    info->degraded = !info->fifo || !info->mlocked;
    L->rt_started = 1;
    /* wait until the thread is in its loop, so fr_rt_alive is meaningful */
    while (!atomic_load(&L->rt_alive)) {
        struct timespec ts = {0, 100000};
        nanosleep(&ts, NULL);
    }
    return FR_OK;
}

int fr_rt_stop(fr_loop *L)
{
    if (!L->rt_started)
        return FR_ESTATE;
    atomic_store_explicit(&L->rt_run, 0, memory_order_release);
    pthread_join(L->thread, NULL);
    L->rt_started = 0;
    release_dma_latency();
    return FR_OK;
}

void fr_rt_request_stop(fr_loop *L)
{
    atomic_store_explicit(&L->rt_run, 0, memory_order_release);
}

int fr_rt_alive(const fr_loop *L) { return atomic_load(&L->rt_alive); }

int fr_rt_error(const fr_loop *L) { return L->rt_rc; }
