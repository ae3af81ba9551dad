/*
 * backend_s626.h -- the public contract of the Sensoray 626 backend
 * (backend_s626.c): its parameters, the DAC's zero code, its setup calls.
 *
 * Kept apart from furuta.h (the core's contract) as one backend's own, as
 * backend_link.h is; the section between FR_CDEF_BEGIN and FR_CDEF_END is
 * part of the cffi cdef (furuta_rt/_build.py reads it after furuta.h's),
 * under the same rules: plain C declarations, integer #defines only.
 */
#ifndef FURUTA_BACKEND_S626_H
#define FURUTA_BACKEND_S626_H

#include "furuta.h"

/* FR_CDEF_BEGIN */
/* ---- the Sensoray 626 backend (backend_s626.c) -------------------------------
 * comedilib is dlopen()ed from `library` (e.g. "libcomedi.so.0", or the
 * simulated board).  Joint 0 is the arm, 1 the pendulum.                   */
typedef struct {
    char device[256];            /* e.g. "/dev/comedi0" */
    char library[512];           /* dlopen path of comedilib */
    uint32_t ao_subdev, ao_channel;       /* the DAC driving the amplifier */
    uint32_t counter_subdev;
    uint32_t enc_channel[2];     /* counter channels: 0 = 0A, 1 = 1A */
    int32_t enc_sign[2];         /* +1 or -1 */
    double counts_per_rev[2];    /* after the driver's decoding (stock: 1x) */
    double zero_rad[2];          /* each joint's angle at open (q2: 0 upright, pi hanging) */
    int wrap_q2;                 /* 1: q2 wrapped into (-pi, pi] */
    double amp_gain_a_per_v;     /* amplifier, current mode (A/V) */
    double kt_nm_per_a;          /* motor torque constant (N*m/A) */
    double tau_max_nm;           /* saturation, applied before the DAC code */
    uint32_t preload;            /* counter preload, e.g. 0x800000 */
    int combined_io;             /* 1: one insnlist per tick (see backend_s626.c) */
    int virtual_time;            /* 1: the board is simulated with its clock driven
                                    by the loop's reads (free-run and stepped allowed) */
    int32_t torque_sign;         /* -1: the motor turns against the DAC's sign (wired
                                    backwards); anything else: +1 */
    int charge_pump;             /* 1: toggle a digital output in every tick's write
                                    list (the amplifier's enable circuit) and set it
                                    to 0 on safe-off (docs/safety.md) */
    uint32_t cp_subdev, cp_channel;  /* the DIO subdevice and channel of the pump */
} fr_s626_params;

/* the DAC code of 0 V, zero torque (the s626 driver's 14-bit bipolar DAC,
 * 8191 = 0 V; not the 8192 comedi_from_phys(0) gives): docs/sensoray626.md */
#define FR_S626_DAC_ZERO 8191

/* open, lock, zero the DAC, preload the counters; err gets what to do. setup */
int fr_s626_open(const fr_s626_params *p, fr_backend **out, char *err,
                 size_t errlen);
/* the subdevices found, as text (for `furuta-rt hw probe`).          setup */
int fr_s626_describe(fr_backend *b, char *buf, size_t n);
/* counts since open (unwrapped) and the last raw 24-bit readings.     any */
int fr_s626_counts(const fr_backend *b, int64_t counts[2], uint32_t raw[2]);
uint64_t fr_s626_faults(const fr_backend *b);
/* read both encoders now, outside the loop (no DAC write).         non-RT */
int fr_s626_poll(fr_backend *b, double q[2]);
/* the conversions, pure functions (for tests and tools).              any */
uint32_t fr_s626_code(const fr_s626_params *p, double tau_nm);
double fr_s626_angle(const fr_s626_params *p, int joint, int64_t count);
int64_t fr_s626_unwrap(uint32_t raw_prev, uint32_t raw);
/* FR_CDEF_END */

#endif
