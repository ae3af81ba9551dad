/* board.c -- the simulated board itself: its state file, the plant behind
 * it, the holders of its subdevice locks, and the simboard_* functions that
 * create, watch and break it.
 *
 * The board is a struct sb_shm in a file mapped MAP_SHARED by every process
 * that opens it, guarded by a robust process-shared mutex (the device mutex
 * under which the kernel runs every ioctl).  Every call that reaches the
 * board first integrates the plant (plant.c) from its last update to now
 * with the DAC torque held, and moves the encoder counters with the joints.
 * A subdevice lock records its holder (an open-file token, the pid and the
 * pid's start time) so that a lock left by a dead process is not honoured.
 * The layers are described in simboard_internal.h, the board's behaviour in
 * simboard.h. */
#include "simboard_internal.h"

#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

static const double SB_PI = 3.14159265358979323846;

/* ---- the plant behind the outputs and encoders ------------------------------------ */
static double dac_volts(int32_t dacdata)
{
    return dacdata * 10.0 / 8191.0;
}

static double tau_cmd(const struct sb_shm *s)
{
    return dac_volts(s->ao_dacdata[s->params.ao_channel]) *
           s->params.amp_gain_a_per_v * s->params.kt_nm_per_a;
}

/* the amplifier is gated by an enable input (a charge pump) */
static int amp_gated(const struct sb_shm *s)
{
    return s->params.enable_subdev >= 0;
}

/* plant time at which the enable drops (-inf: off, no edge yet) */
static double enable_until(const struct sb_shm *s)
{
    return s->enable_seen ? s->enable_edge_t + s->params.enable_drop_s : -INFINITY;
}

static int amp_enabled(const struct sb_shm *s)
{
    return !amp_gated(s) || s->plant.t < enable_until(s);
}

void sb_dio_changed(struct sb_shm *s, int g, uint32_t before)
{
    if (!amp_gated(s) || s->params.enable_subdev != SD_DIO0 + g)
        return;
    uint32_t bit = 1u << s->params.enable_channel;
    if ((before ^ s->dio_state[g]) & bit) {
        s->enable_edge_t = s->plant.t;
        s->enable_seen = 1;
    }
}

static double tau_applied(const struct sb_shm *s)
{
    if (!amp_enabled(s))
        return 0.0;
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

/* the hand's hold: held joints where they are held, at rest */
static void apply_hold(struct sb_shm *s)
{
    for (int j = 0; j < 2; j++)
        if (s->hold_mask & (1u << j)) {
            s->plant.x[j] = s->hold_q[j];
            s->plant.x[j + 2] = 0.0;
        }
}

/* integrate `seconds` with the DAC torque held, 1 ms steps and a remainder */
void sb_integrate(struct sb_shm *s, double seconds)
{
    double tau = tau_cmd(s); /* fr_plant_step saturates it */
    double rem = seconds;
    while (rem > 1e-12) {
        double h = rem > SB_STEP_S ? SB_STEP_S : rem;
        double u = tau;
        if (amp_gated(s)) { /* the enable drops at t_drop: step to it, then 0 */
            double left = enable_until(s) - s->plant.t;
            if (left < 1e-9)
                u = 0.0;
            else if (h > left)
                h = left;
        }
        double push_left = s->push_until_t - s->plant.t;
        int pushing = push_left >= 1e-9;
        if (pushing && h > push_left)
            h = push_left; /* the push ends on a step boundary */
        s->plant.dist_tau[0] = pushing ? s->push_tau[0] : 0.0;
        s->plant.dist_tau[1] = pushing ? s->push_tau[1] : 0.0;
        fr_plant_step(&s->plant, u, h);
        apply_hold(s);
        rem -= h;
    }
    update_counters(s);
}

/* bring the plant to now (real time only) */
void sb_catch_up(struct sb_shm *s)
{
    if (s->params.virtual_time)
        return;
    int64_t now = sb_now_ns();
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
    sb_integrate(s, secs);
    s->last_ns = now;
}

/* ---- lock holders ------------------------------------------------------------------ */
/* start time (field 22 of /proc/PID/stat) and zombie state; 0 if unknown */
uint64_t sb_proc_start_time(pid_t pid, int *zombie)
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

int sb_holder_alive(const struct sb_shm *s, int sd)
{
    pid_t pid = s->lock_pid[sd];
    if (pid <= 0)
        return 0;
    if (kill(pid, 0) != 0 && errno == ESRCH)
        return 0;
    int zombie;
    uint64_t st = sb_proc_start_time(pid, &zombie);
    if (zombie)
        return 0;
    if (st != 0 && s->lock_start[sd] != 0 && st != s->lock_start[sd])
        return 0; /* the pid was reused */
    return 1;
}

void sb_clear_lock(struct sb_shm *s, int sd)
{
    s->lock_token[sd] = 0;
    s->lock_pid[sd] = 0;
    s->lock_start[sd] = 0;
}

/* 0, or -EACCES if another live open holds the subdevice's lock */
int sb_lock_check(const comedi_t *h, struct sb_shm *s, int sd)
{
    if (s->lock_token[sd] == 0 || s->lock_token[sd] == h->token)
        return 0;
    if (sb_holder_alive(s, sd))
        return -EACCES;
    sb_clear_lock(s, sd);
    return 0;
}

/* ---- opening state files ---------------------------------------------------------------- */
int sb_map_board(const char *path, int *fd_out, struct sb_shm **out, int quiet)
{
    int fd = open(path, O_RDWR | O_CLOEXEC | O_NOFOLLOW);
    if (fd < 0) {
        int e = errno;
        if (e == ELOOP)
            e = ENODEV; /* a symlink is not a board */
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
    /* a board someone else made, or anyone may write (and truncate under a
     * mapping: SIGBUS), is not ours: as a device node of another owner */
    if (!S_ISREG(st.st_mode) || (st.st_mode & S_IWOTH) ||
        (st.st_uid != geteuid() && st.st_uid != 0)) {
        if (!quiet)
            sb_log("%s: belongs to uid %u (mode %04o): not a board of this user or root, or "
                   "writable by others; remove it or run simboard_init", path,
                   (unsigned)st.st_uid, (unsigned)(st.st_mode & 07777));
        close(fd);
        return -EACCES;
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

void sb_unmap_board(int fd, struct sb_shm *s)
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
    p->enable_subdev = -1;
    p->enable_channel = 0;
    p->enable_drop_s = 0.02;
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
    if (p->enable_subdev != -1 &&
        (p->enable_subdev < SD_DIO0 || p->enable_subdev >= SD_DIO0 + SIMBOARD_N_DIO_GROUPS ||
         p->enable_channel >= 16 || !(p->enable_drop_s > 0.0) || !(p->enable_drop_s <= 60.0)))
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
    if (sb_map_board(state_path, &ofd, &old, 1) == 0) {
        if (sb_shm_lock(old) == 0) {
            old->vanished = 1;
            sb_shm_unlock(old);
        }
        sb_unmap_board(ofd, old);
    }

    /* a new file of a name nobody can have planted (mkostemp: O_EXCL, a
     * random suffix, so no symlink is ever followed), 0660, renamed over
     * the path (rename replaces a symlink there, never its target) */
    char tmp[PATH_MAX];
    int n = snprintf(tmp, sizeof tmp, "%s.tmp.XXXXXX", state_path);
    if (n < 0 || (size_t)n >= sizeof tmp)
        return errno = ENAMETOOLONG, -1;
    int fd = mkostemp(tmp, O_CLOEXEC);
    if (fd < 0)
        return -1;
    if (fchmod(fd, 0660) != 0) {
        int e = errno;
        close(fd);
        unlink(tmp);
        return errno = e, -1;
    }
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
        sb_unmap_board(fd, s);
        unlink(tmp);
        return errno = r, -1;
    }
    s->params = *p;
    if (!(s->params.max_catchup_s > 0.0))
        s->params.max_catchup_s = SB_DEFAULT_CATCHUP_S;
    s->plant = plant;
    s->last_ns = sb_now_ns();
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
    int r = sb_map_board(state_path, fd, s, 0);
    if (r < 0)
        return errno = -r, -1;
    if (sb_shm_lock(*s) != 0) {
        sb_unmap_board(*fd, *s);
        return errno = EIO, -1;
    }
    sb_catch_up(*s);
    return 0;
}

static void sb_end(int fd, struct sb_shm *s)
{
    sb_shm_unlock(s);
    sb_unmap_board(fd, s);
}

int simboard_advance(const char *state_path, double seconds)
{
    if (!(seconds >= 0.0) || !(seconds <= 1e6))
        return errno = EINVAL, -1;
    int fd;
    struct sb_shm *s;
    if (sb_begin(state_path, &fd, &s) != 0)
        return -1;
    sb_integrate(s, seconds);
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
        out->lock_pid[sd] = (s->lock_token[sd] != 0 && sb_holder_alive(s, sd)) ? s->lock_pid[sd] : 0;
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
    out->amp_enabled = amp_enabled(s);
    out->hold_mask = s->hold_mask;
    out->hold_q[0] = s->hold_q[0];
    out->hold_q[1] = s->hold_q[1];
    double push_left = s->push_until_t - s->plant.t;
    for (int j = 0; j < 2; j++)
        out->push_tau[j] = push_left >= 1e-9 ? s->push_tau[j] : 0.0;
    out->push_left_s = push_left >= 1e-9 ? push_left : 0.0;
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

int simboard_push(const char *state_path, double tau_arm, double tau_pend, double seconds)
{
    if (!isfinite(tau_arm) || !isfinite(tau_pend) || fabs(tau_arm) > 10.0 ||
        fabs(tau_pend) > 10.0 || !(seconds > 0.0 && seconds <= 10.0))
        return errno = EINVAL, -1;
    int fd;
    struct sb_shm *s;
    if (sb_begin(state_path, &fd, &s) != 0)
        return -1;
    s->push_tau[0] = tau_arm;
    s->push_tau[1] = tau_pend;
    s->push_until_t = s->plant.t + seconds;
    sb_end(fd, s);
    return 0;
}

int simboard_hold(const char *state_path, uint32_t mask, const double q[2])
{
    if (mask > 3u || (mask && !q))
        return errno = EINVAL, -1;
    for (int j = 0; j < 2; j++)
        if ((mask & (1u << j)) && !isfinite(q[j]))
            return errno = EINVAL, -1;
    int fd;
    struct sb_shm *s;
    if (sb_begin(state_path, &fd, &s) != 0)
        return -1;
    s->hold_mask = mask;
    for (int j = 0; j < 2; j++)
        s->hold_q[j] = (mask & (1u << j)) ? q[j] : 0.0;
    apply_hold(s);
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
        s->last_ns = sb_now_ns();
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
