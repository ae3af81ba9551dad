/* comedilib.c -- comedilib's side of the simulated board: the comedi_*
 * functions a backend dlsym()s from "libcomedi.so.0".
 *
 * Like comedilib's thin wrappers (lib/comedi.c, lib/data.c, lib/get.c,
 * lib/range.c, lib/error.c) they validate the handle, subdevice and channel,
 * keep the process-global error (comedi_errno, COMEDILIB_LOGLEVEL) and hand
 * every instruction to the "kernel" (s626_driver.c) under the board's mutex,
 * the plant first brought to now (board.c).  Queries are answered from the
 * board's fixed layout without touching the board.  The layers are described
 * in simboard_internal.h, the board's behaviour in simboard.h. */
#include "simboard_internal.h"

#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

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

SB_HIDDEN void sb_log(const char *fmt, ...)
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
    if (chan >= sb_subdev[subd].n_chan)
        return fail_lib(COMEDILIB_BADCHAN), 0;
    return 1;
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
    int r = sb_map_board(path, &fd, &s, 0);
    if (r < 0) {
        /* no state file: the board is not there (the driver is not attached) */
        fail_errno(r == -ENOENT ? ENODEV : -r);
        if (r == -ENOENT)
            sb_log("%s: no simulated board (create it with simboard_init)", path);
        return NULL;
    }
    comedi_t *it = calloc(1, sizeof *it);
    if (!it) {
        sb_unmap_board(fd, s);
        fail_errno(ENOMEM);
        return NULL;
    }
    if (sb_shm_lock(s) != 0) {
        free(it);
        sb_unmap_board(fd, s);
        fail_errno(EIO);
        return NULL;
    }
    int gone = s->vanished;
    if (!gone)
        it->token = ++s->next_token;
    sb_shm_unlock(s);
    if (gone) {
        sb_log("%s: the device has vanished", path);
        free(it);
        sb_unmap_board(fd, s);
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
    if (sb_shm_lock(s) == 0) {
        for (int sd = 0; sd < SIMBOARD_N_SUBDEV; sd++)
            if (s->lock_token[sd] == it->token)
                sb_clear_lock(s, sd);
        sb_shm_unlock(s);
    }
    it->magic = 0;
    sb_unmap_board(it->fd, s);
    free(it);
    return 0;
}

/* lock the board for a call that reaches it; -errno or 0 (locked) */
static int enter(comedi_t *it)
{
    struct sb_shm *s = it->shm;
    if (sb_shm_lock(s) != 0)
        return -EIO;
    sb_catch_up(s);
    if (s->vanished) {
        sb_shm_unlock(s);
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
               (s->lock_token[subdevice] == it->token || sb_holder_alive(s, (int)subdevice))) {
        r = -EBUSY;
    } else {
        int zombie;
        s->lock_token[subdevice] = it->token;
        s->lock_pid[subdevice] = (int32_t)getpid();
        s->lock_start[subdevice] = sb_proc_start_time(getpid(), &zombie);
    }
    sb_shm_unlock(s);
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
        r = sb_lock_check(it, s, (int)subdevice);
    if (r == 0 && subdevice < SIMBOARD_N_SUBDEV && s->lock_token[subdevice] == it->token)
        sb_clear_lock(s, (int)subdevice);
    sb_shm_unlock(s);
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
                sb_subdev[il->insns[k].subdev].type == COMEDI_SUBD_COUNTER) {
                sb_integrate(s, 1e-6 * s->params.virtual_tick_us);
                break;
            }
        }
    }
    int err = 0;
    int fault_at = sb_take_fault(s, il->n_insns, &err);
    unsigned i;
    for (i = 0; i < il->n_insns; i++) {
        if ((int)i == fault_at) {
            r = -err;
            break;
        }
        r = sb_run_insn(it, s, &il->insns[i], 0);
        if (r < 0)
            break;
        s->n_insns++;
    }
    if (r < 0) {
        s->n_failed++;
        sb_shm_unlock(s);
        sb_log("insnlist: instruction %u of %u failed: %s", i, il->n_insns, strerror(-r));
        return fail_errno(-r);
    }
    sb_shm_unlock(s);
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
    if (sb_take_fault(s, 1, &err) == 0)
        r = -err;
    else
        r = sb_run_insn(it, s, insn, 1);
    if (r < 0) {
        s->n_failed++;
        sb_shm_unlock(s);
        sb_log("insn 0x%x on subdevice %u failed: %s", insn->insn, insn->subdev,
               strerror(-r));
        return fail_errno(-r);
    }
    s->n_insns++;
    sb_shm_unlock(s);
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
    return sb_subdev[subdevice].type;
}

int comedi_get_n_channels(comedi_t *it, unsigned int subdevice)
{
    if (!valid_subd(it, subdevice))
        return -1;
    return (int)sb_subdev[subdevice].n_chan;
}

lsampl_t comedi_get_maxdata(comedi_t *it, unsigned int subdevice, unsigned int chan)
{
    if (!valid_chan(it, subdevice, chan))
        return 0;
    return sb_subdev[subdevice].maxdata;
}

int comedi_get_n_ranges(comedi_t *it, unsigned int subd, unsigned int chan)
{
    if (!valid_chan(it, subd, chan))
        return -1;
    return (int)sb_subdev[subd].n_range;
}

comedi_range *comedi_get_range(comedi_t *it, unsigned int subdevice, unsigned int chan,
                               unsigned int range)
{
    if (!valid_chan(it, subdevice, chan))
        return NULL;
    if (range >= sb_subdev[subdevice].n_range)
        return NULL;
    return &sb_subdev[subdevice].ranges[range];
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
