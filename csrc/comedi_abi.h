/*
 * comedi_abi.h -- the subset of the comedilib ABI that furuta-rt uses.
 *
 * Written from docs/sensoray626.md and checked against comedilib's
 * own headers (include/comedi.h and include/comedilib.h of
 * Linux-Comedi/comedilib; lib/comedi.c, lib/data.c, lib/get.c, lib/error.c,
 * lib/range.c for the return conventions).  Every struct layout and constant
 * here is the real one, so the same code can call the real libcomedi.so.0
 * (soname of Debian's libcomedi0) or the simulated board (csrc/simboard/),
 * both through dlopen()/dlsym().
 *
 * Neither <comedi.h> nor <comedilib.h> may be included next to this file:
 * it defines the same names.  It declares no functions unless
 * COMEDI_ABI_DECLARE_FUNCTIONS is defined (the simulated board does, to
 * implement them); a backend uses the *_fn pointer typedefs with dlsym().
 *
 * Return conventions of comedilib (all checked in its sources):
 *   comedi_open            NULL on error
 *   comedi_close           0
 *   comedi_lock/unlock     0, or -1 (the kernel's error in comedi_errno():
 *                          EBUSY if the subdevice is locked already --
 *                          even by the caller --, EACCES for unlocking
 *                          another file's lock)
 *   comedi_do_insnlist     the number of instructions, or -1 if ANY failed
 *                          (the earlier ones ran; their effects stay)
 *   comedi_do_insn         insn->n, or -1
 *   comedi_data_read/write 1, or -1
 *   comedi_get_maxdata     0 on a bad subdevice/channel
 *   comedi_get_n_*, comedi_get_subdevice_type   -1 on error
 *   comedi_errno           the process-global error of the last failed call
 *                          (not thread-local); kernel errors are errno
 *                          values, comedilib's own are COMEDILIB_* below
 *   comedi_strerror        a static string (char *, not const)
 */
#ifndef FURUTA_COMEDI_ABI_H
#define FURUTA_COMEDI_ABI_H

/* ---- types ----------------------------------------------------------------- */
typedef struct comedi_t_struct comedi_t;    /* opaque */
typedef unsigned int lsampl_t;
typedef unsigned short sampl_t;

/* ---- channel specifiers ------------------------------------------------------ */
#define CR_PACK(chan, rng, aref) \
    ((((aref) & 0x3) << 24) | (((rng) & 0xff) << 16) | (chan))
#define CR_CHAN(a) ((a) & 0xffff)
#define CR_RANGE(a) (((a) >> 16) & 0xff)
#define CR_AREF(a) (((a) >> 24) & 0x03)

#define AREF_GROUND 0x00
#define AREF_COMMON 0x01
#define AREF_DIFF 0x02
#define AREF_OTHER 0x03

/* ---- instructions ------------------------------------------------------------ */
#define INSN_MASK_WRITE 0x8000000
#define INSN_MASK_READ 0x4000000
#define INSN_MASK_SPECIAL 0x2000000

#define INSN_READ (0 | INSN_MASK_READ)                                  /* 0x4000000 */
#define INSN_WRITE (1 | INSN_MASK_WRITE)                                /* 0x8000001 */
#define INSN_BITS (2 | INSN_MASK_READ | INSN_MASK_WRITE)                /* 0xc000002 */
#define INSN_CONFIG (3 | INSN_MASK_READ | INSN_MASK_WRITE)              /* 0xc000003 */
#define INSN_GTOD (4 | INSN_MASK_READ | INSN_MASK_SPECIAL)              /* 0x6000004 */
#define INSN_WAIT (5 | INSN_MASK_WRITE | INSN_MASK_SPECIAL)             /* 0xa000005 */
#define INSN_INTTRIG (6 | INSN_MASK_WRITE | INSN_MASK_SPECIAL)          /* 0xa000006 */

/* a few configuration ids (data[0] of INSN_CONFIG, comedi.h
 * enum configuration_ids); the s626 counter subdevice does NOT follow this
 * convention: there data[0] is the preload value. */
#define INSN_CONFIG_DIO_INPUT 0
#define INSN_CONFIG_DIO_OUTPUT 1
#define INSN_CONFIG_DIO_QUERY 28
#define COMEDI_INPUT 0
#define COMEDI_OUTPUT 1

/* ---- subdevice types (comedi.h enum comedi_subdevice_type) -------------------- */
#define COMEDI_SUBD_UNUSED 0
#define COMEDI_SUBD_AI 1
#define COMEDI_SUBD_AO 2
#define COMEDI_SUBD_DI 3
#define COMEDI_SUBD_DO 4
#define COMEDI_SUBD_DIO 5
#define COMEDI_SUBD_COUNTER 6
#define COMEDI_SUBD_TIMER 7
#define COMEDI_SUBD_MEMORY 8
#define COMEDI_SUBD_CALIB 9
#define COMEDI_SUBD_PROC 10
#define COMEDI_SUBD_SERIAL 11
#define COMEDI_SUBD_PWM 12

/* ---- units and ranges --------------------------------------------------------- */
#define UNIT_volt 0
#define UNIT_mA 1
#define UNIT_none 2

typedef struct {
    double min;
    double max;
    unsigned int unit;
} comedi_range;

enum comedi_oor_behavior {
    COMEDI_OOR_NUMBER = 0,
    COMEDI_OOR_NAN            /* comedilib's default */
};

/* ---- comedilib's own error numbers (lib/libinternal.h, lib/error.c) ----------
 * comedi_strerror() knows 0x1000..0x1008; anything else goes to strerror(). */
#define COMEDILIB_NOERROR 0x1000
#define COMEDILIB_UNKNOWN 0x1001
#define COMEDILIB_BADDEV 0x1002
#define COMEDILIB_BADSUBD 0x1003
#define COMEDILIB_BADCHAN 0x1004

/* ---- instruction structs (comedi.h) --------------------------------------------
 * On LP64: comedi_insn is 40 bytes (data at 8, subdev at 16, chanspec at 20),
 * comedi_insnlist 16 bytes (insns at 8).                                    */
typedef struct comedi_insn_struct {
    unsigned int insn;
    unsigned int n;
    lsampl_t *data;
    unsigned int subdev;
    unsigned int chanspec;
    unsigned int unused[3];
} comedi_insn;

typedef struct comedi_insnlist_struct {
    unsigned int n_insns;
    comedi_insn *insns;
} comedi_insnlist;

#if defined(__LP64__) && defined(__STDC_VERSION__) && __STDC_VERSION__ >= 201112L
#include <stddef.h>
_Static_assert(sizeof(comedi_insn) == 40, "comedi_insn layout");
_Static_assert(offsetof(comedi_insn, data) == 8, "comedi_insn.data");
_Static_assert(offsetof(comedi_insn, subdev) == 16, "comedi_insn.subdev");
_Static_assert(offsetof(comedi_insn, chanspec) == 20, "comedi_insn.chanspec");
_Static_assert(sizeof(comedi_insnlist) == 16, "comedi_insnlist layout");
_Static_assert(offsetof(comedi_insnlist, insns) == 8, "comedi_insnlist.insns");
#endif

/* ---- function-pointer types, one per comedilib function used -------------------
 * (signatures exactly as in comedilib.h)                                       */
typedef comedi_t *(*comedi_open_fn)(const char *fn);
typedef int (*comedi_close_fn)(comedi_t *it);
typedef int (*comedi_lock_fn)(comedi_t *it, unsigned int subdevice);
typedef int (*comedi_unlock_fn)(comedi_t *it, unsigned int subdevice);
typedef int (*comedi_do_insnlist_fn)(comedi_t *it, comedi_insnlist *il);
typedef int (*comedi_do_insn_fn)(comedi_t *it, comedi_insn *insn);
typedef int (*comedi_data_read_fn)(comedi_t *it, unsigned int subd,
                                   unsigned int chan, unsigned int range,
                                   unsigned int aref, lsampl_t *data);
typedef int (*comedi_data_write_fn)(comedi_t *it, unsigned int subd,
                                    unsigned int chan, unsigned int range,
                                    unsigned int aref, lsampl_t data);
typedef lsampl_t (*comedi_get_maxdata_fn)(comedi_t *it, unsigned int subdevice,
                                          unsigned int chan);
typedef int (*comedi_get_n_subdevices_fn)(comedi_t *it);
typedef int (*comedi_get_subdevice_type_fn)(comedi_t *it, unsigned int subdevice);
typedef int (*comedi_get_n_channels_fn)(comedi_t *it, unsigned int subdevice);
typedef int (*comedi_errno_fn)(void);
typedef char *(*comedi_strerror_fn)(int errnum);
/* optional helpers (also provided by the simulated board) */
typedef int (*comedi_get_n_ranges_fn)(comedi_t *it, unsigned int subd,
                                      unsigned int chan);
typedef comedi_range *(*comedi_get_range_fn)(comedi_t *it, unsigned int subdevice,
                                             unsigned int chan, unsigned int range);
typedef double (*comedi_to_phys_fn)(lsampl_t data, comedi_range *rng,
                                    lsampl_t maxdata);
typedef lsampl_t (*comedi_from_phys_fn)(double data, comedi_range *rng,
                                        lsampl_t maxdata);
typedef enum comedi_oor_behavior (*comedi_set_global_oor_behavior_fn)(
    enum comedi_oor_behavior behavior);

#ifdef COMEDI_ABI_DECLARE_FUNCTIONS
comedi_t *comedi_open(const char *fn);
int comedi_close(comedi_t *it);
int comedi_lock(comedi_t *it, unsigned int subdevice);
int comedi_unlock(comedi_t *it, unsigned int subdevice);
int comedi_do_insnlist(comedi_t *it, comedi_insnlist *il);
int comedi_do_insn(comedi_t *it, comedi_insn *insn);
int comedi_data_read(comedi_t *it, unsigned int subd, unsigned int chan,
                     unsigned int range, unsigned int aref, lsampl_t *data);
int comedi_data_write(comedi_t *it, unsigned int subd, unsigned int chan,
                      unsigned int range, unsigned int aref, lsampl_t data);
lsampl_t comedi_get_maxdata(comedi_t *it, unsigned int subdevice,
                            unsigned int chan);
int comedi_get_n_subdevices(comedi_t *it);
int comedi_get_subdevice_type(comedi_t *it, unsigned int subdevice);
int comedi_get_n_channels(comedi_t *it, unsigned int subdevice);
int comedi_errno(void);
char *comedi_strerror(int errnum);
int comedi_get_n_ranges(comedi_t *it, unsigned int subd, unsigned int chan);
comedi_range *comedi_get_range(comedi_t *it, unsigned int subdevice,
                               unsigned int chan, unsigned int range);
double comedi_to_phys(lsampl_t data, comedi_range *rng, lsampl_t maxdata);
lsampl_t comedi_from_phys(double data, comedi_range *rng, lsampl_t maxdata);
enum comedi_oor_behavior comedi_set_global_oor_behavior(
    enum comedi_oor_behavior behavior);
#endif

#endif /* FURUTA_COMEDI_ABI_H */
