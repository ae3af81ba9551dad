/* s626_driver.c -- the "kernel" side of the simulated board: the comedi
 * core's instruction path and the s626 driver's subdevices.
 *
 * sb_run_insn copies one instruction in and out as do_insnlist_ioctl and
 * do_insn_ioctl do; parse_insn and check_config_length make the comedi
 * core's checks (drivers/comedi/comedi_fops.c: parse_insn,
 * check_insn_config_length), including the subdevice locks, before the
 * per-subdevice functions of the s626 driver (drivers/comedi/drivers/s626.c)
 * act on the board.  Every function here runs with the board's mutex held
 * (the device mutex under which the kernel runs every ioctl) and returns
 * -errno on failure; comedilib.c turns that into comedilib's convention.
 * The layers are described in simboard_internal.h, the board's behaviour in
 * simboard.h. */
#include "simboard_internal.h"

#include <string.h>
#include <sys/time.h>

/* ---- the board's fixed layout (s626_auto_attach) ----------------------------------- */
static comedi_range RANGE_AI[2] = {{-10.0, 10.0, UNIT_volt}, {-5.0, 5.0, UNIT_volt}};
static comedi_range RANGE_AO[1] = {{-10.0, 10.0, UNIT_volt}};
static comedi_range RANGE_DIGITAL[1] = {{0.0, 1.0, UNIT_volt}};
static comedi_range RANGE_UNKNOWN[1] = {{0.0, 1.0, UNIT_none}};

const struct sb_subdev_desc sb_subdev[SIMBOARD_N_SUBDEV] = {
    {COMEDI_SUBD_AI, 16, 0x3fff, 2, RANGE_AI},
    {COMEDI_SUBD_AO, SIMBOARD_N_AO, 0x3fff, 1, RANGE_AO},
    {COMEDI_SUBD_DIO, 16, 1, 1, RANGE_DIGITAL},
    {COMEDI_SUBD_DIO, 16, 1, 1, RANGE_DIGITAL},
    {COMEDI_SUBD_DIO, 16, 1, 1, RANGE_DIGITAL},
    {COMEDI_SUBD_COUNTER, SIMBOARD_N_COUNTERS, 0xffffff, 1, RANGE_UNKNOWN},
};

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

static int do_dio_insn(struct sb_shm *s, int g, comedi_insn *insn, lsampl_t *data)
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

/* a DIO instruction; an edge on the amplifier-enable input is seen by the board */
static int do_dio(struct sb_shm *s, int g, comedi_insn *insn, lsampl_t *data)
{
    uint32_t before = s->dio_state[g];
    int r = do_dio_insn(s, g, insn, data);
    sb_dio_changed(s, g, before);
    return r;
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
    int r = sb_lock_check(h, s, sd);
    if (r < 0)
        return r;
    if (CR_CHAN(insn->chanspec) >= sb_subdev[sd].n_chan ||
        CR_RANGE(insn->chanspec) >= sb_subdev[sd].n_range)
        return -EINVAL;
    switch (insn->insn) {
    case INSN_READ:
        break;
    case INSN_WRITE:
        for (unsigned i = 0; i < insn->n; i++)
            if (data[i] > sb_subdev[sd].maxdata)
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
    switch (sb_subdev[sd].type) {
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
int sb_run_insn(const comedi_t *h, struct sb_shm *s, const comedi_insn *user, int clamp_n)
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
int sb_take_fault(struct sb_shm *s, unsigned n, int *err)
{
    if (s->fail_insn_index < 0 || (unsigned)s->fail_insn_index >= n)
        return -1;
    int k = s->fail_insn_index;
    *err = s->fail_err > 0 ? s->fail_err : EIO;
    if (!s->fail_every_list)
        s->fail_insn_index = -1;
    return k;
}
