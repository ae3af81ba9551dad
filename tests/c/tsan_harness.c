/* tsan_harness.c -- the lock-free code under ThreadSanitizer: the SPSC log
 * ring (ring.c) and the seqlock over the published stats and last record
 * (fr_loop_emit / fr_loop_get_stats / fr_loop_last_record in loop.c).
 *
 * Built with -fsanitize=thread -O1 -g together with the real C sources of
 * csrc (no copies) by tests/c/test_tsan.py, and run with
 * TSAN_OPTIONS="halt_on_error=1 exitcode=66".  Every scenario also checks
 * what it reads, so a torn or reordered copy fails the run (exit 1) even
 * where TSan has nothing to say:
 *   ring_spsc     one thread pushes N records into a 64-slot ring (retrying
 *                 when full), another drains them alternately with
 *                 fr_ring_read and in place (fr_ring_slots + fr_ring_consume,
 *                 as the Python drain does): every record arrives, in order,
 *                 intact; drop_count equals the producer's refused pushes.
 *   ring_observe  the producer pushes without retrying, a drain consumes,
 *                 and an observer (a live dump) copies the newest slots with
 *                 fr_ring_observe: every record it keeps is intact and in
 *                 order; every record is drained or counted dropped.
 *   seqlock       one thread publishes through the real fr_loop_emit, with
 *                 the tick's counters and records chosen so that every
 *                 consistent snapshot satisfies exact invariants (all the
 *                 counters equal stats.ticks, the sums are k(k+1)/2, the
 *                 histograms hold k entries, every field of the last record
 *                 follows from its tick); another reads with
 *                 fr_loop_get_stats / fr_loop_last_record and checks them.
 *   link          the serial link's receive thread -> tick queue and its
 *                 published statistics, on a pseudo-terminal (tsan_link.c).
 *   rt_loop       the real thing: the loop on its real-time thread (rt.c)
 *                 over the sim backend with a ring attached, while this
 *                 thread arms, heartbeats, stages parameter sets, reads the
 *                 stats, the last record and the counts, and drains the ring
 *                 (ticks ascending; written + dropped = ticks).
 *
 * What was verified by hand (each breakage on a scratch copy of csrc/,
 * the harness built against it; none is left in):
 *   - loop.c as it was, payload copied with memcpy under the sequence:
 *     TSan reports a data race between fr_loop_emit's stores to L->stats
 *     and read_published's memcpy (seqlock, and rt_loop from rt_main), and
 *     ring.c's observer copy against fr_ring_push's slot store
 *     (ring_observe).  Hence the fix: the payload and the ring slots are
 *     stored and loaded as relaxed atomic words between the fences
 *     (loop_internal.h, ring.c; Boehm, "Can seqlocks get along with
 *     programming language memory models?", MSPC 2012).  With it all four
 *     scenarios run clean;
 *   - fr_ring_push's release store of write_count made relaxed: race
 *     between its slot store and fr_ring_read's slot load (ring_spsc);
 *   - fr_ring_push's acquire load of read_count made relaxed: race between
 *     fr_ring_read's slot load and the producer's next store there
 *     (ring_spsc);
 *   - fr_ring_push's slot store back to a plain struct copy: race against
 *     fr_ring_observe's atomic loads (ring_observe);
 *   - one payload field of fr_loop_emit stored plainly (st->ticks++), or
 *     read_published copying with memcpy again: race (seqlock);
 *   - fr_loop_stage's release store of pending made relaxed: race between
 *     the staged parameters' write and take_staged's read (rt_loop);
 *   - read_published not rechecking the sequence: no TSan report (every
 *     access is atomic) but the invariants fail: torn stats and last
 *     records (seqlock, exit 1).
 * What TSan cannot check: it does not model atomic_thread_fence (GCC says
 * so with -Wtsan), so the fences of the seqlock and of fr_ring_observe, and
 * the sequence's own orders, are checked only by the invariants, which on
 * x86 see little of a missing fence (the compiler's reordering at most). */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <inttypes.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "furuta.h"
#include "aio.h"
#include "loop_internal.h"
#include "ring.h"

static _Atomic int failures;

#define CHECK(cond, ...)                                                        \
    do {                                                                        \
        if (!(cond)) {                                                          \
            if (atomic_fetch_add(&failures, 1) < 20) {                          \
                fprintf(stderr, "%s:%d: check failed: %s: ", __FILE__, __LINE__, \
                        #cond);                                                 \
                fprintf(stderr, __VA_ARGS__);                                   \
                fputc('\n', stderr);                                            \
            }                                                                   \
        }                                                                       \
    } while (0)

static void die(const char *what)
{
    fprintf(stderr, "tsan_harness: %s\n", what);
    exit(2);
}

static pthread_t spawn(void *(*fn)(void *), void *arg)
{
    pthread_t t;
    if (pthread_create(&t, NULL, fn, arg) != 0)
        die("pthread_create");
    return t;
}

/* ---- records whose every field follows from the tick ---------------------- */
static fr_record make_rec(uint64_t i)
{
    fr_record r;
    memset(&r, 0, sizeof r);
    double d = (double)i;
    r.tick = i;
    r.t = d * 0.5;
    r.q1 = d + 1.0;
    r.q2 = -d;
    r.q1_m = d + 2.0;
    r.q2_m = d + 3.0;
    r.dq1_est = d + 4.0;
    r.dq2_est = d + 5.0;
    r.qd1 = d + 6.0;
    r.dqd1 = d + 7.0;
    r.ddqd1 = d + 8.0;
    r.tau = d + 9.0;
    r.tau_cmd = d + 10.0;
    r.y = d + 11.0;
    r.wake_latency_ns = (int64_t)i;
    r.compute_ns = 2 * (int64_t)i;
    r.state = (uint32_t)(i & 3u);
    r.trip_cause = (uint32_t)(i * 7u);
    r.flags = (uint32_t)(i ^ 0x5a5au);
    r.overruns = (uint32_t)(i >> 1);
    return r;
}

static int rec_ok(const fr_record *r, uint64_t i)
{
    fr_record want = make_rec(i);
    return memcmp(r, &want, sizeof want) == 0;
}

/* ---- ring_spsc -------------------------------------------------------------- */
#define SPSC_N 200000u
#define SPSC_CAP 64u

static fr_ring *spsc_ring;
static uint64_t spsc_refused;

static void *spsc_producer(void *arg)
{
    (void)arg;
    for (uint64_t i = 0; i < SPSC_N; i++) {
        fr_record rec = make_rec(i);
        while (fr_ring_push(spsc_ring, &rec) != 0) {
            spsc_refused++;
            sched_yield();
        }
    }
    return NULL;
}

static void *spsc_consumer(void *arg)
{
    (void)arg;
    fr_record buf[16];
    fr_record *slots = fr_ring_slots(spsc_ring);
    uint32_t mask = fr_ring_capacity(spsc_ring) - 1;
    uint64_t next = 0;
    int in_place = 0;
    while (next < SPSC_N) {
        size_t n;
        if (in_place) { /* the Python drain: read the slots, then commit */
            uint64_t rd = fr_ring_read_count(spsc_ring);
            uint64_t w = fr_ring_write_count(spsc_ring);
            n = (size_t)(w - rd);
            CHECK(rd == next, "read_count %" PRIu64 " != %" PRIu64, rd, next);
            for (size_t k = 0; k < n; k++, next++)
                CHECK(rec_ok(&slots[(rd + k) & mask], next), "slot of record %" PRIu64, next);
            CHECK(fr_ring_consume(spsc_ring, w) == FR_OK, "consume");
        } else {
            n = fr_ring_read(spsc_ring, buf, 16);
            for (size_t k = 0; k < n; k++, next++)
                CHECK(rec_ok(&buf[k], next), "record %" PRIu64 " (got tick %" PRIu64 ")",
                      next, buf[k].tick);
        }
        in_place = !in_place;
        if (n == 0)
            sched_yield();
        if (atomic_load(&failures))
            break;
    }
    return NULL;
}

static void ring_spsc(void)
{
    if (fr_ring_create(NULL, SPSC_CAP, &spsc_ring) != FR_OK)
        die("fr_ring_create");
    pthread_t p = spawn(spsc_producer, NULL), c = spawn(spsc_consumer, NULL);
    pthread_join(p, NULL);
    pthread_join(c, NULL);
    CHECK(fr_ring_write_count(spsc_ring) == SPSC_N, "write_count");
    CHECK(fr_ring_read_count(spsc_ring) == SPSC_N, "read_count");
    CHECK(fr_ring_drop_count(spsc_ring) == spsc_refused, "drop_count %" PRIu64
          " != refused %" PRIu64, fr_ring_drop_count(spsc_ring), spsc_refused);
    fprintf(stderr, "ring_spsc: %u records, %" PRIu64 " refused pushes\n", SPSC_N,
            spsc_refused);
    fr_ring_close(spsc_ring);
}

/* ---- ring_observe ------------------------------------------------------------ */
#define OBS_N 200000u
#define OBS_CAP 64u

static fr_ring *obs_ring;
static _Atomic int obs_done;
static uint64_t obs_pushed, obs_drained, obs_kept, obs_lost;

static void *obs_producer(void *arg)
{
    (void)arg;
    for (uint64_t i = 0; i < OBS_N; i++) {
        fr_record rec = make_rec(i);
        if (fr_ring_push(obs_ring, &rec) == 0)
            obs_pushed++;
        if ((i & 255u) == 0)
            sched_yield();
    }
    atomic_store(&obs_done, 1);
    return NULL;
}

static void *obs_drain(void *arg)
{
    (void)arg;
    fr_record buf[8];
    uint64_t last = 0;
    int have = 0;
    for (;;) {
        int done = atomic_load(&obs_done);
        size_t n = fr_ring_read(obs_ring, buf, 8);
        for (size_t k = 0; k < n; k++) {
            CHECK(rec_ok(&buf[k], buf[k].tick), "drained record torn (tick %" PRIu64 ")",
                  buf[k].tick);
            CHECK(!have || buf[k].tick > last, "drained out of order");
            last = buf[k].tick;
            have = 1;
        }
        obs_drained += n;
        if (done && n == 0)
            break;
        if (n == 0)
            sched_yield();
    }
    return NULL;
}

static void *obs_observer(void *arg)
{
    (void)arg;
    fr_record buf[32];
    while (!atomic_load(&obs_done)) {
        uint64_t w = fr_ring_write_count(obs_ring);
        uint64_t first = w > 32 ? w - 32 : 0;
        size_t lost = 0;
        size_t kept = fr_ring_observe(obs_ring, first, (size_t)(w - first), buf, &lost);
        /* the records are not ticks here (drops skip some): each is intact,
         * and they ascend */
        for (size_t k = 0; k < kept; k++) {
            CHECK(rec_ok(&buf[k], buf[k].tick), "observed record torn (tick %" PRIu64 ")",
                  buf[k].tick);
            CHECK(k == 0 || buf[k].tick > buf[k - 1].tick, "observed out of order");
        }
        obs_kept += kept;
        obs_lost += lost;
    }
    return NULL;
}

static void ring_observe(void)
{
    if (fr_ring_create(NULL, OBS_CAP, &obs_ring) != FR_OK)
        die("fr_ring_create");
    pthread_t p = spawn(obs_producer, NULL), d = spawn(obs_drain, NULL),
              o = spawn(obs_observer, NULL);
    pthread_join(p, NULL);
    pthread_join(d, NULL);
    pthread_join(o, NULL);
    CHECK(obs_pushed + fr_ring_drop_count(obs_ring) == OBS_N, "pushed + dropped");
    CHECK(obs_drained == obs_pushed, "drained %" PRIu64 " != pushed %" PRIu64, obs_drained,
          obs_pushed);
    fprintf(stderr, "ring_observe: %" PRIu64 " pushed, %" PRIu64 " dropped, observer kept %"
            PRIu64 " and lost %" PRIu64 "\n", obs_pushed, fr_ring_drop_count(obs_ring),
            obs_kept, obs_lost);
    fr_ring_close(obs_ring);
}

/* ---- seqlock ------------------------------------------------------------------ */
#define SEQ_N 300000u

static fr_loop *seq_loop;
static _Atomic int seq_done;

static void *seq_writer(void *arg)
{
    (void)arg;
    fr_loop *L = seq_loop;
    for (uint64_t i = 1; i <= SEQ_N; i++) {
        /* the tick's own counters (owned by this thread), all i after this
         * emit, as stats.ticks will be */
        L->n_overruns = L->n_late = L->n_clamped = L->n_params = i;
        L->n_consecutive = (uint32_t)i;
        L->state = (uint32_t)(i & 3u);
        fr_record rec = make_rec(i); /* latency i, compute 2 i */
        fr_loop_emit(L, &rec);
    }
    atomic_store(&seq_done, 1);
    return NULL;
}

static void check_stats(const fr_stats *st)
{
    uint64_t k = st->ticks;
    CHECK(st->overruns == k && st->late_ticks == k && st->clamped == k &&
          st->params_applied == k && st->consecutive_missed == (uint32_t)k,
          "counters torn at ticks %" PRIu64, k);
    if (k == 0)
        return;
    CHECK(st->lat_min_ns == 1 && st->lat_max_ns == (int64_t)k, "latency extremes at %" PRIu64,
          k);
    CHECK(st->comp_min_ns == 2 && st->comp_max_ns == 2 * (int64_t)k,
          "compute extremes at %" PRIu64, k);
    CHECK(st->lat_sum_ns == (double)k * (double)(k + 1) / 2.0, "latency sum at %" PRIu64, k);
    CHECK(st->comp_sum_ns == (double)k * (double)(k + 1), "compute sum at %" PRIu64, k);
    uint64_t hl = 0, hc = 0;
    for (int b = 0; b < FR_HIST_BUCKETS; b++) {
        hl += st->lat_hist[b];
        hc += st->comp_hist[b];
    }
    CHECK(hl == k && hc == k, "histograms hold %" PRIu64 ", %" PRIu64 " at %" PRIu64, hl, hc, k);
}

static void *seq_reader(void *arg)
{
    (void)arg;
    static fr_stats st; /* 16 kB: not on this thread's stack */
    fr_record last;
    uint64_t prev_ticks = 0, prev_tick = 0, reads = 0;
    while (!atomic_load(&seq_done) || reads < 1000) {
        uint64_t pub = fr_loop_ticks(seq_loop); /* stored after the even sequence */
        fr_loop_get_stats(seq_loop, &st);
        check_stats(&st);
        CHECK(st.ticks >= pub, "stats.ticks %" PRIu64 " < ticks_pub %" PRIu64, st.ticks, pub);
        CHECK(st.ticks >= prev_ticks, "stats.ticks went back");
        prev_ticks = st.ticks;
        fr_loop_last_record(seq_loop, &last);
        if (last.tick != 0) {
            CHECK(rec_ok(&last, last.tick), "last record torn (tick %" PRIu64 ")", last.tick);
            CHECK(last.tick >= prev_tick, "last record went back");
            prev_tick = last.tick;
        }
        reads++;
        if (atomic_load(&failures))
            break;
    }
    fprintf(stderr, "seqlock: %u publications, %" PRIu64 " consistent reads\n", SEQ_N, reads);
    return NULL;
}

static void seqlock(void)
{
    /* the loop object the tick publishes from, as fr_loop_new leaves it */
    seq_loop = calloc(1, sizeof *seq_loop);
    if (!seq_loop)
        die("calloc");
    seq_loop->stats.lat_min_ns = seq_loop->stats.comp_min_ns = INT64_MAX;
    seq_loop->stats.lat_max_ns = seq_loop->stats.comp_max_ns = INT64_MIN;
    pthread_t w = spawn(seq_writer, NULL), r = spawn(seq_reader, NULL);
    pthread_join(w, NULL);
    pthread_join(r, NULL);
    fr_stats *st = malloc(sizeof *st);
    if (!st)
        die("malloc");
    fr_loop_get_stats(seq_loop, st);
    CHECK(st->ticks == SEQ_N, "final ticks");
    check_stats(st);
    free(st);
    free(seq_loop);
}

/* ---- rt_loop ------------------------------------------------------------------- */
static void setup_params(fr_loop_params *lp, fr_plant_params *pp, fr_safety_params *sp,
                         double period)
{
    static const double th[9] = {0.0619, 0.0149, 0.0185, 0.0131, 0.5076,
                                 0.0083, 0.0007, 0.0188, 0.0087};
    *lp = (fr_loop_params){0};
    *pp = (fr_plant_params){0};
    *sp = (fr_safety_params){0};
    for (int i = 0; i < 9; i++)
        lp->model.theta[i] = pp->model.theta[i] = th[i];
    lp->model.beta = pp->model.beta = 100.0;
    lp->period_s = period;
    lp->ctrl.kind = FR_CTRL_FL;
    lp->ctrl.fl = (fr_fl_gains){2.0, 6.0, 8.0};
    lp->vel.method = FR_VEL_DIFFERENCE;
    lp->ref = (fr_ref_params){FR_REF_SINE, 1.0, 1.0, 0.0};
    pp->substeps = 10;
    pp->counts_per_rev = 4000;
    pp->tau_max_nm = 10.0;
    sp->q2_limit_rad = 0.5;
    sp->tau_max_nm = 10.0;
    lp->arming = (fr_arming_params){.catch_q2_rad = 0.05, .catch_speed_rad_s = 0.5,
                                    .hold_ticks = 20, .timeout_ticks = 400};
}

static void rt_loop(void)
{
    const double period = 500e-6;
    fr_loop_params lp;
    fr_plant_params pp;
    fr_safety_params sp;
    setup_params(&lp, &pp, &sp, period);
    fr_backend *b;
    fr_loop *L;
    fr_ring *r;
    if (fr_sim_open(&pp, period, &b) != FR_OK || fr_loop_new(&lp, &sp, b, &L) != FR_OK ||
        fr_ring_create(NULL, 1u << 8, &r) != FR_OK)
        die("rt_loop setup");
    fr_loop_attach_ring(L, r);
    fr_loop_arm(L);
    /* 128 KiB: rt.c prefaults a larger stack down to 64 KiB above its end,
     * which TSan's static TLS (767 KiB in GCC 12's libtsan, carved from the
     * same stack) overruns: a segfault in prefault_stack */
    fr_rt_params rp = {.priority = 50, .cpu = -1, .stack_kib = 128,
                       .require_realtime = 0, .hold_dma_latency = 0};
    fr_rt_info info;
    if (fr_rt_start(L, &rp, &info) != FR_OK)
        die("fr_rt_start");
    static fr_stats st;
    fr_record last, buf[64];
    uint64_t drained = 0, next = 0, staged = 0, reads = 0, catch_seen = 0;
    int have = 0;
    struct timespec t0, now;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (;;) {
        clock_gettime(CLOCK_MONOTONIC, &now);
        double el = (double)(now.tv_sec - t0.tv_sec) + 1e-9 * (double)(now.tv_nsec - t0.tv_nsec);
        if (el > 1.5)
            break;
        fr_loop_heartbeat(L);
        if ((reads & 15u) == 0) {
            lp.ref.amplitude_rad = (reads & 16u) ? 0.5 : 1.0;
            if (fr_loop_stage(L, &lp, &sp) == FR_OK)
                staged++;
        }
        if ((reads & 255u) == 128u)
            fr_loop_arm(L); /* re-arm after a trip (the sim may fall) */
        if ((reads & 255u) == 0u) /* or through the tick's catch */
            fr_loop_disarm(L);
        if ((reads & 255u) == 32u)
            fr_loop_arm_on_catch(L);
        uint64_t creq, cout, clast;
        fr_loop_catch_counts(L, &creq, &cout, &clast);
        catch_seen += (uint64_t)fr_loop_catch_waiting(L) + cout + (clast > creq);
        uint64_t ticks = fr_loop_ticks(L);
        fr_loop_get_stats(L, &st);
        CHECK(st.ticks >= ticks, "stats.ticks %" PRIu64 " < ticks %" PRIu64, st.ticks, ticks);
        uint64_t hl = 0;
        for (int k = 0; k < FR_HIST_BUCKETS; k++)
            hl += st.lat_hist[k];
        CHECK(hl == st.ticks, "latency histogram %" PRIu64 " != ticks %" PRIu64, hl, st.ticks);
        fr_loop_last_record(L, &last);
        CHECK(st.ticks == 0 || last.state <= FR_STATE_TRIPPED, "last record state");
        uint64_t e, tr, pa;
        fr_loop_counts(L, &e, &tr, &pa);
        (void)e;
        (void)tr;
        (void)pa;
        size_t n = fr_ring_read(r, buf, 64);
        for (size_t k = 0; k < n; k++) {
            CHECK(!have || buf[k].tick > next, "ring ticks out of order");
            next = buf[k].tick;
            have = 1;
        }
        drained += n;
        reads++;
        struct timespec ts = {0, 200 * 1000};
        nanosleep(&ts, NULL);
    }
    fr_rt_stop(L);
    drained += fr_ring_read(r, buf, 64);
    while (fr_ring_read_count(r) != fr_ring_write_count(r))
        drained += fr_ring_read(r, buf, 64);
    fr_loop_get_stats(L, &st);
    CHECK(fr_ring_write_count(r) + fr_ring_drop_count(r) == st.ticks,
          "ring written %" PRIu64 " + dropped %" PRIu64 " != ticks %" PRIu64,
          fr_ring_write_count(r), fr_ring_drop_count(r), st.ticks);
    CHECK(st.catch_requests > 0, "no catch request was taken");
    fprintf(stderr, "rt_loop: %" PRIu64 " ticks, %" PRIu64 " drained, %" PRIu64
            " dropped, %" PRIu64 " sets staged, %" PRIu64 " reads, %" PRIu64
            " catch requests (%" PRIu64 " seen waiting or timed out)\n", st.ticks, drained,
            fr_ring_drop_count(r), staged, reads, st.catch_requests, catch_seen);
    fr_loop_free(L);
    fr_ring_close(r);
    fr_backend_close(b);
}

/* ---- the asynchronous backend's mailbox (aio.c) ------------------------------
 * An I/O thread publishes samples (q0 = k, q1 = -k, t = k) and takes the
 * torques the "tick" posts; the tick reads the latest sample and posts. A
 * sample is never torn, counts and times never go back, every torque taken
 * is one that was posted. */
#define AIO_N 200000u
static fr_aio aio_box;
static _Atomic int aio_done;

static void *aio_io_thread(void *arg)
{
    (void)arg;
    uint32_t seen = 0;
    double tau, last_tau = -1.0;
    for (uint32_t k = 1; k <= AIO_N; k++) {
        double q[2] = {(double)k, -(double)k};
        fr_aio_publish(&aio_box, q, (int64_t)k);
        if (fr_aio_take_tau(&aio_box, &seen, &tau)) {
            CHECK(tau >= last_tau && tau == (double)(int64_t)tau, "torque %g after %g", tau,
                  last_tau);
            last_tau = tau;
        }
    }
    atomic_store(&aio_done, 1);
    return NULL;
}

static void aio(void)
{
    fr_aio_init(&aio_box);
    pthread_t t = spawn(aio_io_thread, NULL);
    fr_aio_sample s;
    uint64_t last = 0, got = 0, again = 0;
    double posted = 0.0;
    while (!atomic_load(&aio_done)) {
        int rc = fr_aio_latest(&aio_box, &s);
        if (rc == FR_OK) {
            CHECK(s.q[1] == -s.q[0] && s.t_ns == (int64_t)s.q[0] && s.count == (uint64_t)s.q[0],
                  "torn sample %g %g %" PRId64 " %" PRIu64, s.q[0], s.q[1], s.t_ns, s.count);
            CHECK(s.count >= last, "count went back");
            last = s.count;
            got++;
        } else {
            CHECK(rc == FR_EAGAIN, "rc %d", rc);
            again++;
        }
        fr_aio_post_tau(&aio_box, posted);
        posted += 1.0;
    }
    pthread_join(t, NULL);
    CHECK(fr_aio_latest(&aio_box, &s) == FR_OK && s.count == AIO_N, "last sample");
    fprintf(stderr, "aio: %u published, %" PRIu64 " read, %" PRIu64 " retried out\n", AIO_N,
            got, again);
}

/* the serial link's receive queue and statistics: tests/c/tsan_link.c */
int tsan_link(void);
static void link_queue(void) { atomic_fetch_add(&failures, tsan_link()); }

int main(int argc, char **argv)
{
    /* argv[1]: one scenario by name (default: all) */
    const char *only = argc > 1 ? argv[1] : NULL;
    static const struct {
        const char *name;
        void (*fn)(void);
    } scen[] = {{"ring_spsc", ring_spsc}, {"ring_observe", ring_observe},
                {"seqlock", seqlock}, {"rt_loop", rt_loop}, {"aio", aio},
                {"link", link_queue}};
    int ran = 0;
    for (size_t i = 0; i < sizeof scen / sizeof scen[0]; i++) {
        if (only && strcmp(only, scen[i].name) != 0)
            continue;
        scen[i].fn();
        ran++;
    }
    if (!ran)
        die("no such scenario");
    int f = atomic_load(&failures);
    if (f) {
        fprintf(stderr, "tsan_harness: %d check(s) failed\n", f);
        return 1;
    }
    fprintf(stderr, "tsan_harness: ok\n");
    return 0;
}
