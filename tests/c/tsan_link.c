/* tsan_link.c -- the "link" scenario of tsan_harness.c: the serial-link
 * backend's lock-free parts (csrc/backend_link.c) under ThreadSanitizer.
 *
 * A device thread plays the board on a pseudo-terminal's master (HELLO ->
 * IDENT, every CMD -> a SAMPLE whose counts follow from its host tick); the
 * real fr_link_open on the slave starts the real receive thread, which
 * parses and queues the samples (the SPSC queue q_head/q_tail and its
 * slots); this thread runs the tick's read and write through the backend's
 * ops (lockstep: each read waits for its answer); an observer thread reads
 * the published statistics (the seqlock over the scalars, the histograms'
 * relaxed words) all the while.  Checked besides TSan's silence: every
 * read gets the answer to its own command, intact (its counts are its
 * tick's), none missed, late or lost; the observer's snapshots are
 * consistent (received <= sent, counts that only grow).
 *
 * Run with TSAN_OPTIONS io_sync=0 (tests/c/test_tsan.py): by default TSan
 * takes a write to an fd and a read from it as an order between the two
 * threads, so the tick's write() to the line would order its queue reads
 * before the receive thread's next slot stores and hide a missing release.
 * Verified by hand on a scratch copy (none left in): rx_frame's release
 * store of q_head made relaxed -> TSan reports the race between its slot
 * store and link_read's slot load; link_read's release store of q_tail
 * made relaxed -> the race between link_read's slot load and rx_frame's
 * store into that slot, with io_sync=0 (not without it). */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <unistd.h>

#include "backend.h"
#include "backend_link.h"
#include "link_proto.h"

int tsan_link(void);

#define LINK_N 3000u

static _Atomic int link_fail, link_stop, link_obs_done;
static int master_fd;

#define LCHECK(cond, what)                                                   \
    do {                                                                     \
        if (!(cond) && atomic_fetch_add(&link_fail, 1) < 20)                 \
            fprintf(stderr, "%s:%d: check failed: %s: %s\n", __FILE__,       \
                    __LINE__, #cond, what);                                  \
    } while (0)

static void dev_send(uint8_t type, uint16_t seq, const uint8_t *pl, uint8_t n)
{
    uint8_t f[FL_MAX_FRAME];
    size_t len = fl_frame(f, type, seq, pl, n);
    for (size_t o = 0; o < len;) {
        ssize_t w = write(master_fd, f + o, len - o);
        if (w > 0)
            o += (size_t)w;
        else if (w < 0 && errno != EAGAIN && errno != EINTR)
            return;
    }
}

static void *link_device(void *arg)
{
    (void)arg;
    fl_parser ps;
    fl_parser_init(&ps);
    uint16_t seq = 0;
    uint32_t clock_us = 0;
    uint8_t buf[256], pl[FL_MAX_PAYLOAD];
    while (!atomic_load(&link_stop)) {
        struct pollfd pf = {master_fd, POLLIN, 0};
        if (poll(&pf, 1, 50) <= 0 || !(pf.revents & POLLIN))
            continue;
        ssize_t n = read(master_fd, buf, sizeof buf);
        for (ssize_t i = 0; i < n; i++) {
            fl_msg m;
            if (!fl_parser_feed(&ps, buf[i], &m))
                continue;
            if (m.type == FL_T_HELLO) {
                fl_ident id;
                memset(&id, 0, sizeof id);
                id.version = FL_VERSION;
                snprintf(id.board, sizeof id.board, "tsan");
                id.counts_per_rev[0] = id.counts_per_rev[1] = 4096;
                id.output_lsb = 1e-4f;
                id.output_max = 2.0f;
                id.watchdog_us = 1000000;
                dev_send(FL_T_IDENT, seq++, pl, fl_put_ident(pl, &id));
            } else if (m.type == FL_T_CMD) {
                fl_cmd c;
                if (fl_get_cmd(m.payload, m.len, &c) != 0)
                    continue;
                clock_us += 1000;
                int32_t k = (int32_t)c.host_tick;
                fl_sample s = {clock_us, {k, -k}, c.host_tick, c.output, FL_ST_IDLE, 0};
                dev_send(FL_T_SAMPLE, seq++, pl, fl_put_sample(pl, &s));
            }
        }
    }
    return NULL;
}

static void *link_observer(void *arg)
{
    fr_backend *b = arg;
    static fr_link_stats s; /* 64 KB: not on this thread's stack */
    uint64_t sent = 0, received = 0;
    while (!atomic_load(&link_obs_done)) {
        LCHECK(fr_link_get_stats(b, &s) == FR_OK, "stats");
        LCHECK(s.received <= s.sent && s.sent >= sent && s.received >= received,
               "a torn or reordered snapshot");
        sent = s.sent;
        received = s.received;
    }
    return NULL;
}

int tsan_link(void)
{
    master_fd = posix_openpt(O_RDWR | O_NOCTTY);
    if (master_fd < 0 || grantpt(master_fd) || unlockpt(master_fd)) {
        fprintf(stderr, "link: no pseudo-terminal\n");
        return 1;
    }
    struct termios t;
    tcgetattr(master_fd, &t);
    cfmakeraw(&t);
    tcsetattr(master_fd, TCSANOW, &t);
    pthread_t dev;
    pthread_create(&dev, NULL, link_device, NULL);

    fr_link_params p;
    memset(&p, 0, sizeof p);
    snprintf(p.device, sizeof p.device, "%s", ptsname(master_fd));
    p.period_s = 1e-3;
    p.handshake_timeout_s = 5.0;
    p.enc_sign[0] = p.enc_sign[1] = 1;
    p.torque_sign = 1;
    p.max_missed = p.max_crc_errors = p.max_seq_gaps = p.max_stale = 1000;
    p.lockstep = 1;
    p.lockstep_timeout_s = 5.0;
    fr_backend *b = NULL;
    char err[256] = "";
    int rc = fr_link_open(&p, &b, err, sizeof err);
    LCHECK(rc == FR_OK, err);
    if (rc != FR_OK) {
        atomic_store(&link_stop, 1);
        pthread_join(dev, NULL);
        return 1;
    }
    pthread_t obs;
    pthread_create(&obs, NULL, link_observer, b);
    double q[2], qt[2];
    for (uint32_t k = 1; k <= LINK_N; k++) {
        LCHECK(b->ops->write(b, 0.0) == FR_OK, "write");
        LCHECK(b->ops->read(b, q, qt) == FR_OK, "read");
        LCHECK(b->io_ns > 0, "the answer to this tick's command, in time");
        double want = 6.283185307179586 * (double)k / 4096.0;
        LCHECK(fabs(q[0] - want) < 1e-9 && fabs(q[1] + want) < 1e-9, "its own counts");
    }
    atomic_store(&link_obs_done, 1);
    pthread_join(obs, NULL);
    static fr_link_stats s;
    fr_link_get_stats(b, &s);
    LCHECK(s.sent == LINK_N && s.received == LINK_N && s.missed == 0 && s.late == 0 &&
               s.seq_gaps == 0 && s.fault == FR_LINK_F_NONE,
           "every command answered once, in order");
    uint64_t in_hist = 0;
    for (int i = 0; i < FR_LINK_HIST; i++)
        in_hist += s.rtt_hist[i];
    LCHECK(in_hist == s.rtt_n && s.rtt_n == LINK_N, "the histogram holds every round trip");
    b->ops->close(b);
    atomic_store(&link_stop, 1);
    pthread_join(dev, NULL);
    close(master_fd);
    fprintf(stderr, "link: %u ticks through the queue\n", LINK_N);
    return atomic_load(&link_fail);
}
