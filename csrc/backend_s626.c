/* backend_s626.c -- the Sensoray 626 through the kernel's comedi s626
 * driver and comedilib, loaded at run time with dlopen so that the package
 * builds and the sim runs where comedi is absent (docs/sensoray626.md holds
 * the facts this file relies on).
 *
 * I/O per tick (fr_s626_params.combined_io):
 *   1 (default): ONE comedi_do_insnlist per tick, at the end of the tick:
 *      [write the DAC with this tick's torque, read encoder A, read encoder B].
 *      The torque goes out in the tick that computed it (a trip's zero too);
 *      the positions read with it are the next tick's measurement, so they
 *      are one period (less the compute time) old when used.
 *   0: two lists: the encoders at the start of the tick (fresh positions),
 *      the DAC at the end.
 * With the charge pump (fr_s626_params.charge_pump) the write list also
 * toggles one DIO bit, right after the DAC: [DAC, pump, enc A, enc B] and
 * [DAC, pump]; an external circuit enables the amplifier only while it
 * toggles, so a stalled or dead process, or a vanished device, leaves the
 * motor without torque whatever the DAC holds (docs/safety.md).  safe_off
 * sets the pump bit to 0 (after the DAC, and even when the DAC fails).
 * A list that does not return n_insns is a fault: the call returns FR_EIO
 * and the loop trips; the next read reports FR_EIO too.
 *
 * Counters: channels 0A and 1A by default, preloaded (INSN_CONFIG with
 * data[0] = preload, n = 1: the s626 quirk), 24 bits, unwrapped every read.
 * Angles: q = zero + sign * 2 pi * count / counts_per_rev, count relative to
 * the reading at open; q2 optionally wrapped into (-pi, pi].
 * DAC: tau saturated at tau_max_nm first, negated if torque_sign < 0 (a
 * motor wired backwards), then volts = tau / (gain * Kt),
 * code = 8191 + round(volts * 8191 / 10) in [0, 16382]; zero is 8191.     */
#ifndef _GNU_SOURCE
#define _GNU_SOURCE
#endif
#include <dlfcn.h>
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "backend.h"
#include "comedi_abi.h"

#define S626_DAC_ZERO ((unsigned)FR_S626_DAC_ZERO)
#define S626_DAC_MAX 16382u
#define S626_VOLTS 10.0
#define COUNTER_MASK 0xffffffu
#define COUNTER_HALF 0x800000

static const double TWO_PI = 6.28318530717958647692;
static const double PI = 3.14159265358979323846;

typedef struct {
    comedi_open_fn open;
    comedi_close_fn close;
    comedi_lock_fn lock;
    comedi_unlock_fn unlock;
    comedi_do_insnlist_fn do_insnlist;
    comedi_data_write_fn data_write;
    comedi_get_n_subdevices_fn get_n_subdevices;
    comedi_get_subdevice_type_fn get_subdevice_type;
    comedi_get_n_channels_fn get_n_channels;
    comedi_get_maxdata_fn get_maxdata;
    comedi_errno_fn errno_;
    comedi_strerror_fn strerror_;
} comedi_api;

typedef struct {
    fr_backend base; /* first: a fr_backend* is a fr_s626* */
    fr_s626_params p;
    void *dl;
    comedi_api c;
    comedi_t *dev;
    int locked_ao, locked_counter, locked_cp;
    /* the per-tick lists, built once at open (nothing allocates per tick) */
    lsampl_t dac_data, enc_data[2], cp_data;
    comedi_insn insns[4];
    comedi_insnlist combined, reads, write1;
    uint32_t raw_prev[2];
    int64_t count[2];
    double q[2];
    int valid;         /* 0 after a failed list: the positions are unknown */
    uint64_t faults;   /* failed lists */
} fr_s626;

static const fr_backend_ops s626_ops;

static void seterr(char *err, size_t n, const char *fmt, ...)
{
    if (!err || !n)
        return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(err, n, fmt, ap);
    va_end(ap);
}

static const char *cerr(fr_s626 *s)
{
    if (!s->c.errno_ || !s->c.strerror_)
        return "unknown comedi error";
    return s->c.strerror_(s->c.errno_());
}

uint32_t fr_s626_code(const fr_s626_params *p, double tau)
{
    if (!isfinite(tau))
        tau = 0.0;
    if (tau > p->tau_max_nm)
        tau = p->tau_max_nm;
    else if (tau < -p->tau_max_nm)
        tau = -p->tau_max_nm;
    if (p->torque_sign < 0)
        tau = -tau; /* the motor is wired backwards: the polarity flips here */
    double volts = tau / (p->amp_gain_a_per_v * p->kt_nm_per_a);
    if (volts > S626_VOLTS)
        volts = S626_VOLTS;
    else if (volts < -S626_VOLTS)
        volts = -S626_VOLTS;
    long code = (long)S626_DAC_ZERO + lround(volts * S626_DAC_ZERO / S626_VOLTS);
    if (code < 0)
        code = 0;
    if (code > (long)S626_DAC_MAX)
        code = S626_DAC_MAX;
    return (uint32_t)code;
}

double fr_s626_angle(const fr_s626_params *p, int joint, int64_t count)
{
    double q = p->zero_rad[joint] +
               p->enc_sign[joint] * TWO_PI * (double)count / p->counts_per_rev[joint];
    if (joint == 1 && p->wrap_q2) {
        q = fmod(q + PI, TWO_PI); /* into (-pi, pi] */
        if (q <= 0.0)
            q += TWO_PI;
        q -= PI;
    }
    return q;
}

int64_t fr_s626_unwrap(uint32_t raw_prev, uint32_t raw)
{
    return (int64_t)((raw - raw_prev + COUNTER_HALF) & COUNTER_MASK) - COUNTER_HALF;
}

static void take_counts(fr_s626 *s)
{
    for (int j = 0; j < 2; j++) {
        uint32_t raw = s->enc_data[j] & COUNTER_MASK;
        s->count[j] += fr_s626_unwrap(s->raw_prev[j], raw);
        s->raw_prev[j] = raw;
        s->q[j] = fr_s626_angle(&s->p, j, s->count[j]);
    }
}

static int run_list(fr_s626 *s, comedi_insnlist *l)
{
    int ret = s->c.do_insnlist(s->dev, l);
    if (ret != (int)l->n_insns) { /* some instructions may have run */
        s->valid = 0;
        s->faults++;
        return FR_EIO;
    }
    return FR_OK;
}

static int s626_read(fr_backend *b, double q_m[2], double q_true[2])
{
    fr_s626 *s = (fr_s626 *)b;
    q_true[0] = q_true[1] = NAN;
    if (!s->p.combined_io) {
        if (run_list(s, &s->reads) != FR_OK)
            return FR_EIO;
        take_counts(s);
        s->valid = 1;
    }
    if (!s->valid)
        return FR_EIO;
    q_m[0] = s->q[0];
    q_m[1] = s->q[1];
    return FR_OK;
}

static int s626_write(fr_backend *b, double tau)
{
    fr_s626 *s = (fr_s626 *)b;
    s->dac_data = fr_s626_code(&s->p, tau);
    s->cp_data ^= 1u; /* the pump: one edge per tick */
    int rc = run_list(s, s->p.combined_io ? &s->combined : &s->write1);
    if (rc != FR_OK)
        return rc;
    b->last_tau = tau;
    if (s->p.combined_io) {
        take_counts(s);
        s->valid = 1;
    }
    return FR_OK;
}

static int s626_safe_off(fr_backend *b)
{
    fr_s626 *s = (fr_s626 *)b;
    int ret = s->c.data_write(s->dev, s->p.ao_subdev, s->p.ao_channel, 0, 0, S626_DAC_ZERO);
    if (s->p.charge_pump) { /* stop the pump even if the DAC failed */
        s->cp_data = 0;
        s->c.data_write(s->dev, s->p.cp_subdev, s->p.cp_channel, 0, 0, 0);
    }
    if (ret < 0)
        return FR_EIO;
    b->last_tau = 0.0;
    return FR_OK;
}

static void s626_close(fr_backend *b)
{
    fr_s626 *s = (fr_s626 *)b;
    if (s->dev) {
        if (s->locked_ao)
            s->c.unlock(s->dev, s->p.ao_subdev);
        if (s->locked_counter)
            s->c.unlock(s->dev, s->p.counter_subdev);
        if (s->locked_cp)
            s->c.unlock(s->dev, s->p.cp_subdev);
        s->c.close(s->dev);
    }
    if (s->dl)
        dlclose(s->dl);
    free(s);
}

static const fr_backend_ops s626_ops = {
    "s626", FR_BK_TIMED_IO, s626_read, s626_write, s626_safe_off, s626_close, NULL,
};

static int load_api(fr_s626 *s, char *err, size_t n)
{
    s->dl = dlopen(s->p.library, RTLD_NOW | RTLD_LOCAL);
    if (!s->dl) {
        seterr(err, n, "cannot load comedilib '%s' (%s): install it (Debian: apt-get install "
               "libcomedi0) or set backend.s626.library to its path", s->p.library, dlerror());
        return FR_EIO;
    }
#define SYM(field, name)                                                          \
    do {                                                                          \
        *(void **)(&s->c.field) = dlsym(s->dl, name);                             \
        if (!s->c.field) {                                                        \
            seterr(err, n, "'%s' has no %s: is it comedilib?", s->p.library, name); \
            return FR_EIO;                                                        \
        }                                                                         \
    } while (0)
    SYM(open, "comedi_open");
    SYM(close, "comedi_close");
    SYM(lock, "comedi_lock");
    SYM(unlock, "comedi_unlock");
    SYM(do_insnlist, "comedi_do_insnlist");
    SYM(data_write, "comedi_data_write");
    SYM(get_n_subdevices, "comedi_get_n_subdevices");
    SYM(get_subdevice_type, "comedi_get_subdevice_type");
    SYM(get_n_channels, "comedi_get_n_channels");
    SYM(get_maxdata, "comedi_get_maxdata");
    SYM(errno_, "comedi_errno");
    SYM(strerror_, "comedi_strerror");
#undef SYM
    return FR_OK;
}

static int check_params(const fr_s626_params *p, char *err, size_t n)
{
    for (int j = 0; j < 2; j++) {
        if (!(p->counts_per_rev[j] > 0.0) || !isfinite(p->counts_per_rev[j])) {
            seterr(err, n, "counts_per_rev must be > 0");
            return FR_EINVAL;
        }
        if (p->enc_sign[j] != 1 && p->enc_sign[j] != -1) {
            seterr(err, n, "encoder sign must be +1 or -1");
            return FR_EINVAL;
        }
        if (!isfinite(p->zero_rad[j])) {
            seterr(err, n, "zero offset must be finite");
            return FR_EINVAL;
        }
    }
    if (!(p->amp_gain_a_per_v > 0.0) || !(p->kt_nm_per_a > 0.0) || !(p->tau_max_nm > 0.0) ||
        !isfinite(p->amp_gain_a_per_v) || !isfinite(p->kt_nm_per_a) || !isfinite(p->tau_max_nm)) {
        seterr(err, n, "amplifier gain, torque constant and tau_max must be finite and > 0");
        return FR_EINVAL;
    }
    if (p->preload > COUNTER_MASK) {
        seterr(err, n, "the counter preload must fit in 24 bits");
        return FR_EINVAL;
    }
    return FR_OK;
}

static int expect_subdev(fr_s626 *s, unsigned subdev, int type, unsigned chan, char *err,
                         size_t n)
{
    int nsub = s->c.get_n_subdevices(s->dev);
    if ((int)subdev >= nsub || s->c.get_subdevice_type(s->dev, subdev) != type ||
        (int)chan >= s->c.get_n_channels(s->dev, subdev)) {
        seterr(err, n, "%s has no %s channel %u on subdevice %u: is it a Sensoray 626 "
               "(driver s626)?", s->p.device,
               type == COMEDI_SUBD_AO ? "analog output"
                                      : type == COMEDI_SUBD_DIO ? "digital I/O" : "counter",
               chan, subdev);
        return FR_EINVAL;
    }
    return FR_OK;
}

int fr_s626_open(const fr_s626_params *p, fr_backend **out, char *err, size_t errlen)
{
    if (check_params(p, err, errlen) != FR_OK)
        return FR_EINVAL;
    fr_s626 *s = calloc(1, sizeof *s);
    if (!s)
        return FR_ENOMEM;
    s->base.ops = &s626_ops;
    s->base.samples_at_write = p->combined_io != 0;
    s->base.virtual_time = p->virtual_time != 0;
    s->p = *p;
    s->p.device[sizeof s->p.device - 1] = '\0';
    s->p.library[sizeof s->p.library - 1] = '\0';
    int rc = load_api(s, err, errlen);
    if (rc != FR_OK)
        goto fail;
    s->dev = s->c.open(s->p.device);
    if (!s->dev) {
        seterr(err, errlen, "cannot open %s (%s): check that the s626 kernel module is loaded "
               "(modprobe s626), that the device node exists, and that this user is in the "
               "group iocard", s->p.device, cerr(s));
        rc = FR_EIO;
        goto fail;
    }
    if ((rc = expect_subdev(s, p->ao_subdev, COMEDI_SUBD_AO, p->ao_channel, err, errlen)) ||
        (rc = expect_subdev(s, p->counter_subdev, COMEDI_SUBD_COUNTER, p->enc_channel[0], err,
                            errlen)) ||
        (rc = expect_subdev(s, p->counter_subdev, COMEDI_SUBD_COUNTER, p->enc_channel[1], err,
                            errlen)) ||
        (p->charge_pump &&
         (rc = expect_subdev(s, p->cp_subdev, COMEDI_SUBD_DIO, p->cp_channel, err, errlen))))
        goto fail;
    if (s->c.get_maxdata(s->dev, p->ao_subdev, p->ao_channel) < S626_DAC_MAX) {
        seterr(err, errlen, "%s: the analog output's maxdata is below %u: not an s626 DAC",
               s->p.device, S626_DAC_MAX);
        rc = FR_EINVAL;
        goto fail;
    }
    s->locked_ao = s->c.lock(s->dev, p->ao_subdev) >= 0;
    s->locked_counter = s->locked_ao && s->c.lock(s->dev, p->counter_subdev) >= 0;
    s->locked_cp = p->charge_pump && s->locked_counter && s->c.lock(s->dev, p->cp_subdev) >= 0;
    if (!s->locked_ao || !s->locked_counter || (p->charge_pump && !s->locked_cp)) {
        seterr(err, errlen, "cannot lock %s subdevices %u and %u (%s): another process uses the "
               "board (is a furuta-rt daemon running?)", s->p.device, p->ao_subdev,
               p->counter_subdev, cerr(s));
        rc = FR_EIO;
        goto fail;
    }
    /* the pump's bit an output, at 0 (the amplifier stays disabled) */
    if (p->charge_pump) {
        lsampl_t d[2] = {INSN_CONFIG_DIO_OUTPUT, 0};
        comedi_insn cfg = {INSN_CONFIG, 1, d, p->cp_subdev, CR_PACK(p->cp_channel, 0, 0),
                           {0, 0, 0}};
        comedi_insnlist l = {1, &cfg};
        if (s->c.do_insnlist(s->dev, &l) != 1) {
            seterr(err, errlen, "cannot make DIO %u channel %u of %s an output for the charge "
                   "pump (%s)", p->cp_subdev, p->cp_channel, s->p.device, cerr(s));
            rc = FR_EIO;
            goto fail;
        }
    }
    /* zero torque first, then the counters: preload via INSN_CONFIG, n = 1 */
    if (s626_safe_off(&s->base) != FR_OK) {
        seterr(err, errlen, "cannot write zero torque to %s (%s)", s->p.device, cerr(s));
        rc = FR_EIO;
        goto fail;
    }
    for (int j = 0; j < 2; j++) {
        lsampl_t pre = p->preload;
        comedi_insn cfg = {INSN_CONFIG, 1, &pre, p->counter_subdev,
                           CR_PACK(p->enc_channel[j], 0, 0), {0, 0, 0}};
        comedi_insnlist l = {1, &cfg};
        if (s->c.do_insnlist(s->dev, &l) != 1) {
            seterr(err, errlen, "cannot preload counter %u of %s (%s)", p->enc_channel[j],
                   s->p.device, cerr(s));
            rc = FR_EIO;
            goto fail;
        }
    }
    /* the lists, built once: [DAC, (pump,) enc A, enc B]; the reads alone;
     * the DAC (and the pump) */
    unsigned nw = p->charge_pump ? 2u : 1u;
    s->insns[0] = (comedi_insn){INSN_WRITE, 1, &s->dac_data, p->ao_subdev,
                                CR_PACK(p->ao_channel, 0, 0), {0, 0, 0}};
    if (p->charge_pump)
        s->insns[1] = (comedi_insn){INSN_WRITE, 1, &s->cp_data, p->cp_subdev,
                                    CR_PACK(p->cp_channel, 0, 0), {0, 0, 0}};
    for (int j = 0; j < 2; j++)
        s->insns[nw + j] = (comedi_insn){INSN_READ, 1, &s->enc_data[j], p->counter_subdev,
                                         CR_PACK(p->enc_channel[j], 0, 0), {0, 0, 0}};
    s->combined = (comedi_insnlist){nw + 2, &s->insns[0]};
    s->reads = (comedi_insnlist){2, &s->insns[nw]};
    s->write1 = (comedi_insnlist){nw, &s->insns[0]};
    if (run_list(s, &s->reads) != FR_OK) {
        seterr(err, errlen, "cannot read the encoders of %s (%s)", s->p.device, cerr(s));
        rc = FR_EIO;
        goto fail;
    }
    for (int j = 0; j < 2; j++) {
        s->raw_prev[j] = s->enc_data[j] & COUNTER_MASK; /* count 0 is here */
        s->count[j] = 0;
        s->q[j] = fr_s626_angle(&s->p, j, 0);
    }
    s->valid = 1;
    s->faults = 0;
    *out = &s->base;
    return FR_OK;
fail:
    s626_close(&s->base);
    return rc;
}

static fr_s626 *as_s626(const fr_backend *b)
{
    return (b && b->ops == &s626_ops) ? (fr_s626 *)b : NULL;
}

int fr_s626_counts(const fr_backend *b, int64_t counts[2], uint32_t raw[2])
{
    const fr_s626 *s = as_s626(b);
    if (!s)
        return FR_EINVAL;
    for (int j = 0; j < 2; j++) {
        counts[j] = s->count[j];
        raw[j] = s->raw_prev[j];
    }
    return FR_OK;
}

uint64_t fr_s626_faults(const fr_backend *b)
{
    const fr_s626 *s = as_s626(b);
    return s ? s->faults : 0;
}

int fr_s626_describe(fr_backend *b, char *buf, size_t n)
{
    fr_s626 *s = as_s626(b);
    if (!s || !n)
        return FR_EINVAL;
    static const char *const types[] = {"unused", "AI", "AO", "DI", "DO", "DIO", "COUNTER",
                                        "TIMER", "MEMORY", "CALIB", "PROC", "SERIAL", "PWM"};
    size_t used = 0;
    int nsub = s->c.get_n_subdevices(s->dev);
    used += (size_t)snprintf(buf + used, n - used, "%s: %d subdevices\n", s->p.device, nsub);
    for (int i = 0; i < nsub && used < n; i++) {
        int t = s->c.get_subdevice_type(s->dev, (unsigned)i);
        const char *tn = (t >= 0 && t <= 12) ? types[t] : "?";
        used += (size_t)snprintf(buf + used, n - used, "  %d %-8s %2d channels, maxdata 0x%x\n", i,
                                 tn, s->c.get_n_channels(s->dev, (unsigned)i),
                                 s->c.get_maxdata(s->dev, (unsigned)i, 0));
    }
    return FR_OK;
}

int fr_s626_poll(fr_backend *b, double q[2])
{
    fr_s626 *s = as_s626(b);
    if (!s)
        return FR_EINVAL;
    if (run_list(s, &s->reads) != FR_OK)
        return FR_EIO;
    take_counts(s);
    s->valid = 1;
    q[0] = s->q[0];
    q[1] = s->q[1];
    return FR_OK;
}
