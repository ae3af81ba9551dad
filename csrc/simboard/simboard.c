/* simboard.c -- a simulated Sensoray 626 board behind the comedilib ABI.
 *
 * What it simulates, and how, is in simboard.h.  The structure follows the
 * real stack: comedi_* are comedilib's thin wrappers (lib/comedi.c,
 * lib/data.c, lib/get.c, lib/range.c, lib/error.c), run_insn/parse_insn are
 * the comedi core's instruction path (drivers/comedi/comedi_fops.c:
 * do_insnlist_ioctl, do_insn_ioctl, parse_insn, check_insn_config_length),
 * and the per-subdevice functions are the s626 driver's
 * (drivers/comedi/drivers/s626.c).  The board itself is a struct in a file
 * mapped MAP_SHARED, guarded by a robust process-shared mutex (the device
 * mutex under which the kernel runs every ioctl). */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE 1 /* robust mutexes, O_CLOEXEC, strtok_r, kill */
#endif
#define COMEDI_ABI_DECLARE_FUNCTIONS 1

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <sys/types.h>
#include <time.h>
#include <unistd.h>

#include "comedi_abi.h"
#include "simboard.h"

#define SB_MAGIC 0x42535246u          /* "FRSB" */
#define SB_HANDLE_MAGIC 0xc001dafeu   /* comedilib's COMEDILIB_MAGIC */
#define SB_MAX_SAMPLES 256            /* the core's MAX_SAMPLES */
#define SB_STEP_S 1e-3
#define SB_DEFAULT_CATCHUP_S 10.0
#define SB_SHM_PREFIX "/dev/shm/furuta-simboard-"

static const double SB_PI = 3.14159265358979323846;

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
};

/* one comedi_open */
struct comedi_t_struct {
    uint32_t magic;
    int fd;
    struct sb_shm *shm;
    uint64_t token;
};

/* ---- the board's fixed layout (s626_auto_attach) ----------------------------------- */
static comedi_range RANGE_AI[2] = {{-10.0, 10.0, UNIT_volt}, {-5.0, 5.0, UNIT_volt}};
static comedi_range RANGE_AO[1] = {{-10.0, 10.0, UNIT_volt}};
static comedi_range RANGE_DIGITAL[1] = {{0.0, 1.0, UNIT_volt}};
static comedi_range RANGE_UNKNOWN[1] = {{0.0, 1.0, UNIT_none}};

static const struct {
    int type;
    unsigned n_chan;
    lsampl_t maxdata;
    unsigned n_range;
    comedi_range *ranges;
} SUBDEV[SIMBOARD_N_SUBDEV] = {
    {COMEDI_SUBD_AI, 16, 0x3fff, 2, RANGE_AI},
    {COMEDI_SUBD_AO, SIMBOARD_N_AO, 0x3fff, 1, RANGE_AO},
    {COMEDI_SUBD_DIO, 16, 1, 1, RANGE_DIGITAL},
    {COMEDI_SUBD_DIO, 16, 1, 1, RANGE_DIGITAL},
    {COMEDI_SUBD_DIO, 16, 1, 1, RANGE_DIGITAL},
    {COMEDI_SUBD_COUNTER, SIMBOARD_N_COUNTERS, 0xffffff, 1, RANGE_UNKNOWN},
};
#define SD_AI 0
#define SD_AO 1
#define SD_DIO0 2
#define SD_COUNTER 5

/* ---- comedilib's process-global error ---------------------------------------------- */
static _Atomic int sb_errno_value;
static int sb_loglevel = -1;

static int loglevel(void)
{
    if (sb_loglevel < 0) {
        const char *s = getenv("COMEDILIB_LOGLEVEL");
        sb_loglevel = s ? (int)strtol(s, NULL, 0) : 1;
    }
    return sb_loglevel;
}

__attribute__((format(printf, 1, 2))) static void sb_log(const char *fmt, ...)
{
    if (loglevel() < 2)
        return;
    va_list ap;
    va_start(ap, fmt);
    fputs("simboard: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

/* a kernel (errno) error: comedi_errno and errno */
static int fail_errno(int e)
{
    atomic_store(&sb_errno_value, e);
    errno = e;
    return -1;
}

/* a comedilib error (COMEDILIB_*): comedi_errno only */
static int fail_lib(int e)
{
    atomic_store(&sb_errno_value, e);
    return -1;
}

int comedi_errno(void)
{
    return atomic_load(&sb_errno_value);
}

static char *const LIB_ERRORS[] = {
    "No error", "Unknown error", "Bad comedi_t structure", "Invalid subdevice",
    "Invalid channel", "Buffer overflow", "Buffer underflow",
    "Command not supported", "Not supported",
};

char *comedi_strerror(int errnum)
{
    int n = (int)(sizeof LIB_ERRORS / sizeof LIB_ERRORS[0]);
    if (errnum < COMEDILIB_NOERROR || errnum >= COMEDILIB_NOERROR + n)
        return strerror(errnum);
    return LIB_ERRORS[errnum - COMEDILIB_NOERROR];
}

/* ---- small helpers ---------------------------------------------------------------- */
static int64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int shm_lock(struct sb_shm *s)
{
    int r = pthread_mutex_lock(&s->mutex);
    if (r == EOWNERDEAD) {
        /* a process died inside a call; the board is as it left it */
        pthread_mutex_consistent(&s->mutex);
        r = 0;
    }
    return r;
}

static void shm_unlock(struct sb_shm *s)
{
    pthread_mutex_unlock(&s->mutex);
}

static double dac_volts(int32_t dacdata)
{
    return dacdata * 10.0 / 8191.0;
}

static double tau_cmd(const struct sb_shm *s)
{
    return dac_volts(s->ao_dacdata[s->params.ao_channel]) *
           s->params.amp_gain_a_per_v * s->params.kt_nm_per_a;
}

static double tau_applied(const struct sb_shm *s)
{
    double t = tau_cmd(s), m = s->plant.p.tau_max_nm;
    if (t > m)
        return m;
    if (t < -m)
        return -m;
    return t == t ? t : 0.0;
}

static int64_t joint_index_of(const struct sb_shm *s, int j)
{
    double d = 2.0 * SB_PI / s->plant.p.counts_per_rev;
    double v = floor(s->plant.x[j] / d + 0.5);
    if (!(fabs(v) < 4.0e18))
        return s->joint_index[j]; /* a non-finite or absurd state: no counts */
    return (int64_t)v;
}

/* the encoders follow the joints since the last update */
static void update_counters(struct sb_shm *s)
{
    for (int j = 0; j < 2; j++) {
        int64_t idx = joint_index_of(s, j);
        int64_t d = idx - s->joint_index[j];
        s->joint_index[j] = idx;
        uint32_t ch = j == 0 ? s->params.arm_counter : s->params.pend_counter;
        int64_t sign = j == 0 ? s->params.arm_sign : s->params.pend_sign;
        if (d == 0 || (s->stuck_mask & (1u << ch)))
            continue;
        s->counter[ch] = (uint32_t)(((uint64_t)s->counter[ch] + (uint64_t)(sign * d)) &
                                    SIMBOARD_COUNTER_MASK);
    }
}

/* integrate `seconds` with the DAC torque held, 1 ms steps and a remainder */
static void integrate(struct sb_shm *s, double seconds)
{
    double tau = tau_cmd(s); /* fr_plant_step saturates it */
    double rem = seconds;
    while (rem > 1e-12) {
        double h = rem > SB_STEP_S ? SB_STEP_S : rem;
        fr_plant_step(&s->plant, tau, h);
        rem -= h;
    }
    update_counters(s);
}

/* bring the plant to now (real time only) */
static void catch_up(struct sb_shm *s)
{
    if (s->params.virtual_time)
        return;
    int64_t now = now_ns();
    int64_t dt = now - s->last_ns;
    if (dt <= 0) {
        if (dt < 0)
            s->last_ns = now; /* a clock from another boot */
        return;
    }
    double secs = (double)dt * 1e-9;
    double cap = s->params.max_catchup_s;
    if (secs > cap) {
        s->skipped_s += secs - cap;
        s->n_time_skips++;
        secs = cap;
    }
    integrate(s, secs);
    s->last_ns = now;
}

/* ---- lock holders ------------------------------------------------------------------ */
/* start time (field 22 of /proc/PID/stat) and zombie state; 0 if unknown */
static uint64_t proc_start_time(pid_t pid, int *zombie)
{
    char path[64], buf[1024];
    *zombie = 0;
    snprintf(path, sizeof path, "/proc/%d/stat", (int)pid);
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return 0;
    ssize_t n = read(fd, buf, sizeof buf - 1);
    close(fd);
    if (n <= 0)
        return 0;
    buf[n] = '\0';
    char *p = strrchr(buf, ')');
    if (!p)
        return 0;
    p++;
    /* fields after the command: state (3), ..., starttime (22) */
    char *save = NULL;
    char *tok = strtok_r(p, " ", &save);
    for (int field = 3; tok; field++, tok = strtok_r(NULL, " ", &save)) {
        if (field == 3 && (tok[0] == 'Z' || tok[0] == 'X'))
            *zombie = 1;
        if (field == 22)
            return strtoull(tok, NULL, 10);
    }
    return 0;
}

static int holder_alive(const struct sb_shm *s, int sd)
{
    pid_t pid = s->lock_pid[sd];
    if (pid <= 0)
        return 0;
    if (kill(pid, 0) != 0 && errno == ESRCH)
        return 0;
    int zombie;
    uint64_t st = proc_start_time(pid, &zombie);
    if (zombie)
        return 0;
    if (st != 0 && s->lock_start[sd] != 0 && st != s->lock_start[sd])
        return 0; /* the pid was reused */
    return 1;
}

static void clear_lock(struct sb_shm *s, int sd)
{
    s->lock_token[sd] = 0;
    s->lock_pid[sd] = 0;
    s->lock_start[sd] = 0;
}

/* 0, or -EACCES if another live open holds the subdevice's lock */
static int lock_check(const comedi_t *h, struct sb_shm *s, int sd)
{
    if (s->lock_token[sd] == 0 || s->lock_token[sd] == h->token)
        return 0;
    if (holder_alive(s, sd))
        return -EACCES;
    clear_lock(s, sd);
    return 0;
}

/* ---- the comedi core's checks ------------------------------------------------------- */
/* check_insn_config_length: data[0] is read as a configuration id */
static int check_config_length(unsigned n, lsampl_t id)
{
    unsigned want;
    if (n < 1)
        return -EINVAL;
    switch (id) {
    case 0: case 1: case 32: case 34:  /* DIO_INPUT/OUTPUT, DISARM, RESET */
        want = 1;
        break;
    case 31: case 28: case 22: case 24: case 26: case 27: case 20:
    case 4097: case 4098: case 4099: case 4109: case 5000: case 5001: case 5002:
        want = 2;
        break;
    case 2001: case 2002: case 2003: case 2004: case 2005: case 2006:
    case 33: case 30: case 5003: case 5004:
        want = 3;
        break;
    case 29: case 16:                  /* PWM_OUTPUT, ANALOG_TRIG */
        want = 5;
        break;
    case 21:                           /* DIGITAL_TRIG */
        want = 6;
        break;
    default:
        return 0; /* the kernel warns and accepts */
    }
    return n == want ? 0 : -EINVAL;
}

/* ---- the s626 driver's subdevices ---------------------------------------------------- */
static uint32_t dio_pins(const struct sb_shm *s, int g)
{
    return s->dio_state[g] & s->dio_io_bits[g] & 0xffffu;
}

static int do_ai(comedi_insn *insn, lsampl_t *data)
{
    if (insn->insn != INSN_READ)
        return -EINVAL;
    for (unsigned i = 0; i < insn->n; i++)
        data[i] = 0x2000; /* 0 V on every input */
    return (int)insn->n;
}

static int do_ao(struct sb_shm *s, comedi_insn *insn, lsampl_t *data)
{
    unsigned chan = CR_CHAN(insn->chanspec);
    switch (insn->insn) {
    case INSN_READ: /* comedi_readback_insn_read */
        for (unsigned i = 0; i < insn->n; i++)
            data[i] = s->ao_readback[chan];
        return (int)insn->n;
    case INSN_WRITE: /* s626_ao_insn_write */
        for (unsigned i = 0; i < insn->n; i++) {
            int32_t d = (int32_t)(int16_t)data[i] - 0x1fff;
            if (d > 0x1fff)
                d = 0x1fff;
            s->ao_dacdata[chan] = d;
            s->ao_readback[chan] = data[i];
            s->ao_written[chan] = 1;
        }
        return (int)insn->n;
    default:
        return -EINVAL;
    }
}

static int do_dio(struct sb_shm *s, int g, comedi_insn *insn, lsampl_t *data)
{
    unsigned chan = CR_CHAN(insn->chanspec);
    uint32_t bit = 1u << chan;
    switch (insn->insn) {
    case INSN_BITS: {
        /* the core shifts by the base channel; s626_dio_insn_bits */
        lsampl_t orig_mask = data[0];
        uint32_t mask = (data[0] << chan) & 0xffffu;
        uint32_t bits = data[1] << chan;
        s->dio_state[g] = (s->dio_state[g] & ~mask) | (bits & mask);
        data[1] = dio_pins(s, g) >> chan;
        data[0] = orig_mask;
        return (int)insn->n;
    }
    case INSN_CONFIG: /* comedi_dio_insn_config */
        switch (data[0]) {
        case INSN_CONFIG_DIO_INPUT:
            s->dio_io_bits[g] &= ~bit;
            break;
        case INSN_CONFIG_DIO_OUTPUT:
            s->dio_io_bits[g] |= bit;
            break;
        case INSN_CONFIG_DIO_QUERY:
            data[1] = (s->dio_io_bits[g] & bit) ? COMEDI_OUTPUT : COMEDI_INPUT;
            return (int)insn->n;
        default:
            return -EINVAL;
        }
        return (int)insn->n;
    case INSN_READ: /* insn_rw_emulate_bits */
        for (unsigned i = 0; i < insn->n; i++)
            data[i] = (dio_pins(s, g) >> chan) & 1u;
        return (int)insn->n;
    case INSN_WRITE:
        for (unsigned i = 0; i < insn->n; i++)
            s->dio_state[g] = data[i] ? (s->dio_state[g] | bit) : (s->dio_state[g] & ~bit);
        return (int)insn->n;
    default:
        return -EINVAL;
    }
}

static int do_counter(struct sb_shm *s, comedi_insn *insn, lsampl_t *data)
{
    unsigned chan = CR_CHAN(insn->chanspec);
    switch (insn->insn) {
    case INSN_CONFIG: /* s626_enc_insn_config: data[0] is the preload */
        if (insn->n != 1)
            return -EINVAL;
        s->counter[chan] = data[0] & SIMBOARD_COUNTER_MASK;
        return (int)insn->n;
    case INSN_WRITE: /* s626_enc_insn_write: preload and load */
        s->counter[chan] = (insn->n ? data[0] : 0u) & SIMBOARD_COUNTER_MASK;
        return 1;
    case INSN_READ: /* s626_enc_insn_read */
        for (unsigned i = 0; i < insn->n; i++) {
            uint32_t v = s->counter[chan];
            if (i == 0 && s->glitch_counts[chan] != 0) {
                v = (uint32_t)(((uint64_t)v + (uint64_t)(int64_t)s->glitch_counts[chan]) &
                               SIMBOARD_COUNTER_MASK);
                if (s->glitch_sticky_mask & (1u << chan))
                    s->counter[chan] = v;
                s->glitch_counts[chan] = 0;
                s->glitch_sticky_mask &= ~(1u << chan);
            }
            data[i] = v;
        }
        return (int)insn->n;
    default:
        return -EINVAL;
    }
}

/* parse_insn of the comedi core: returns >= 0 or -errno */
static int parse_insn(const comedi_t *h, struct sb_shm *s, comedi_insn *insn,
                      lsampl_t *data)
{
    if (insn->insn & INSN_MASK_SPECIAL) {
        switch (insn->insn) {
        case INSN_GTOD: {
            if (insn->n != 2)
                return -EINVAL;
            struct timeval tv;
            gettimeofday(&tv, NULL);
            data[0] = (lsampl_t)tv.tv_sec;
            data[1] = (lsampl_t)tv.tv_usec;
            return 2;
        }
        case INSN_WAIT: {
            if (insn->n != 1 || data[0] >= 100000)
                return -EINVAL;
            struct timespec ts = {0, (long)(data[0] / 1000) * 1000L};
            nanosleep(&ts, NULL);
            return 1;
        }
        default: /* INSN_INTTRIG included: no subdevice here runs commands */
            return -EINVAL;
        }
    }
    if (insn->subdev >= SIMBOARD_N_SUBDEV)
        return -EINVAL;
    int sd = (int)insn->subdev;
    int r = lock_check(h, s, sd);
    if (r < 0)
        return r;
    if (CR_CHAN(insn->chanspec) >= SUBDEV[sd].n_chan ||
        CR_RANGE(insn->chanspec) >= SUBDEV[sd].n_range)
        return -EINVAL;
    switch (insn->insn) {
    case INSN_READ:
        break;
    case INSN_WRITE:
        for (unsigned i = 0; i < insn->n; i++)
            if (data[i] > SUBDEV[sd].maxdata)
                return -EINVAL;
        break;
    case INSN_BITS:
        if (insn->n != 2)
            return -EINVAL;
        break;
    case INSN_CONFIG:
        r = check_config_length(insn->n, data[0]);
        if (r < 0)
            return r;
        break;
    default:
        return -EINVAL;
    }
    switch (SUBDEV[sd].type) {
    case COMEDI_SUBD_AI:
        return do_ai(insn, data);
    case COMEDI_SUBD_AO:
        return do_ao(s, insn, data);
    case COMEDI_SUBD_DIO:
        return do_dio(s, sd - SD_DIO0, insn, data);
    case COMEDI_SUBD_COUNTER:
        return do_counter(s, insn, data);
    default:
        return -EIO;
    }
}

/* copy in, parse, copy out (do_insnlist_ioctl's body for one insn) */
static int run_insn(const comedi_t *h, struct sb_shm *s, const comedi_insn *user,
                    int clamp_n)
{
    lsampl_t buf[SB_MAX_SAMPLES];
    comedi_insn k = *user;
    if (k.n > SB_MAX_SAMPLES) {
        if (!clamp_n)
            return -EINVAL;
        k.n = SB_MAX_SAMPLES;
    }
    if (k.n && !k.data)
        return -EFAULT;
    buf[0] = buf[1] = 0;
    if ((k.insn & INSN_MASK_WRITE) && k.n)
        memcpy(buf, k.data, k.n * sizeof(lsampl_t));
    int r = parse_insn(h, s, &k, buf);
    if (r < 0)
        return r;
    if ((k.insn & INSN_MASK_READ) && k.n)
        memcpy(user->data, buf, k.n * sizeof(lsampl_t));
    return r;
}

/* an injected instruction failure for a list of n instructions: its index or -1 */
static int take_fault(struct sb_shm *s, unsigned n, int *err)
{
    if (s->fail_insn_index < 0 || (unsigned)s->fail_insn_index >= n)
        return -1;
    int k = s->fail_insn_index;
    *err = s->fail_err > 0 ? s->fail_err : EIO;
    if (!s->fail_every_list)
        s->fail_insn_index = -1;
    return k;
}

/* ---- comedilib's validators (lib/error.c) ---------------------------------------------- */
static int valid_dev(const comedi_t *it)
{
    if (!it || it->magic != SB_HANDLE_MAGIC)
        return fail_lib(COMEDILIB_BADDEV), 0;
    return 1;
}

static int valid_subd(const comedi_t *it, unsigned subd)
{
    if (!valid_dev(it))
        return 0;
    if (subd >= SIMBOARD_N_SUBDEV)
        return fail_lib(COMEDILIB_BADSUBD), 0;
    return 1;
}

static int valid_chan(const comedi_t *it, unsigned subd, unsigned chan)
{
    if (!valid_subd(it, subd))
        return 0;
    if (chan >= SUBDEV[subd].n_chan)
        return fail_lib(COMEDILIB_BADCHAN), 0;
    return 1;
}

/* ---- opening state files ---------------------------------------------------------------- */
static int map_board(const char *path, int *fd_out, struct sb_shm **out, int quiet)
{
    int fd = open(path, O_RDWR | O_CLOEXEC);
    if (fd < 0) {
        int e = errno;
        if (!quiet)
            sb_log("%s: %s", path, strerror(e));
        return -e;
    }
    struct stat st;
    if (fstat(fd, &st) != 0 || st.st_size != (off_t)sizeof(struct sb_shm)) {
        if (!quiet)
            sb_log("%s: not a simulated board of this version (size %lld, want %zu); "
                   "run simboard_init", path, (long long)st.st_size, sizeof(struct sb_shm));
        close(fd);
        return -ENODEV;
    }
    void *m = mmap(NULL, sizeof(struct sb_shm), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    if (m == MAP_FAILED) {
        int e = errno;
        close(fd);
        return -e;
    }
    struct sb_shm *s = m;
    if (s->magic != SB_MAGIC || s->version != SIMBOARD_STATE_VERSION ||
        s->size != sizeof(struct sb_shm)) {
        if (!quiet)
            sb_log("%s: not a simulated board of this version; run simboard_init", path);
        munmap(m, sizeof(struct sb_shm));
        close(fd);
        return -ENODEV;
    }
    *fd_out = fd;
    *out = s;
    return 0;
}

static void unmap_board(int fd, struct sb_shm *s)
{
    munmap(s, sizeof(struct sb_shm));
    close(fd);
}

int simboard_state_path(const char *device, char *buf, size_t len)
{
    const char *env = getenv("FURUTA_SIMBOARD_STATE");
    int n;
    if (env && env[0]) {
        n = snprintf(buf, len, "%s", env);
    } else {
        if (!device)
            return errno = EFAULT, -1;
        const char *base = strrchr(device, '/');
        base = base ? base + 1 : device;
        if (!base[0])
            return errno = ENODEV, -1;
        n = snprintf(buf, len, "%s%s", SB_SHM_PREFIX, base);
    }
    if (n < 0 || (size_t)n >= len)
        return errno = ENAMETOOLONG, -1;
    return 0;
}

/* ---- comedilib: opening --------------------------------------------------------------- */
comedi_t *comedi_open(const char *fn)
{
    char path[PATH_MAX];
    if (!fn) {
        fail_errno(EFAULT);
        return NULL;
    }
    if (simboard_state_path(fn, path, sizeof path) != 0) {
        fail_errno(errno);
        return NULL;
    }
    int fd;
    struct sb_shm *s;
    int r = map_board(path, &fd, &s, 0);
    if (r < 0) {
        /* no state file: the board is not there (the driver is not attached) */
        fail_errno(r == -ENOENT ? ENODEV : -r);
        if (r == -ENOENT)
            sb_log("%s: no simulated board (create it with simboard_init)", path);
        return NULL;
    }
    comedi_t *it = calloc(1, sizeof *it);
    if (!it) {
        unmap_board(fd, s);
        fail_errno(ENOMEM);
        return NULL;
    }
    if (shm_lock(s) != 0) {
        free(it);
        unmap_board(fd, s);
        fail_errno(EIO);
        return NULL;
    }
    int gone = s->vanished;
    if (!gone)
        it->token = ++s->next_token;
    shm_unlock(s);
    if (gone) {
        sb_log("%s: the device has vanished", path);
        free(it);
        unmap_board(fd, s);
        fail_errno(ENODEV);
        return NULL;
    }
    it->magic = SB_HANDLE_MAGIC;
    it->fd = fd;
    it->shm = s;
    return it;
}

int comedi_close(comedi_t *it)
{
    if (!valid_dev(it))
        return -1;
    struct sb_shm *s = it->shm;
    if (shm_lock(s) == 0) {
        for (int sd = 0; sd < SIMBOARD_N_SUBDEV; sd++)
            if (s->lock_token[sd] == it->token)
                clear_lock(s, sd);
        shm_unlock(s);
    }
    it->magic = 0;
    unmap_board(it->fd, s);
    free(it);
    return 0;
}

/* lock the board for a call that reaches it; -errno or 0 (locked) */
static int enter(comedi_t *it)
{
    struct sb_shm *s = it->shm;
    if (shm_lock(s) != 0)
        return -EIO;
    catch_up(s);
    if (s->vanished) {
        shm_unlock(s);
        return -ENODEV;
    }
    return 0;
}

int comedi_lock(comedi_t *it, unsigned int subdevice)
{
    if (!valid_dev(it))
        return -1;
    int r = enter(it);
    if (r < 0)
        return fail_errno(-r);
    struct sb_shm *s = it->shm;
    if (subdevice >= SIMBOARD_N_SUBDEV) {
        r = -EINVAL;
    } else if (s->lock_token[subdevice] != 0 &&
               (s->lock_token[subdevice] == it->token || holder_alive(s, (int)subdevice))) {
        r = -EBUSY;
    } else {
        int zombie;
        s->lock_token[subdevice] = it->token;
        s->lock_pid[subdevice] = (int32_t)getpid();
        s->lock_start[subdevice] = proc_start_time(getpid(), &zombie);
    }
    shm_unlock(s);
    return r < 0 ? fail_errno(-r) : 0;
}

int comedi_unlock(comedi_t *it, unsigned int subdevice)
{
    if (!valid_dev(it))
        return -1;
    int r = enter(it);
    if (r < 0)
        return fail_errno(-r);
    struct sb_shm *s = it->shm;
    if (subdevice >= SIMBOARD_N_SUBDEV)
        r = -EINVAL;
    else
        r = lock_check(it, s, (int)subdevice);
    if (r == 0 && subdevice < SIMBOARD_N_SUBDEV && s->lock_token[subdevice] == it->token)
        clear_lock(s, (int)subdevice);
    shm_unlock(s);
    return r < 0 ? fail_errno(-r) : 0;
}

/* ---- comedilib: instructions ---------------------------------------------------------- */
int comedi_do_insnlist(comedi_t *it, comedi_insnlist *il)
{
    if (!valid_dev(it))
        return -1;
    if (!il || (il->n_insns && !il->insns))
        return fail_errno(EFAULT);
    int r = enter(it);
    if (r < 0)
        return fail_errno(-r);
    struct sb_shm *s = it->shm;
    s->n_insnlists++;
    if (s->params.virtual_time == 2) { /* ticks: a list that reads a counter */
        for (unsigned k = 0; k < il->n_insns; k++) {
            if (il->insns[k].insn == INSN_READ && il->insns[k].subdev < SIMBOARD_N_SUBDEV &&
                SUBDEV[il->insns[k].subdev].type == COMEDI_SUBD_COUNTER) {
                integrate(s, 1e-6 * s->params.virtual_tick_us);
                break;
            }
        }
    }
    int err = 0;
    int fault_at = take_fault(s, il->n_insns, &err);
    unsigned i;
    for (i = 0; i < il->n_insns; i++) {
        if ((int)i == fault_at) {
            r = -err;
            break;
        }
        r = run_insn(it, s, &il->insns[i], 0);
        if (r < 0)
            break;
        s->n_insns++;
    }
    if (r < 0) {
        s->n_failed++;
        shm_unlock(s);
        sb_log("insnlist: instruction %u of %u failed: %s", i, il->n_insns, strerror(-r));
        return fail_errno(-r);
    }
    shm_unlock(s);
    return (int)il->n_insns;
}

int comedi_do_insn(comedi_t *it, comedi_insn *insn)
{
    if (!valid_dev(it))
        return -1;
    if (!insn)
        return fail_errno(EFAULT);
    int r = enter(it);
    if (r < 0)
        return fail_errno(-r);
    struct sb_shm *s = it->shm;
    s->n_single++;
    int err = 0;
    if (take_fault(s, 1, &err) == 0)
        r = -err;
    else
        r = run_insn(it, s, insn, 1);
    if (r < 0) {
        s->n_failed++;
        shm_unlock(s);
        sb_log("insn 0x%x on subdevice %u failed: %s", insn->insn, insn->subdev,
               strerror(-r));
        return fail_errno(-r);
    }
    s->n_insns++;
    shm_unlock(s);
    return (int)(insn->n > SB_MAX_SAMPLES ? SB_MAX_SAMPLES : insn->n);
}

int comedi_data_read(comedi_t *it, unsigned int subd, unsigned int chan,
                     unsigned int range, unsigned int aref, lsampl_t *data)
{
    if (!valid_subd(it, subd))
        return -1;
    comedi_insn insn;
    memset(&insn, 0, sizeof insn);
    insn.insn = INSN_READ;
    insn.n = 1;
    insn.data = data;
    insn.subdev = subd;
    insn.chanspec = CR_PACK(chan, range, aref);
    return comedi_do_insn(it, &insn);
}

int comedi_data_write(comedi_t *it, unsigned int subd, unsigned int chan,
                      unsigned int range, unsigned int aref, lsampl_t data)
{
    if (!valid_chan(it, subd, chan))
        return -1;
    comedi_insn insn;
    memset(&insn, 0, sizeof insn);
    insn.insn = INSN_WRITE;
    insn.n = 1;
    insn.data = &data;
    insn.subdev = subd;
    insn.chanspec = CR_PACK(chan, range, aref);
    return comedi_do_insn(it, &insn);
}

/* ---- comedilib: queries (answered from what comedi_open cached: no board access) ---- */
int comedi_get_n_subdevices(comedi_t *it)
{
    if (!valid_dev(it))
        return -1;
    return SIMBOARD_N_SUBDEV;
}

int comedi_get_subdevice_type(comedi_t *it, unsigned int subdevice)
{
    if (!valid_subd(it, subdevice))
        return -1;
    return SUBDEV[subdevice].type;
}

int comedi_get_n_channels(comedi_t *it, unsigned int subdevice)
{
    if (!valid_subd(it, subdevice))
        return -1;
    return (int)SUBDEV[subdevice].n_chan;
}

lsampl_t comedi_get_maxdata(comedi_t *it, unsigned int subdevice, unsigned int chan)
{
    if (!valid_chan(it, subdevice, chan))
        return 0;
    return SUBDEV[subdevice].maxdata;
}

int comedi_get_n_ranges(comedi_t *it, unsigned int subd, unsigned int chan)
{
    if (!valid_chan(it, subd, chan))
        return -1;
    return (int)SUBDEV[subd].n_range;
}

comedi_range *comedi_get_range(comedi_t *it, unsigned int subdevice, unsigned int chan,
                               unsigned int range)
{
    if (!valid_chan(it, subdevice, chan))
        return NULL;
    if (range >= SUBDEV[subdevice].n_range)
        return NULL;
    return &SUBDEV[subdevice].ranges[range];
}

static _Atomic int sb_oor = COMEDI_OOR_NAN;

enum comedi_oor_behavior comedi_set_global_oor_behavior(enum comedi_oor_behavior behavior)
{
    return (enum comedi_oor_behavior)atomic_exchange(&sb_oor, (int)behavior);
}

double comedi_to_phys(lsampl_t data, comedi_range *rng, lsampl_t maxdata)
{
    if (!rng || !maxdata)
        return NAN;
    if (atomic_load(&sb_oor) == COMEDI_OOR_NAN && (data == 0 || data == maxdata))
        return NAN;
    double x = data;
    x /= maxdata;
    x *= (rng->max - rng->min);
    x += rng->min;
    return x;
}

lsampl_t comedi_from_phys(double data, comedi_range *rng, lsampl_t maxdata)
{
    if (!rng || !maxdata)
        return 0;
    double s = (data - rng->min) / (rng->max - rng->min) * maxdata;
    if (s < 0)
        return 0;
    if (s > maxdata)
        return maxdata;
    return (lsampl_t)floor(s + 0.5);
}

/* every exported comedilib function has the type comedi_abi.h gives it */
#define SB_CHECK_TYPE(name) \
    _Static_assert(_Generic(&name, name##_fn: 1, default: 0), #name " != " #name "_fn")
SB_CHECK_TYPE(comedi_open);
SB_CHECK_TYPE(comedi_close);
SB_CHECK_TYPE(comedi_lock);
SB_CHECK_TYPE(comedi_unlock);
SB_CHECK_TYPE(comedi_do_insnlist);
SB_CHECK_TYPE(comedi_do_insn);
SB_CHECK_TYPE(comedi_data_read);
SB_CHECK_TYPE(comedi_data_write);
SB_CHECK_TYPE(comedi_get_maxdata);
SB_CHECK_TYPE(comedi_get_n_subdevices);
SB_CHECK_TYPE(comedi_get_subdevice_type);
SB_CHECK_TYPE(comedi_get_n_channels);
SB_CHECK_TYPE(comedi_errno);
SB_CHECK_TYPE(comedi_strerror);
SB_CHECK_TYPE(comedi_get_n_ranges);
SB_CHECK_TYPE(comedi_get_range);
SB_CHECK_TYPE(comedi_to_phys);
SB_CHECK_TYPE(comedi_from_phys);
SB_CHECK_TYPE(comedi_set_global_oor_behavior);

/* ---- simboard_*: create, watch, break ----------------------------------------------- */
void simboard_default_params(simboard_params *p)
{
    static const double table1[9] = {0.0619, 0.0149, 0.0185, 0.0131, 0.5076,
                                     0.0083, 0.0007, 0.0188, 0.0087};
    memset(p, 0, sizeof *p);
    memcpy(p->plant.model.theta, table1, sizeof table1);
    p->plant.model.beta = 100.0;
    p->plant.substeps = 10;
    p->plant.counts_per_rev = 1000;
    p->plant.tau_max_nm = 10.0;
    p->amp_gain_a_per_v = NAN;
    p->kt_nm_per_a = NAN;
    p->max_catchup_s = SB_DEFAULT_CATCHUP_S;
    p->ao_channel = 0;
    p->arm_counter = 0;
    p->pend_counter = 1;
    p->arm_sign = 1;
    p->pend_sign = 1;
    p->start = SIMBOARD_START_X0;
    p->virtual_time = 0;
}

static int check_params(const simboard_params *p)
{
    if (p->plant.counts_per_rev < 1) {
        sb_log("init: counts_per_rev must be >= 1 (the encoders' true resolution)");
        return -1;
    }
    if (!isfinite(p->amp_gain_a_per_v) || !isfinite(p->kt_nm_per_a)) {
        sb_log("init: set amp_gain_a_per_v and kt_nm_per_a (finite)");
        return -1;
    }
    if (p->max_catchup_s != p->max_catchup_s || p->max_catchup_s > 1e6)
        return -1; /* NaN or absurd; <= 0 means the default */
    if (p->ao_channel >= SIMBOARD_N_AO || p->arm_counter >= SIMBOARD_N_COUNTERS ||
        p->pend_counter >= SIMBOARD_N_COUNTERS || p->arm_counter == p->pend_counter)
        return -1;
    if ((p->arm_sign != 1 && p->arm_sign != -1) || (p->pend_sign != 1 && p->pend_sign != -1))
        return -1;
    if (p->start != SIMBOARD_START_X0 && p->start != SIMBOARD_START_HANGING)
        return -1;
    if (p->virtual_time < 0 || p->virtual_time > 2)
        return -1;
    if (p->virtual_time == 2 && !(p->virtual_tick_us > 0))
        return -1;
    return 0;
}

int simboard_init(const char *state_path, const simboard_params *p)
{
    if (!state_path || !p)
        return errno = EFAULT, -1;
    if (check_params(p) != 0)
        return errno = EINVAL, -1;
    fr_plant_params pp = p->plant;
    if (p->start == SIMBOARD_START_HANGING) {
        pp.x0[1] = SB_PI;
        pp.x0[2] = pp.x0[3] = 0.0;
    }
    fr_plant plant;
    if (fr_plant_init(&plant, &pp) != FR_OK)
        return errno = EINVAL, -1;

    /* a board already there is detached: its open handles get ENODEV */
    int ofd;
    struct sb_shm *old;
    if (map_board(state_path, &ofd, &old, 1) == 0) {
        if (shm_lock(old) == 0) {
            old->vanished = 1;
            shm_unlock(old);
        }
        unmap_board(ofd, old);
    }

    char tmp[PATH_MAX];
    int n = snprintf(tmp, sizeof tmp, "%s.tmp.%d", state_path, (int)getpid());
    if (n < 0 || (size_t)n >= sizeof tmp)
        return errno = ENAMETOOLONG, -1;
    int fd = open(tmp, O_RDWR | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
    if (fd < 0)
        return -1;
    if (ftruncate(fd, (off_t)sizeof(struct sb_shm)) != 0) {
        int e = errno;
        close(fd);
        unlink(tmp);
        return errno = e, -1;
    }
    void *m = mmap(NULL, sizeof(struct sb_shm), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    if (m == MAP_FAILED) {
        int e = errno;
        close(fd);
        unlink(tmp);
        return errno = e, -1;
    }
    struct sb_shm *s = m;
    memset(s, 0, sizeof *s);
    pthread_mutexattr_t ma;
    pthread_mutexattr_init(&ma);
    pthread_mutexattr_setpshared(&ma, PTHREAD_PROCESS_SHARED);
    pthread_mutexattr_setrobust(&ma, PTHREAD_MUTEX_ROBUST);
    int r = pthread_mutex_init(&s->mutex, &ma);
    pthread_mutexattr_destroy(&ma);
    if (r != 0) {
        unmap_board(fd, s);
        unlink(tmp);
        return errno = r, -1;
    }
    s->params = *p;
    if (!(s->params.max_catchup_s > 0.0))
        s->params.max_catchup_s = SB_DEFAULT_CATCHUP_S;
    s->plant = plant;
    s->last_ns = now_ns();
    s->joint_index[0] = joint_index_of(s, 0);
    s->joint_index[1] = joint_index_of(s, 1);
    for (int g = 0; g < SIMBOARD_N_DIO_GROUPS; g++)
        s->dio_io_bits[g] = 0xffffu; /* s626_auto_attach: io_bits = 0xffff */
    s->fail_insn_index = -1;
    s->size = sizeof(struct sb_shm);
    s->version = SIMBOARD_STATE_VERSION;
    atomic_thread_fence(memory_order_seq_cst);
    s->magic = SB_MAGIC;
    munmap(m, sizeof(struct sb_shm));
    if (rename(tmp, state_path) != 0) {
        int e = errno;
        close(fd);
        unlink(tmp);
        return errno = e, -1;
    }
    close(fd);
    return 0;
}

/* open, lock and catch up a board for a simboard_* call */
static int sb_begin(const char *state_path, int *fd, struct sb_shm **s)
{
    if (!state_path)
        return errno = EFAULT, -1;
    int r = map_board(state_path, fd, s, 0);
    if (r < 0)
        return errno = -r, -1;
    if (shm_lock(*s) != 0) {
        unmap_board(*fd, *s);
        return errno = EIO, -1;
    }
    catch_up(*s);
    return 0;
}

static void sb_end(int fd, struct sb_shm *s)
{
    shm_unlock(s);
    unmap_board(fd, s);
}

int simboard_advance(const char *state_path, double seconds)
{
    if (!(seconds >= 0.0) || !(seconds <= 1e6))
        return errno = EINVAL, -1;
    int fd;
    struct sb_shm *s;
    if (sb_begin(state_path, &fd, &s) != 0)
        return -1;
    integrate(s, seconds);
    sb_end(fd, s);
    return 0;
}

int simboard_read_state(const char *state_path, simboard_state *out)
{
    if (!out)
        return errno = EFAULT, -1;
    int fd;
    struct sb_shm *s;
    if (sb_begin(state_path, &fd, &s) != 0)
        return -1;
    memset(out, 0, sizeof *out);
    out->version = SIMBOARD_STATE_VERSION;
    out->virtual_time = s->params.virtual_time;
    out->sim_time_s = s->plant.t;
    for (int i = 0; i < 4; i++)
        out->x[i] = s->plant.x[i];
    for (int c = 0; c < SIMBOARD_N_AO; c++) {
        out->ao_readback[c] = s->ao_readback[c];
        out->ao_written[c] = s->ao_written[c];
        out->ao_code[c] = s->ao_dacdata[c] + 0x1fff;
        out->ao_volts[c] = dac_volts(s->ao_dacdata[c]);
    }
    out->volts = out->ao_volts[s->params.ao_channel];
    out->tau_cmd_nm = tau_cmd(s);
    out->tau_nm = tau_applied(s);
    memcpy(out->counter, s->counter, sizeof out->counter);
    for (int sd = 0; sd < SIMBOARD_N_SUBDEV; sd++)
        out->lock_pid[sd] = (s->lock_token[sd] != 0 && holder_alive(s, sd)) ? s->lock_pid[sd] : 0;
    memcpy(out->dio_state, s->dio_state, sizeof out->dio_state);
    memcpy(out->dio_io_bits, s->dio_io_bits, sizeof out->dio_io_bits);
    out->n_insnlists = s->n_insnlists;
    out->n_single_insns = s->n_single;
    out->n_insns = s->n_insns;
    out->n_failed = s->n_failed;
    out->n_time_skips = s->n_time_skips;
    out->skipped_s = s->skipped_s;
    out->fail_insn_index = s->fail_insn_index;
    out->fail_every_list = s->fail_every_list;
    out->fail_err = s->fail_insn_index >= 0 ? (s->fail_err > 0 ? s->fail_err : EIO) : 0;
    out->stuck_mask = s->stuck_mask;
    memcpy(out->glitch_counts, s->glitch_counts, sizeof out->glitch_counts);
    out->vanished = s->vanished;
    out->params = s->params;
    sb_end(fd, s);
    return 0;
}

int simboard_inject(const char *state_path, const simboard_fault *f)
{
    if (!f)
        return errno = EFAULT, -1;
    int fd;
    struct sb_shm *s;
    if (sb_begin(state_path, &fd, &s) != 0)
        return -1;
    int ok = 1;
    uint32_t bit = (f->channel >= 0 && f->channel < SIMBOARD_N_COUNTERS)
                       ? 1u << f->channel : 0u;
    switch (f->kind) {
    case SIMBOARD_FAULT_CLEAR:
        s->fail_insn_index = -1;
        s->fail_every_list = 0;
        s->fail_err = 0;
        s->stuck_mask = 0;
        memset(s->glitch_counts, 0, sizeof s->glitch_counts);
        s->glitch_sticky_mask = 0;
        s->vanished = 0;
        break;
    case SIMBOARD_FAULT_INSN_FAIL:
        if (f->insn_index < 0 || f->err < 0 || f->err > 4095) {
            ok = 0;
            break;
        }
        s->fail_insn_index = f->insn_index;
        s->fail_every_list = f->every_list ? 1 : 0;
        s->fail_err = f->err;
        break;
    case SIMBOARD_FAULT_COUNTER_STUCK:
        if (!bit) {
            ok = 0;
            break;
        }
        s->stuck_mask = f->on ? (s->stuck_mask | bit) : (s->stuck_mask & ~bit);
        break;
    case SIMBOARD_FAULT_COUNTER_GLITCH:
        if (!bit) {
            ok = 0;
            break;
        }
        s->glitch_counts[f->channel] = f->counts;
        s->glitch_sticky_mask = f->sticky ? (s->glitch_sticky_mask | bit)
                                          : (s->glitch_sticky_mask & ~bit);
        break;
    case SIMBOARD_FAULT_VANISH:
        s->vanished = f->on ? 1 : 0;
        break;
    default:
        ok = 0;
    }
    sb_end(fd, s);
    return ok ? 0 : (errno = EINVAL, -1);
}

int simboard_set_plant_state(const char *state_path, const double x[4])
{
    if (!x)
        return errno = EFAULT, -1;
    for (int i = 0; i < 4; i++)
        if (!isfinite(x[i]))
            return errno = EINVAL, -1;
    int fd;
    struct sb_shm *s;
    if (sb_begin(state_path, &fd, &s) != 0)
        return -1;
    for (int i = 0; i < 4; i++)
        s->plant.x[i] = x[i];
    update_counters(s);
    sb_end(fd, s);
    return 0;
}

int simboard_set_virtual_time(const char *state_path, int on)
{
    int fd;
    struct sb_shm *s;
    if (sb_begin(state_path, &fd, &s) != 0)
        return -1;
    if (s->params.virtual_time && !on)
        s->last_ns = now_ns();
    s->params.virtual_time = on ? 1 : 0;
    sb_end(fd, s);
    return 0;
}

uint32_t simboard_abi(uint64_t sizes[4])
{
    if (sizes) {
        sizes[0] = sizeof(simboard_params);
        sizes[1] = sizeof(simboard_state);
        sizes[2] = sizeof(simboard_fault);
        sizes[3] = sizeof(fr_plant_params);
    }
    return SIMBOARD_STATE_VERSION;
}
