/* pty_echo.c -- the floor of the pseudo-terminal's round trip, for
 * tools/bench_link.py: the kernel path alone, without furuta-rt.
 *
 * Three SCHED_FIFO threads as in a run through the emulated device (the
 * same priorities, and mlockall): a 1 kHz "tick" on absolute
 * clock_nanosleep deadlines writes a 16-byte frame to the pty's slave; a
 * "device" thread blocked in read() on the master answers each with 28
 * bytes at once; a "receive" thread in poll()+read() on the slave stamps
 * the answer.  An answer not in by the next tick is missed (the link's own
 * rule).  Printed as JSON: the round trip and its two crossings (the device
 * stamps when its read returned, on the same clock), p50/p99/max in us, the
 * missed answers, and the tick's write() cost (mean/p99/max in us: the
 * reference of the link's host cost).  Optional CPUs pin the three threads
 * as a run's loop.cpu, backend.link.rx_cpu and backend.link.emulated.cpu
 * do (-1 = any).
 *
 *   cc -O2 -o pty_echo tools/pty_echo.c -lpthread
 *   ./pty_echo SECONDS TICK_PRIO [TICK_CPU RX_CPU DEV_CPU]
 *                                           (receive +1, device -1)    */
#define _GNU_SOURCE
#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#define MAXN 700000
static int64_t *tx, *devrx, *rx, *wr; /* per tick, ns (0 = not yet); wr: write() cost */
static int mfd, sfd;
static _Atomic int stop;

static int64_t now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000 + t.tv_nsec;
}

static void fifo(int prio)
{
    struct sched_param sp = {.sched_priority = prio};
    pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
}

static void pin(int cpu)
{
    if (cpu < 0)
        return;
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    pthread_setaffinity_np(pthread_self(), sizeof set, &set); /* best effort */
}

typedef struct {
    int prio, cpu;
} place;

static void *device(void *a)
{
    fifo(((place *)a)->prio);
    pin(((place *)a)->cpu);
    uint8_t b[16], out[28] = {0};
    size_t have = 0;
    while (!atomic_load(&stop)) {
        struct pollfd p = {mfd, POLLIN, 0};
        if (poll(&p, 1, 50) <= 0)
            continue;
        ssize_t n = read(mfd, b + have, sizeof b - have);
        int64_t t = now();
        if (n <= 0)
            continue;
        have += (size_t)n;
        if (have < sizeof b)
            continue;
        have = 0;
        uint32_t k;
        memcpy(&k, b, 4);
        if (k < MAXN)
            devrx[k] = t;
        memcpy(out, &k, 4);
        if (write(mfd, out, sizeof out) < 0)
            return NULL;
    }
    return NULL;
}

static void *receiver(void *a)
{
    fifo(((place *)a)->prio);
    pin(((place *)a)->cpu);
    uint8_t b[28];
    size_t have = 0;
    while (!atomic_load(&stop)) {
        struct pollfd p = {sfd, POLLIN, 0};
        if (poll(&p, 1, 50) <= 0)
            continue;
        int64_t t = now();
        ssize_t n = read(sfd, b + have, sizeof b - have);
        if (n <= 0)
            continue;
        have += (size_t)n;
        if (have < sizeof b)
            continue;
        have = 0;
        uint32_t k;
        memcpy(&k, b, 4);
        if (k < MAXN)
            atomic_store((_Atomic int64_t *)&rx[k], t);
    }
    return NULL;
}

static int cmp(const void *a, const void *b)
{
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return x < y ? -1 : x > y;
}

static void pcts(int64_t *v, int n)
{
    qsort(v, (size_t)n, sizeof *v, cmp);
    printf("\"p50\": %.1f, \"p99\": %.1f, \"max\": %.1f", n ? v[n / 2] / 1e3 : 0.0,
           n ? v[(int)((n - 1) * 0.99)] / 1e3 : 0.0, n ? v[n - 1] / 1e3 : 0.0);
}

static void stats(const char *name, int64_t *v, int n, int last)
{
    printf("\"%s\": {", name);
    pcts(v, n);
    printf("}%s", last ? "" : ", ");
}

int main(int argc, char **argv)
{
    double secs = argc > 1 ? atof(argv[1]) : 10.0;
    int prio = argc > 2 ? atoi(argv[2]) : 80;
    int tcpu = argc > 5 ? atoi(argv[3]) : -1;
    place prx = {prio + 1, argc > 5 ? atoi(argv[4]) : -1};
    place pdev = {prio - 1, argc > 5 ? atoi(argv[5]) : -1};
    int n = (int)(secs * 1000.0);
    if (n < 1 || n >= MAXN)
        return 2;
    tx = calloc(MAXN, 8);
    devrx = calloc(MAXN, 8);
    rx = calloc(MAXN, 8);
    wr = calloc(MAXN, 8);
    mlockall(MCL_CURRENT | MCL_FUTURE);
    mfd = posix_openpt(O_RDWR | O_NOCTTY);
    if (mfd < 0 || grantpt(mfd) || unlockpt(mfd))
        return 1;
    struct termios t;
    tcgetattr(mfd, &t);
    cfmakeraw(&t);
    tcsetattr(mfd, TCSANOW, &t);
    sfd = open(ptsname(mfd), O_RDWR | O_NOCTTY | O_NONBLOCK);
    tcgetattr(sfd, &t);
    cfmakeraw(&t);
    tcsetattr(sfd, TCSANOW, &t);
    fcntl(mfd, F_SETFL, fcntl(mfd, F_GETFL) | O_NONBLOCK);
    pthread_t d, r;
    pthread_create(&d, NULL, device, &pdev);
    pthread_create(&r, NULL, receiver, &prx);
    fifo(prio);
    pin(tcpu);
    struct timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    int missed = 0;
    uint8_t f[16] = {0};
    for (int k = 1; k <= n; k++) {
        next.tv_nsec += 1000000;
        if (next.tv_nsec >= 1000000000) {
            next.tv_nsec -= 1000000000;
            next.tv_sec++;
        }
        clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
        if (k > 1 && !atomic_load((_Atomic int64_t *)&rx[k - 1]))
            missed++; /* the last tick's answer is not in: missed */
        memcpy(f, &k, 4);
        tx[k] = now();
        if (write(sfd, f, sizeof f) < 0)
            return 1;
        wr[k] = now() - tx[k];
    }
    usleep(100000);
    atomic_store(&stop, 1);
    pthread_join(d, NULL);
    pthread_join(r, NULL);
    int64_t *rt = calloc((size_t)n, 8), *up = calloc((size_t)n, 8), *dn = calloc((size_t)n, 8);
    double wsum = 0;
    for (int k = 1; k <= n; k++)
        wsum += (double)wr[k];
    int m = 0;
    for (int k = 1; k <= n; k++)
        if (rx[k] && devrx[k]) {
            rt[m] = rx[k] - tx[k];
            up[m] = devrx[k] - tx[k];
            dn[m] = rx[k] - devrx[k];
            m++;
        }
    printf("{\"n\": %d, \"answered\": %d, \"missed\": %d, ", n, m, missed);
    stats("round_trip_us", rt, m, 0);
    stats("up_us", up, m, 0);
    stats("down_us", dn, m, 0);
    printf("\"write_us\": {\"mean\": %.2f, ", wsum / n / 1e3);
    pcts(wr + 1, n);
    printf("}}\n");
    return 0;
}
