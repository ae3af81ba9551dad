/* backend_link.c -- the serial-link backend: a microcontroller board (or
 * the emulated device) over a tty, the protocol of link_proto.h.
 *
 * Pacing: host-paced.  Each tick's write sends a command; the device applies
 * it, samples its encoders and answers with a sample frame.  A receive
 * thread blocks in poll() on the fd, timestamps every byte batch, parses
 * and queues the samples (SPSC); the tick's read takes the sample that
 * answers the previous tick's command, never waiting for it (except with
 * lockstep, in free-run on the emulator's ticks time base).  So the
 * positions a tick uses were sampled at the previous tick's write
 * (samples_at_write), and the round trip of that command is measured. */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "backend.h"
#include "backend_link.h"
#include "link_proto.h"

_Static_assert(FR_LINK_PROTOCOL == FL_VERSION, "furuta.h and link_proto.h agree");
_Static_assert(FR_LINK_HIST == 2000, "the histogram size of fr_link_stats");

#define RXQ 64 /* samples queued between the receive thread and the tick */

typedef struct {
    fl_sample s;
    uint16_t seq;
    int64_t rx_ns;
} rx_item;

typedef struct {
    fr_backend base; /* first: a fr_backend* is a fr_link* */
    fr_link_params p;
    fr_link_ident id;
    int fd;
    fl_parser ps; /* the receive thread's */
    /* receive thread -> tick */
    rx_item rxq[RXQ];
    _Atomic uint32_t q_head, q_tail;
    _Atomic uint64_t crc_errors, junk, overflow;
    _Atomic int gone;
    pthread_t rx;
    int rx_started;
    _Atomic int rx_stop;
    /* the tick's */
    uint32_t tick;          /* host_tick of the last command sent */
    int64_t tx_ns;          /* when it was sent */
    int64_t tx_ring[64];    /* send times of the last 64 ticks (late answers' round trips) */
    int64_t miss_ring[64];  /* when each of those was declared missed (0: not) */
    int64_t cost_read_ns;   /* this tick's read, added to its write's */
    int outstanding;        /* 1 while its answer is due */
    int sent_enable;        /* the last command had ENABLE */
    _Atomic uint32_t tx_seq;
    uint16_t rx_expect;
    int rx_primed;
    uint32_t last_t_us;
    int have_t;
    uint32_t stale_run;
    int32_t count[2];
    double q[2];
    _Atomic int off;        /* safe_off was called: ENABLE stays off */
    fr_link_stats st;       /* tick-owned */
    fr_link_stats pub;      /* published copy (seqlock) */
    _Atomic uint32_t pub_seq;
} fr_link;

static const fr_backend_ops link_ops;

static fr_link *as_link(const fr_backend *b)
{
    return (b && b->ops == &link_ops) ? (fr_link *)b : NULL;
}

static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

const char *fr_link_fault_name(uint32_t f)
{
    static const char *names[] = {"none",        "crc",          "sequence_gap",
                                  "stale_clock", "missed_frames", "device_gone",
                                  "device_fault", "device_reset", "device_refused"};
    return f < sizeof names / sizeof *names ? names[f] : "unknown";
}

/* ---- the wire ------------------------------------------------------------ */

static int send_all(int fd, const uint8_t *p, size_t n)
{
    while (n) {
        ssize_t w = write(fd, p, n);
        if (w < 0) {
            if (errno == EINTR)
                continue;
            return -1; /* EAGAIN too: the line is not draining (counted missed) */
        }
        p += w;
        n -= (size_t)w;
    }
    return 0;
}

static int send_cmd(fr_link *L, uint32_t tick, int16_t out, uint8_t flags)
{
    uint8_t pl[8], f[FL_MAX_FRAME];
    fl_cmd c = {tick, out, flags, 0};
    uint16_t seq = (uint16_t)atomic_fetch_add(&L->tx_seq, 1);
    size_t n = fl_frame(f, FL_T_CMD, seq, pl, fl_put_cmd(pl, &c));
    return send_all(L->fd, f, n);
}

/* the scalars go out under a seqlock after every read and write; the
 * histogram is kept in the published copy itself (one writer, relaxed
 * atomic words), so a tick never copies its 16 KB */
#define FR_LINK_SCALARS offsetof(fr_link_stats, rtt_hist)
_Static_assert(FR_LINK_SCALARS % 8 == 0, "stats are copied in words");

static void publish(fr_link *L)
{
    atomic_fetch_add_explicit(&L->pub_seq, 1, memory_order_acq_rel);
    atomic_thread_fence(memory_order_release);
    uint64_t *d = (uint64_t *)(void *)&L->pub;
    const uint64_t *s = (const uint64_t *)(const void *)&L->st;
    for (size_t i = 0; i < FR_LINK_SCALARS / 8; i++)
        __atomic_store_n(&d[i], s[i], __ATOMIC_RELAXED);
    atomic_fetch_add_explicit(&L->pub_seq, 1, memory_order_release);
}

static void hist_add(uint64_t *hist, int64_t bucket)
{
    size_t i = bucket < 0 ? 0 : bucket >= FR_LINK_HIST ? FR_LINK_HIST - 1 : (size_t)bucket;
    uint64_t v = __atomic_load_n(&hist[i], __ATOMIC_RELAXED);
    __atomic_store_n(&hist[i], v + 1, __ATOMIC_RELAXED);
}

/* the device's time (host CLOCK_MONOTONIC, ns) of a sample dated t_us on
 * its clock, unwrapped near `near_ns` (its command's send time); the middle
 * of its microsecond (the device's clock truncates) */
static int64_t device_ns(const fr_link *L, uint32_t t_us, int64_t near_ns)
{
    int64_t o = L->p.clock_origin_ns;
    int64_t ref_us = (near_ns - o) / 1000;
    int32_t d = (int32_t)(t_us - (uint32_t)ref_us);
    return o + (ref_us + d) * 1000 + 500;
}

int fr_link_get_stats(const fr_backend *b, fr_link_stats *out)
{
    fr_link *L = as_link(b);
    if (!L)
        return FR_EINVAL;
    for (;;) {
        uint32_t s0 = atomic_load_explicit(&L->pub_seq, memory_order_acquire);
        if (s0 & 1u)
            continue;
        uint64_t *d = (uint64_t *)(void *)out;
        const uint64_t *s = (const uint64_t *)(const void *)&L->pub;
        for (size_t i = 0; i < FR_LINK_SCALARS / 8; i++)
            d[i] = __atomic_load_n(&s[i], __ATOMIC_RELAXED);
        atomic_thread_fence(memory_order_acquire);
        if (atomic_load_explicit(&L->pub_seq, memory_order_relaxed) == s0)
            break;
    }
    for (size_t i = 0; i < FR_LINK_HIST; i++) {
        out->rtt_hist[i] = __atomic_load_n(&L->pub.rtt_hist[i], __ATOMIC_RELAXED);
        out->up_hist[i] = __atomic_load_n(&L->pub.up_hist[i], __ATOMIC_RELAXED);
        out->down_hist[i] = __atomic_load_n(&L->pub.down_hist[i], __ATOMIC_RELAXED);
        out->cost_hist[i] = __atomic_load_n(&L->pub.cost_hist[i], __ATOMIC_RELAXED);
    }
    out->crc_errors = atomic_load(&L->crc_errors);
    out->junk_bytes = atomic_load(&L->junk);
    return FR_OK;
}

int fr_link_get_ident(const fr_backend *b, fr_link_ident *out)
{
    fr_link *L = as_link(b);
    if (!L)
        return FR_EINVAL;
    *out = L->id;
    return FR_OK;
}

int fr_link_counts(const fr_backend *b, int32_t counts[2])
{
    fr_link *L = as_link(b);
    if (!L)
        return FR_EINVAL;
    counts[0] = L->count[0];
    counts[1] = L->count[1];
    return FR_OK;
}

/* ---- the receive thread --------------------------------------------------- */

static void rx_frame(fr_link *L, const fl_msg *m, int64_t t)
{
    fl_sample s;
    if (m->type != FL_T_SAMPLE || fl_get_sample(m->payload, m->len, &s) != 0)
        return; /* an IDENT late, or a type this host does not know: ignored */
    uint32_t h = atomic_load_explicit(&L->q_head, memory_order_relaxed);
    uint32_t tl = atomic_load_explicit(&L->q_tail, memory_order_acquire);
    if (h - tl >= RXQ) {
        atomic_fetch_add(&L->overflow, 1);
        return;
    }
    L->rxq[h % RXQ] = (rx_item){s, m->seq, t};
    atomic_store_explicit(&L->q_head, h + 1, memory_order_release);
}

static void *rx_main(void *arg)
{
    fr_link *L = arg;
    uint8_t buf[512];
    while (!atomic_load(&L->rx_stop)) {
        struct pollfd pf = {L->fd, POLLIN, 0};
        int r = poll(&pf, 1, 20);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0) {
            atomic_store(&L->gone, 1);
            break;
        }
        if (r == 0)
            continue;
        int64_t t = now_ns();
        if (pf.revents & POLLIN) {
            ssize_t n = read(L->fd, buf, sizeof buf);
            if (n > 0) {
                for (ssize_t i = 0; i < n; i++) {
                    fl_msg m;
                    if (fl_parser_feed(&L->ps, buf[i], &m))
                        rx_frame(L, &m, t);
                }
                atomic_store(&L->crc_errors, (uint64_t)L->ps.crc_errors + L->ps.bad_version);
                atomic_store(&L->junk, (uint64_t)L->ps.junk_bytes);
                continue;
            }
            if (n < 0 && (errno == EAGAIN || errno == EINTR))
                continue;
            atomic_store(&L->gone, 1); /* EOF or EIO: the other end closed */
            break;
        }
        if (pf.revents & (POLLHUP | POLLERR | POLLNVAL)) {
            atomic_store(&L->gone, 1);
            break;
        }
    }
    return NULL;
}

/* ---- the backend operations ------------------------------------------------ */

static void latch(fr_link *L, uint32_t f)
{
    if (!L->st.fault)
        L->st.fault = f;
}

/* the sample that answers the last command; returns the device's own fault
 * it reports (FR_LINK_F_*, 0 if none) */
static uint32_t take_sample(fr_link *L, const rx_item *it)
{
    uint32_t dev_fault = 0;
    const fl_sample *s = &it->s;
    int64_t rtt = it->rx_ns - L->tx_ns;
    L->st.received++;
    L->st.rtt_n++;
    L->st.rtt_last_ns = rtt;
    if (rtt < L->st.rtt_min_ns)
        L->st.rtt_min_ns = rtt;
    if (rtt > L->st.rtt_max_ns)
        L->st.rtt_max_ns = rtt;
    L->st.rtt_sum_ns += (double)rtt;
    hist_add(L->pub.rtt_hist, rtt / 1000);
    L->base.io_ns = rtt;
    if (L->p.clock_origin_ns) { /* the two crossings */
        int64_t dev = device_ns(L, s->t_us, L->tx_ns);
        int64_t up = dev - L->tx_ns, down = it->rx_ns - dev;
        L->st.split_n++;
        L->st.up_sum_ns += (double)up;
        L->st.down_sum_ns += (double)down;
        if (up > L->st.up_max_ns)
            L->st.up_max_ns = up;
        if (down > L->st.down_max_ns)
            L->st.down_max_ns = down;
        hist_add(L->pub.up_hist, up / 1000);
        hist_add(L->pub.down_hist, down / 1000);
    }
    L->st.consecutive_missed = 0;
    /* the device's clock: the time between its samples */
    uint32_t dt = s->t_us - L->last_t_us;
    if (L->have_t && dt == 0) {
        L->st.stale_clock++;
        ++L->stale_run;
        L->base.sample_dt_s = 0.0;
    } else {
        L->stale_run = 0;
        /* more than a second between samples: a clock that jumped, not time
         * that passed (the host would have missed 1000 frames first) */
        L->base.sample_dt_s = L->have_t && dt <= 1000000u ? (double)dt * 1e-6 : 0.0;
    }
    L->last_t_us = s->t_us;
    L->have_t = 1;
    L->st.device_state = s->state;
    L->st.device_faults = s->faults;
    /* what the device did with the command: an enable it did not take */
    if (s->faults & FL_F_RESET)
        dev_fault = FR_LINK_F_DEVICE_RESET;
    else if (s->state == FL_ST_FAULT)
        dev_fault = FR_LINK_F_DEVICE_FAULT;
    else if (s->state == FL_ST_BOOT_SAFE)
        dev_fault = FR_LINK_F_DEVICE_RESET;
    else if (L->sent_enable && s->state != FL_ST_ARMED)
        dev_fault = FR_LINK_F_REFUSED;
    L->count[0] = s->count[0];
    L->count[1] = s->count[1];
    for (int j = 0; j < 2; j++) {
        double cpr = (double)L->id.counts_per_rev[j];
        L->q[j] = L->p.zero_rad[j] + (double)L->p.enc_sign[j] * (double)s->count[j] *
                                         (6.283185307179586 / cpr);
    }
    return dev_fault;
}

static void wait_lockstep(fr_link *L)
{
    int64_t until = now_ns() + (int64_t)(L->p.lockstep_timeout_s * 1e9);
    while (atomic_load_explicit(&L->q_head, memory_order_acquire) ==
               atomic_load_explicit(&L->q_tail, memory_order_relaxed) &&
           !atomic_load(&L->gone) && now_ns() < until) {
        struct timespec d = {0, 20000};
        nanosleep(&d, NULL);
    }
}

static int link_read(fr_backend *b, double q_m[2], double q_true[2])
{
    fr_link *L = (fr_link *)b;
    if (L->p.lockstep && L->outstanding)
        wait_lockstep(L);
    int64_t t0 = now_ns();
    q_true[0] = q_true[1] = NAN;
    b->io_ns = 0;
    b->sample_dt_s = 0.0;
    b->sample_held = 0;
    int fresh = 0;
    uint32_t dev_fault = 0;
    uint32_t tl = atomic_load_explicit(&L->q_tail, memory_order_relaxed);
    uint32_t h = atomic_load_explicit(&L->q_head, memory_order_acquire);
    for (; tl != h; tl++) {
        rx_item it = L->rxq[tl % RXQ];
        int16_t ahead = (int16_t)(uint16_t)(it.seq - L->rx_expect);
        if (L->rx_primed && ahead > 0)
            L->st.seq_gaps += (uint64_t)ahead; /* frames lost on the way */
        if (!L->rx_primed || ahead >= 0) {
            L->rx_expect = (uint16_t)(it.seq + 1);
            L->rx_primed = 1;
        } /* behind: one overtaken (reordered), counted late below */
        if (L->outstanding && it.s.host_tick == L->tick && !fresh) {
            dev_fault = take_sample(L, &it);
            fresh = 1;
        } else {
            L->st.late++; /* an answer after its tick, or one reordered */
            uint32_t age = L->tick - it.s.host_tick;
            if (age < 64 && it.s.host_tick) { /* its round trip still counts */
                int64_t rtt = it.rx_ns - L->tx_ring[it.s.host_tick % 64];
                L->st.rtt_n++;
                if (rtt > L->st.rtt_max_ns)
                    L->st.rtt_max_ns = rtt;
                L->st.rtt_sum_ns += (double)rtt;
                hist_add(L->pub.rtt_hist, rtt / 1000);
                int64_t *miss = &L->miss_ring[it.s.host_tick % 64];
                if (*miss && L->p.clock_origin_ns) { /* where it lost the time */
                    int64_t dev = device_ns(L, it.s.t_us, L->tx_ring[it.s.host_tick % 64]);
                    if (dev > *miss)
                        L->st.missed_up++;
                    else
                        L->st.missed_down++;
                }
                *miss = 0;
            }
        }
    }
    atomic_store_explicit(&L->q_tail, tl, memory_order_release);
    int missed_out = 0;
    if (L->outstanding && !fresh) {
        L->st.missed++;
        L->miss_ring[L->tick % 64] = t0;
        b->io_ns = -1;
        b->sample_held = 1;
        missed_out = ++L->st.consecutive_missed > L->p.max_missed;
    }
    L->outstanding = 0;
    /* the first cause named: what the device says of itself, then the line
     * (gone, bad frames, lost frames, a clock standing still), then the
     * misses those cause */
    if (dev_fault)
        latch(L, dev_fault);
    if (atomic_load(&L->gone))
        latch(L, FR_LINK_F_GONE);
    if (atomic_load(&L->crc_errors) > L->p.max_crc_errors)
        latch(L, FR_LINK_F_CRC);
    if (L->st.seq_gaps > L->p.max_seq_gaps)
        latch(L, FR_LINK_F_SEQ_GAP);
    if (L->stale_run > L->p.max_stale)
        latch(L, FR_LINK_F_STALE_CLOCK);
    if (missed_out)
        latch(L, FR_LINK_F_MISSED);
    q_m[0] = L->q[0];
    q_m[1] = L->p.wrap_q2 ? fr_wrap_pi(L->q[1]) : L->q[1];
    int64_t c = now_ns() - t0;
    L->st.cost_sum_ns += (double)c;
    if (c > L->st.cost_max_ns)
        L->st.cost_max_ns = c;
    L->st.cost_n++;
    L->st.cost_read_sum_ns += (double)c;
    if (c > L->st.cost_read_max_ns)
        L->st.cost_read_max_ns = c;
    L->cost_read_ns = c;
    publish(L);
    return L->st.fault ? FR_EIO : FR_OK;
}

static int16_t to_lsb(const fr_link *L, double tau)
{
    double v = (double)L->p.torque_sign * tau / L->id.output_lsb;
    if (!(v == v))
        v = 0.0; /* NaN: nothing */
    if (v > 32767.0)
        v = 32767.0;
    if (v < -32767.0)
        v = -32767.0;
    return (int16_t)lround(v);
}

static int link_write(fr_backend *b, double tau)
{
    fr_link *L = (fr_link *)b;
    int64_t t0 = now_ns();
    int on = !L->st.fault && !atomic_load(&L->off) && tau != 0.0;
    int16_t out = on ? to_lsb(L, tau) : 0;
    L->tick++;
    L->sent_enable = on;
    L->tx_ns = now_ns();
    L->tx_ring[L->tick % 64] = L->tx_ns;
    L->miss_ring[L->tick % 64] = 0;
    int rc = send_cmd(L, L->tick, out, on ? FL_CMD_ENABLE : 0);
    L->outstanding = rc == 0;
    if (rc == 0) {
        L->st.sent++;
        b->last_tau = on ? (double)out * L->id.output_lsb * L->p.torque_sign : 0.0;
    } else if (errno != EAGAIN) {
        latch(L, FR_LINK_F_GONE);
    }
    int64_t c = now_ns() - t0;
    L->st.cost_sum_ns += (double)c;
    if (c > L->st.cost_max_ns)
        L->st.cost_max_ns = c;
    L->st.cost_write_sum_ns += (double)c;
    if (c > L->st.cost_write_max_ns)
        L->st.cost_write_max_ns = c;
    int64_t tick_cost = L->cost_read_ns + c; /* this tick's read + write */
    L->cost_read_ns = 0;
    if (tick_cost > L->st.cost_tick_max_ns)
        L->st.cost_tick_max_ns = tick_cost;
    hist_add(L->pub.cost_hist, tick_cost / 100);
    publish(L);
    return rc == 0 ? FR_OK : FR_EIO;
}

static int link_safe_off(fr_backend *b)
{
    fr_link *L = (fr_link *)b;
    atomic_store(&L->off, 1); /* writes after this keep ENABLE off */
    b->last_tau = 0.0;
    /* a zero command with ENABLE off: the device drops its enable now; its
     * watchdog does the same if this never arrives */
    return send_cmd(L, L->tick, 0, 0) == 0 ? FR_OK : FR_EIO;
}

static void link_close(fr_backend *b)
{
    fr_link *L = (fr_link *)b;
    if (L->rx_started) {
        atomic_store(&L->rx_stop, 1);
        pthread_join(L->rx, NULL);
    }
    if (L->fd >= 0)
        close(L->fd);
    free(L);
}

static const fr_backend_ops link_ops = {
    /* the round trip it measures goes into fr_stats' I/O histogram */
    "link", FR_BK_TIMED_IO | FR_BK_OWN_RTT, link_read, link_write, link_safe_off, link_close,
    NULL,
};

/* ---- open: the line, the handshake, the first sample ---------------------- */

static speed_t baud_code(uint32_t baud)
{
    switch (baud) {
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 921600: return B921600;
    case 1000000: return B1000000;
    case 2000000: return B2000000;
    default: return 0;
    }
}

/* wait up to timeout for a frame of type `type`; 1 got it, 0 timed out */
static int wait_frame(fr_link *L, uint8_t type, double timeout_s, fl_msg *m, uint8_t *copy,
                      size_t *bytes)
{
    int64_t until = now_ns() + (int64_t)(timeout_s * 1e9);
    uint8_t buf[256];
    for (;;) {
        int64_t left = until - now_ns();
        if (left <= 0)
            return 0;
        struct pollfd pf = {L->fd, POLLIN, 0};
        int r = poll(&pf, 1, (int)(left / 1000000 + 1));
        if (r <= 0)
            continue;
        ssize_t n = read(L->fd, buf, sizeof buf);
        if (n <= 0) {
            if (n < 0 && (errno == EAGAIN || errno == EINTR))
                continue;
            return -1;
        }
        *bytes += (size_t)n;
        for (ssize_t i = 0; i < n; i++)
            if (fl_parser_feed(&L->ps, buf[i], m) && m->type == type) {
                memcpy(copy, m->payload, m->len);
                m->payload = copy;
                return 1;
            }
    }
}

#define FAIL(...)                                                   \
    do {                                                            \
        snprintf(err, errlen, __VA_ARGS__);                         \
        link_close(&L->base);                                       \
        return rc_fail;                                             \
    } while (0)

int fr_link_open(const fr_link_params *p, fr_backend **out, char *err, size_t errlen)
{
    if (!(p->period_s > 0.0) || !(p->handshake_timeout_s > 0.0) || p->device[0] == '\0' ||
        (p->baud && !baud_code(p->baud)))
        return FR_EINVAL;
    fr_link *L = calloc(1, sizeof *L);
    if (!L)
        return FR_ENOMEM;
    L->base.ops = &link_ops;
    /* sampled when the last command arrived; on the ticks time base the device
     * steps its plant a period first, so the sample is of this tick (as sim) */
    L->base.samples_at_write = p->lockstep == 0;
    L->base.virtual_time = p->lockstep != 0; /* the ticks time base: free-run works */
    L->p = *p;
    if (L->p.torque_sign != -1)
        L->p.torque_sign = 1;
    if (!(L->p.lockstep_timeout_s > 0.0))
        L->p.lockstep_timeout_s = 1.0;
    L->st.rtt_min_ns = INT64_MAX;
    L->st.rtt_max_ns = INT64_MIN;
    fl_parser_init(&L->ps);
    int rc_fail = FR_EIO;
    L->fd = open(p->device, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
    if (L->fd < 0)
        FAIL("cannot open %s: %s (is the board plugged in? the emulated device started?)",
             p->device, strerror(errno));
    struct termios t;
    if (tcgetattr(L->fd, &t) != 0)
        FAIL("%s is not a serial line: %s", p->device, strerror(errno));
    cfmakeraw(&t);
    t.c_cflag |= CLOCAL | CREAD;
    t.c_cc[VMIN] = 0;
    t.c_cc[VTIME] = 0;
    if (p->baud) {
        cfsetispeed(&t, baud_code(p->baud));
        cfsetospeed(&t, baud_code(p->baud));
    }
    if (tcsetattr(L->fd, TCSANOW, &t) != 0)
        FAIL("cannot set %s raw at %u baud: %s", p->device, p->baud, strerror(errno));
    tcflush(L->fd, TCIOFLUSH);

    /* the handshake: HELLO -> IDENT */
    uint8_t pl[FL_MAX_PAYLOAD], f[FL_MAX_FRAME], copy[FL_MAX_PAYLOAD];
    fl_hello hello = {FL_VERSION, 0, (uint16_t)lround(p->period_s * 1e6), p->watchdog_us};
    size_t n = fl_frame(f, FL_T_HELLO, (uint16_t)atomic_fetch_add(&L->tx_seq, 1), pl,
                        fl_put_hello(pl, &hello));
    if (send_all(L->fd, f, n) != 0)
        FAIL("cannot write to %s: %s", p->device, strerror(errno));
    fl_msg m;
    size_t bytes = 0;
    int got = wait_frame(L, FL_T_IDENT, p->handshake_timeout_s, &m, copy, &bytes);
    if (got < 0)
        FAIL("%s closed during the handshake (the device went away)", p->device);
    if (got == 0 && L->ps.bad_version)
        FAIL("the device on %s speaks link protocol version %u; this host speaks version %u: "
             "flash the firmware of this release (make -C firmware board)",
             p->device, L->ps.other_version, FL_VERSION);
    if (got == 0)
        FAIL("the device on %s did not answer the handshake within %.0f ms (%zu bytes came, "
             "%u not in a frame, %u bad frames): is it a furuta-rt device at this baud rate?",
             p->device, p->handshake_timeout_s * 1e3, bytes, L->ps.junk_bytes,
             L->ps.crc_errors);
    fl_ident id;
    if (fl_get_ident(m.payload, m.len, &id) != 0)
        FAIL("the device on %s sent an identity of %u bytes (protocol %u wants 52): refused",
             p->device, m.len, FL_VERSION);
    if (id.version != FL_VERSION)
        FAIL("the device on %s speaks link protocol version %u; this host speaks version %u",
             p->device, id.version, FL_VERSION);
    if (id.counts_per_rev[0] == 0 || id.counts_per_rev[1] == 0 || !(id.output_lsb > 0.0f) ||
        !isfinite(id.output_lsb) || !(id.output_max > 0.0f) || !isfinite(id.output_max) ||
        id.output_kind != 0)
        FAIL("the device on %s reported counts_per_rev %u/%u, output_lsb %g, output_max %g, "
             "output kind %u: refused (this host drives torque, kind 0)",
             p->device, id.counts_per_rev[0], id.counts_per_rev[1], (double)id.output_lsb,
             (double)id.output_max, id.output_kind);
    for (int j = 0; j < 2; j++)
        if (p->expect_counts_per_rev[j] && p->expect_counts_per_rev[j] != id.counts_per_rev[j])
            FAIL("the device on %s counts %u per revolution on joint %d, the config says %u "
                 "(backend.link.counts_per_rev): refused",
                 p->device, id.counts_per_rev[j], j, p->expect_counts_per_rev[j]);
    L->id = (fr_link_ident){id.version, id.fw_major, id.fw_minor, id.fw_patch, {0}, id.serial,
                            {id.counts_per_rev[0], id.counts_per_rev[1]}, id.output_lsb,
                            id.output_max, id.arm_limit_rad, id.watchdog_us, id.output_kind};
    memcpy(L->id.board, id.board, sizeof L->id.board);
    L->id.board[15] = '\0';

    /* the first sample: positions before the first tick (ENABLE off) */
    L->tick = 0;
    if (send_cmd(L, 0, 0, 0) != 0)
        FAIL("cannot write to %s: %s", p->device, strerror(errno));
    got = wait_frame(L, FL_T_SAMPLE, p->handshake_timeout_s, &m, copy, &bytes);
    fl_sample s;
    if (got <= 0 || fl_get_sample(m.payload, m.len, &s) != 0)
        FAIL("the device on %s answered the handshake but not the first command within %.0f ms",
             p->device, p->handshake_timeout_s * 1e3);
    if (s.state != FL_ST_IDLE)
        FAIL("the device on %s is in state %u after the handshake (IDLE = %u expected): refused",
             p->device, s.state, FL_ST_IDLE);
    rx_item it = {s, m.seq, now_ns()};
    L->tx_ns = it.rx_ns;
    (void)take_sample(L, &it);
    L->st.received = 0;
    L->st.rtt_n = 0;
    L->st.rtt_min_ns = INT64_MAX;
    L->st.rtt_max_ns = INT64_MIN;
    L->st.rtt_sum_ns = 0.0;
    L->st.split_n = 0;
    L->st.up_sum_ns = L->st.down_sum_ns = 0.0;
    L->st.up_max_ns = L->st.down_max_ns = INT64_MIN;
    memset(L->pub.rtt_hist, 0, sizeof L->pub.rtt_hist);
    memset(L->pub.up_hist, 0, sizeof L->pub.up_hist);
    memset(L->pub.down_hist, 0, sizeof L->pub.down_hist);
    L->base.io_ns = 0;
    L->rx_expect = (uint16_t)(m.seq + 1);
    L->rx_primed = 1;
    fl_parser_init(&L->ps);

    if (pthread_create(&L->rx, NULL, rx_main, L) != 0)
        FAIL("cannot start the link's receive thread");
    L->rx_started = 1;
    if (p->rx_priority > 0) {
        struct sched_param sp = {.sched_priority = p->rx_priority};
        pthread_setschedparam(L->rx, SCHED_FIFO, &sp); /* best effort */
    }
    if (p->rx_cpu_mask) {
        cpu_set_t set;
        CPU_ZERO(&set);
        for (int c = 0; c < 64; c++)
            if (p->rx_cpu_mask >> c & 1u)
                CPU_SET(c, &set);
        pthread_setaffinity_np(L->rx, sizeof set, &set); /* best effort, as the priority */
    }
    publish(L);
    *out = &L->base;
    return FR_OK;
}
