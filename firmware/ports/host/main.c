/* main.c -- the host port: the device as a Linux process behind a
 * pseudo-terminal, the C plant model (csrc/plant.c) as its motor and
 * pendulum, and fault injection.  The link's host side opens the pty's
 * slave through the symlink --link PATH; this process holds the master.
 *
 *   --time-base wall   the plant moves with the process's clock (the device
 *                      samples when a command arrives, as the board does)
 *   --time-base ticks  every valid command advances the plant by one period
 *                      before the sample (deterministic; free-run works)
 *
 * Faults (--inject, repeatable), N = the command count (1 = first command):
 *   drop@N[xK]        the replies to K commands are lost on the wire
 *   cmdloss@N[xK]     K commands are lost before the device (a seq gap)
 *   corrupt@N[xK]     a byte of K replies is flipped
 *   garbage@N         64 random bytes go out before reply N
 *   delay@N:US        reply N leaves US microseconds late
 *   hold@N:US         command N waits US microseconds in the line before the
 *                     device reads it (the device busy after command N-1)
 *   reorder@N         reply N is sent after reply N+1
 *   stale@N[xK]       the device clock stands still for K replies
 *   freeze@N:MS       the firmware hangs MS ms at command N (no replies, no
 *                     watchdog); beyond --iwdg-ms the hardware watchdog resets it
 *   reset@N           the device reboots (BOOT_SAFE)
 *   unplug@N          the device goes away (the pty closes)
 *   badversion        the device speaks protocol version 99
 *   noident           HELLO is never answered
 *   slowident:MS      HELLO is answered MS ms late
 * The device's state is published in --status FILE (struct fd_status, see
 * status.h) and every transition is logged on stderr.
 *
 * A hand on the joints (--hand FILE): on SIGUSR1 the device reads "SEQ DQ1
 * DQ2" from FILE and, when SEQ is new, turns the plant's joints by DQ1, DQ2
 * rad (as a user turns them for `hw calibrate`); status hand_seq says done.
 * --encoder-counts N: the encoders fitted count N per revolution, whatever
 * --counts-per-rev (what the firmware reports) says (a firmware built for
 * another encoder). */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "device.h"
#include "furuta.h"
#include "status.h"

#define MAX_INJ 32
typedef struct {
    char kind[16];
    uint32_t at, count, arg;
} inj;

typedef struct {
    int fd;
    fd_device dev;
    fr_plant plant;
    double period_s;
    int ticks;                 /* time base ticks */
    double amp_sign, gain;     /* wiring: motor_reversed, gain factor */
    int enc_sign[2];
    float out_now;
    int enable;
    uint64_t t0_ns;
    uint32_t vclock_us;        /* ticks: the device clock */
    inj inj[MAX_INJ];
    int n_inj;
    uint32_t iwdg_ms;
    int noident;
    uint32_t slowident_ms;
    uint8_t held[FL_MAX_FRAME]; /* reorder: the reply held back */
    size_t held_n;
    int hold_next;
    uint32_t stale_t;
    int unplugged;
    volatile fd_status *st;
    char link[512];
    uint8_t prev_state;
    uint32_t cmd_no;           /* commands seen on the wire */
    double zero[2];            /* the angles where the counters read 0 */
    uint32_t fault_us;         /* when FAULT was entered */
    uint8_t fault_state;
    double enc_cpr;            /* the encoders' true counts per revolution (0: reported) */
    const char *hand_path;     /* --hand FILE */
    uint32_t hand_seq;
    uint64_t proc_n, proc_sum_ns, proc_max_ns; /* poll() returned -> answer written */
} host;

static host H;
static volatile sig_atomic_t stop_flag, hand_flag;

static uint64_t mono_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

static uint32_t now_us(void) { return (uint32_t)((mono_ns() - H.t0_ns) / 1000u); }

static inj *active(const char *kind, uint32_t n)
{
    for (int i = 0; i < H.n_inj; i++)
        if (!strcmp(H.inj[i].kind, kind) && n >= H.inj[i].at && n < H.inj[i].at + H.inj[i].count)
            return &H.inj[i];
    return NULL;
}

static void publish(void)
{
    volatile fd_status *s = H.st;
    if (!s)
        return;
    s->seq++;
    __atomic_thread_fence(__ATOMIC_RELEASE);
    s->state = H.dev.state;
    s->latched = H.dev.latched;
    s->enable = (uint32_t)H.enable;
    s->output = H.out_now;
    s->t_us = now_us();
    s->last_cmd_us = H.dev.last_cmd_us;
    s->n_cmds = H.dev.n_cmds;
    s->n_watchdog = H.dev.n_watchdog;
    s->n_arm_limit = H.dev.n_arm_limit;
    s->n_refused = H.dev.n_refused;
    s->watchdog_us = H.dev.watchdog_us;
    for (int i = 0; i < 4; i++)
        s->x[i] = H.plant.x[i];
    s->unplugged = (uint32_t)H.unplugged;
    if (H.dev.state == FL_ST_FAULT && H.fault_state != FL_ST_FAULT)
        H.fault_us = now_us();
    H.fault_state = H.dev.state;
    s->fault_us = H.fault_us;
    s->hand_seq = H.hand_seq;
    s->t0_ns = H.t0_ns;
    s->proc_n = H.proc_n;
    s->proc_sum_ns = H.proc_sum_ns;
    s->proc_max_ns = H.proc_max_ns;
    __atomic_thread_fence(__ATOMIC_RELEASE);
    s->seq++;
}

static void log_transition(void)
{
    if (H.dev.state != H.prev_state) {
        fprintf(stderr, "furuta-dev: t=%u us %s -> %s latched=0x%02x last_cmd=%u us\n",
                now_us(), fd_state_name(H.prev_state), fd_state_name(H.dev.state),
                H.dev.latched, H.dev.last_cmd_us);
        H.prev_state = H.dev.state;
    }
}

/* ---- the port's hardware: plant as motor and encoders ------------------- */

static void read_counts(void *ctx, int32_t c[2])
{
    (void)ctx;
    double cpr[2] = {(double)H.dev.cfg.counts_per_rev[0], (double)H.dev.cfg.counts_per_rev[1]};
    if (H.enc_cpr > 0)
        cpr[0] = cpr[1] = H.enc_cpr;
    /* q2 is 0 upright; the counter counts from where the device booted */
    for (int j = 0; j < 2; j++)
        c[j] = (int32_t)(H.enc_sign[j] *
                         llround((H.plant.x[j] - H.zero[j]) * cpr[j] / 6.283185307179586));
}

static void publish(void);

static void apply(void *ctx, float out, int enable)
{
    (void)ctx;
    H.out_now = enable ? out : 0.0f;
    H.enable = enable;
    publish(); /* before the sample that reports it goes out */
}

static void raw_write(const uint8_t *p, size_t n)
{
    while (n && H.fd >= 0) {
        ssize_t w = write(H.fd, p, n);
        if (w < 0) {
            if (errno == EINTR)
                continue;
            if (errno == EAGAIN) {
                struct pollfd pf = {H.fd, POLLOUT, 0};
                poll(&pf, 1, 5);
                continue;
            }
            return;
        }
        p += w;
        n -= (size_t)w;
    }
}

static void port_send(void *ctx, const uint8_t *p, uint32_t n)
{
    (void)ctx;
    uint32_t k = H.cmd_no;
    uint8_t f[FL_MAX_FRAME];
    memcpy(f, p, n);
    int is_sample = n > 2 && p[2] == FL_T_SAMPLE;
    if (is_sample) {
        if (active("drop", k))
            return;
        uint32_t t = H.ticks ? H.vclock_us
                             : (uint32_t)(f[6] | f[7] << 8 | f[8] << 16 | (uint32_t)f[9] << 24);
        if (active("stale", k)) { /* the clock field stands still */
            if (!H.stale_t)
                H.stale_t = t;
            t = H.stale_t;
        }
        for (int i = 0; i < 4; i++)
            f[6 + i] = (uint8_t)(t >> (8 * i));
        uint16_t c = fl_crc16(0xFFFFu, f + 1, n - 3);
        f[n - 2] = (uint8_t)c;
        f[n - 1] = (uint8_t)(c >> 8);
        if (active("corrupt", k))
            f[FL_HEADER + 2] ^= 0x5A;
        if (active("garbage", k)) {
            uint8_t g[64];
            for (int i = 0; i < 64; i++)
                g[i] = (uint8_t)(rand() & 0xFF);
            raw_write(g, sizeof g);
        }
        inj *d = active("delay", k);
        if (d) {
            struct timespec ts = {(time_t)(d->arg / 1000000u), (long)(d->arg % 1000000u) * 1000};
            nanosleep(&ts, NULL);
        }
        if (active("reorder", k) && !H.held_n) {
            memcpy(H.held, f, n);
            H.held_n = n;
            return;
        }
    }
    raw_write(f, n);
    if (is_sample && H.held_n) {
        raw_write(H.held, H.held_n);
        H.held_n = 0;
    }
}

/* ---- the plant's time --------------------------------------------------- */

static uint64_t plant_ns; /* the plant's time, process clock */

static void advance_to(uint64_t t_ns)
{
    if (H.ticks)
        return;
    while (plant_ns < t_ns) {
        uint64_t dt = t_ns - plant_ns;
        if (dt > 1000000u)
            dt = 1000000u;
        double tau = H.amp_sign * H.gain * (double)H.out_now;
        fr_plant_step(&H.plant, tau, (double)dt * 1e-9);
        plant_ns += dt;
    }
}

/* ---- options ------------------------------------------------------------ */

static void usage(void)
{
    fprintf(stderr, "usage: furuta-dev --link PATH [options]; see docs/firmware.md\n");
    exit(2);
}

static void parse_inject(const char *s)
{
    if (H.n_inj >= MAX_INJ)
        return;
    inj *e = &H.inj[H.n_inj];
    memset(e, 0, sizeof *e);
    e->count = 1;
    if (!strcmp(s, "badversion")) {
        H.dev.cfg.version = 99;
        return;
    }
    if (!strcmp(s, "noident")) {
        H.noident = 1;
        return;
    }
    if (!strncmp(s, "slowident:", 10)) {
        H.slowident_ms = (uint32_t)strtoul(s + 10, NULL, 10);
        return;
    }
    const char *at = strchr(s, '@');
    size_t kl = at ? (size_t)(at - s) : 0;
    if (!at || kl >= sizeof e->kind) {
        fprintf(stderr, "furuta-dev: bad --inject %s\n", s);
        exit(2);
    }
    memcpy(e->kind, s, kl);
    char *end;
    e->at = (uint32_t)strtoul(at + 1, &end, 10);
    if (*end == 'x')
        e->count = (uint32_t)strtoul(end + 1, &end, 10);
    if (*end == ':')
        e->arg = (uint32_t)strtoul(end + 1, &end, 10);
    static const char *known[] = {"drop", "cmdloss", "corrupt", "garbage", "delay", "reorder",
                                  "stale", "freeze", "reset", "unplug", "hold"};
    int ok = 0;
    for (size_t i = 0; i < sizeof known / sizeof *known; i++)
        ok |= !strcmp(e->kind, known[i]);
    if (!ok || *end) {
        fprintf(stderr, "furuta-dev: bad --inject %s\n", s);
        exit(2);
    }
    H.n_inj++;
}

static double num(const char *s)
{
    char *end;
    double v = strtod(s, &end);
    if (*end || !isfinite(v)) {
        fprintf(stderr, "furuta-dev: not a number: %s\n", s);
        exit(2);
    }
    return v;
}

static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static void on_hand(int sig)
{
    (void)sig;
    hand_flag = 1;
}

/* --hand: a turn of the joints by hand, applied once per new SEQ */
static void take_hand(void)
{
    hand_flag = 0;
    FILE *f = H.hand_path ? fopen(H.hand_path, "r") : NULL;
    if (!f)
        return;
    unsigned seq;
    double d1, d2;
    if (fscanf(f, "%u %lf %lf", &seq, &d1, &d2) == 3 && seq != H.hand_seq && isfinite(d1) &&
        isfinite(d2)) {
        H.plant.x[0] += d1;
        H.plant.x[1] += d2;
        H.hand_seq = seq;
        fprintf(stderr, "furuta-dev: turned by hand %+.4f, %+.4f rad (%u)\n", d1, d2, seq);
    }
    fclose(f);
}

static int open_pty(void)
{
    int m = posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || grantpt(m) || unlockpt(m))
        return -1;
    struct termios t;
    tcgetattr(m, &t);
    cfmakeraw(&t);
    tcsetattr(m, TCSANOW, &t);
    /* the slave in raw mode too, before the host opens it */
    int s = open(ptsname(m), O_RDWR | O_NOCTTY);
    if (s >= 0) {
        tcgetattr(s, &t);
        cfmakeraw(&t);
        tcsetattr(s, TCSANOW, &t);
        close(s);
    }
    fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
    unlink(H.link);
    if (symlink(ptsname(m), H.link)) {
        perror("furuta-dev: symlink");
        return -1;
    }
    return m;
}

static void do_reset(void)
{
    fd_port port = H.dev.port;
    fd_config cfg = H.dev.cfg;
    fd_init(&H.dev, &cfg, &port);
}

int main(int argc, char **argv)
{
    fr_plant_params pp;
    memset(&pp, 0, sizeof pp);
    const double theta[9] = {0.0619, 0.0149, 0.0185, 0.0131, 0.5076, 0.0083, 0.0007, 0.0188, 0.0087};
    memcpy(pp.model.theta, theta, sizeof theta);
    pp.model.beta = 100.0;
    pp.substeps = 10;
    pp.counts_per_rev = 0;
    pp.tau_max_nm = 100.0;
    pp.x0[1] = 3.141592653589793;
    fd_config cfg;
    memset(&cfg, 0, sizeof cfg);
    snprintf(cfg.board, sizeof cfg.board, "furuta-dev-host");
    cfg.serial = (uint32_t)getpid();
    cfg.counts_per_rev[0] = cfg.counts_per_rev[1] = 4096;
    cfg.output_lsb = 1e-4f;
    cfg.output_max = 2.0f;
    cfg.arm_limit_rad = 3.0f;
    cfg.watchdog_us = 5000;
    cfg.watchdog_min_us = 1000;
    cfg.watchdog_max_us = 1000000;
    cfg.version = FL_VERSION;
    H.period_s = 1e-3;
    H.amp_sign = 1.0;
    H.gain = 1.0;
    H.enc_sign[0] = H.enc_sign[1] = 1;
    H.iwdg_ms = 50;
    const char *status_path = NULL;
    int zero_given = 0;
    H.dev.cfg = cfg; /* parse_inject may change the version */
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
#define OPT(name) (!strcmp(a, name) && v && (i++, 1))
        if (OPT("--link"))
            snprintf(H.link, sizeof H.link, "%s", v);
        else if (OPT("--status"))
            status_path = v;
        else if (OPT("--period"))
            H.period_s = num(v);
        else if (OPT("--time-base"))
            H.ticks = !strcmp(v, "ticks");
        else if (OPT("--theta")) {
            char *s = strdup(v), *tok = strtok(s, ",");
            for (int k = 0; k < 9 && tok; k++, tok = strtok(NULL, ","))
                pp.model.theta[k] = num(tok);
            free(s);
        } else if (OPT("--beta"))
            pp.model.beta = num(v);
        else if (OPT("--substeps"))
            pp.substeps = (int)num(v);
        else if (OPT("--plant-tau-max"))
            pp.tau_max_nm = num(v);
        else if (OPT("--x0")) {
            char *s = strdup(v), *tok = strtok(s, ",");
            for (int k = 0; k < 4 && tok; k++, tok = strtok(NULL, ","))
                pp.x0[k] = num(tok);
            free(s);
        } else if (OPT("--zero")) {
            zero_given = 1;
            char *s = strdup(v), *tok = strtok(s, ",");
            for (int k = 0; k < 2 && tok; k++, tok = strtok(NULL, ","))
                H.zero[k] = num(tok);
            free(s);
        } else if (OPT("--counts-per-rev"))
            cfg.counts_per_rev[0] = cfg.counts_per_rev[1] = (uint32_t)num(v);
        else if (OPT("--output-lsb"))
            cfg.output_lsb = (float)num(v);
        else if (OPT("--output-max"))
            cfg.output_max = (float)num(v);
        else if (OPT("--arm-limit"))
            cfg.arm_limit_rad = (float)num(v);
        else if (OPT("--watchdog-us"))
            cfg.watchdog_us = (uint32_t)num(v);
        else if (OPT("--iwdg-ms"))
            H.iwdg_ms = (uint32_t)num(v);
        else if (OPT("--encoder-counts"))
            H.enc_cpr = num(v);
        else if (OPT("--hand"))
            H.hand_path = v;
        else if (OPT("--gain-factor"))
            H.gain = num(v);
        else if (OPT("--rt-priority")) {
            /* the board's firmware is never descheduled: SCHED_FIFO, locked */
            struct sched_param sp = {.sched_priority = (int)num(v)};
            if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0 || mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
                fprintf(stderr, "furuta-dev: no SCHED_FIFO/mlockall (%s): timing as it comes\n",
                        strerror(errno));
        } else if (OPT("--cpu")) {
            /* pinned, as a board's core is its own */
            cpu_set_t set;
            CPU_ZERO(&set);
            CPU_SET((int)num(v), &set);
            if (sched_setaffinity(0, sizeof set, &set) != 0)
                fprintf(stderr, "furuta-dev: not pinned to CPU %s (%s)\n", v, strerror(errno));
        } else if (OPT("--parent")) {
            /* die with the process that started us (it owns the pty link) */
            prctl(PR_SET_PDEATHSIG, SIGTERM);
            if (getppid() != (pid_t)num(v))
                return 0; /* it is gone already */
        } else if (!strcmp(a, "--motor-reversed"))
            H.amp_sign = -1.0;
        else if (!strcmp(a, "--arm-encoder-reversed"))
            H.enc_sign[0] = -1;
        else if (!strcmp(a, "--pendulum-encoder-reversed"))
            H.enc_sign[1] = -1;
        else if (OPT("--inject")) {
            H.dev.cfg.version = cfg.version;
            parse_inject(v);
            cfg.version = H.dev.cfg.version;
        } else
            usage();
    }
    if (!H.link[0] || !(H.period_s > 0) || !(cfg.output_lsb > 0) || pp.substeps < 1)
        usage();
    if (!zero_given) {
        H.zero[0] = pp.x0[0];
        H.zero[1] = pp.x0[1];
    }
    if (fr_plant_init(&H.plant, &pp) != FR_OK) {
        fprintf(stderr, "furuta-dev: bad plant parameters\n");
        return 2;
    }
    if (status_path) {
        int sfd = open(status_path, O_RDWR | O_CREAT | O_TRUNC, 0644);
        if (sfd < 0 || ftruncate(sfd, sizeof(fd_status))) {
            perror("furuta-dev: status");
            return 2;
        }
        void *m = mmap(NULL, sizeof(fd_status), PROT_READ | PROT_WRITE, MAP_SHARED, sfd, 0);
        if (m == MAP_FAILED)
            return 2;
        H.st = m;
        close(sfd);
    }
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    sa.sa_handler = on_hand;
    sigaction(SIGUSR1, &sa, NULL);
    H.t0_ns = mono_ns();
    plant_ns = H.t0_ns;
    fd_port port = {NULL, read_counts, apply, port_send};
    fd_init(&H.dev, &cfg, &port);
    H.prev_state = H.dev.state;
    H.fd = -1;
    publish(); /* t0_ns there before the link appears */
    H.fd = open_pty();
    if (H.fd < 0) {
        fprintf(stderr, "furuta-dev: cannot make the pseudo-terminal\n");
        return 1;
    }
    publish();
    fprintf(stderr, "furuta-dev: ready on %s (%s)\n", H.link, ptsname(H.fd));
    uint32_t poll_ms = H.dev.watchdog_us / 4000u;
    uint8_t buf[256];
    while (!stop_flag) {
        poll_ms = H.dev.watchdog_us / 4000u;
        if (poll_ms < 1)
            poll_ms = 1;
        if (H.unplugged) {
            struct timespec ts = {0, 10000000};
            nanosleep(&ts, NULL);
            continue;
        }
        struct pollfd pf = {H.fd, POLLIN, 0};
        int r = poll(&pf, 1, (int)poll_ms);
        uint64_t woke_ns = mono_ns();
        uint64_t answered = H.dev.n_cmds;
        advance_to(woke_ns);
        if (hand_flag)
            take_hand();
        if (r > 0 && (pf.revents & POLLIN)) {
            ssize_t n = read(H.fd, buf, sizeof buf);
            for (ssize_t i = 0; i < n && !H.unplugged; i++) {
                fl_msg m;
                if (!fl_parser_feed(&H.dev.ps, buf[i], &m))
                    continue;
                if (m.type == FL_T_HELLO && H.noident)
                    continue;
                if (m.type == FL_T_HELLO && H.slowident_ms) {
                    struct timespec ts = {(time_t)(H.slowident_ms / 1000),
                                          (long)(H.slowident_ms % 1000) * 1000000L};
                    nanosleep(&ts, NULL);
                }
                if (m.type != FL_T_CMD) {
                    fd_handle(&H.dev, &m, now_us());
                    continue;
                }
                uint32_t k = ++H.cmd_no; /* the command's number on the wire */
                if (active("cmdloss", k))
                    continue;
                if (H.ticks) { /* the period passes with the last output held */
                    fr_plant_step(&H.plant, H.amp_sign * H.gain * (double)H.out_now, H.period_s);
                    H.vclock_us += (uint32_t)llround(H.period_s * 1e6);
                }
                inj *fz = active("freeze", k);
                if (fz) {
                    uint32_t ms = fz->arg;
                    uint32_t hang = ms < H.iwdg_ms ? ms : H.iwdg_ms;
                    fprintf(stderr, "furuta-dev: frozen %u ms at command %u\n", hang, k);
                    struct timespec ts = {(time_t)(hang / 1000), (long)(hang % 1000) * 1000000L};
                    nanosleep(&ts, NULL);
                    if (ms >= H.iwdg_ms) {
                        fprintf(stderr, "furuta-dev: hardware watchdog reset\n");
                        do_reset();
                    }
                    tcflush(H.fd, TCIFLUSH);
                    break;
                }
                if (active("reset", k)) { /* the command in flight is lost with it */
                    fprintf(stderr, "furuta-dev: reset at command %u\n", k);
                    do_reset();
                    break;
                }
                if (active("unplug", k)) {
                    fprintf(stderr, "furuta-dev: unplugged at command %u\n", k);
                    apply(NULL, 0.0f, 0); /* the board lost its USB power */
                    close(H.fd);
                    H.fd = -1;
                    unlink(H.link);
                    H.unplugged = 1;
                    break;
                }
                fd_handle(&H.dev, &m, now_us());
                inj *hd = active("hold", k + 1);
                if (hd) { /* busy: the next command lies in the line meanwhile */
                    struct timespec ts = {(time_t)(hd->arg / 1000000u),
                                          (long)(hd->arg % 1000000u) * 1000};
                    nanosleep(&ts, NULL);
                    fd_poll(&H.dev, now_us());
                }
            }
        } else if (r > 0 && (pf.revents & (POLLHUP | POLLERR))) {
            /* no host has the slave open: nothing arrives; keep the watchdog */
            struct timespec ts = {0, 1000000};
            nanosleep(&ts, NULL);
        }
        if (H.dev.n_cmds != answered) { /* the device's own share of the round trip */
            uint64_t d = mono_ns() - woke_ns;
            H.proc_n++;
            H.proc_sum_ns += d;
            if (d > H.proc_max_ns)
                H.proc_max_ns = d;
        }
        fd_poll(&H.dev, now_us()); /* the watchdog runs on the wall clock */
        log_transition();
        publish();
    }
    apply(NULL, 0.0f, 0);
    publish();
    if (!H.unplugged)
        unlink(H.link);
    fprintf(stderr, "furuta-dev: stopped, output zero, enable off\n");
    return 0;
}
