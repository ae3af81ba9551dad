/* backend.h -- the I/O interface the loop calls, and what each backend
 * implements.  The loop knows a backend only through these operations.
 *
 *   read      RT    measured positions (rad); q_true gets the true positions
 *                   where the backend knows them (sim) and NaN otherwise.
 *   write     RT    apply a torque (N*m), already clamped by the limits.
 *   safe_off  any   write zero torque now; used on every exit path.
 *   advance   RT    optional (NULL on hardware): the periods a late tick
 *                   skipped passed with the last torque held (the sim
 *                   integrates them, as time passes for a real plant).
 *   close     setup release the device (after safe_off).
 *
 * read and write return FR_OK or FR_EIO; an FR_EIO trips the loop.       */
#ifndef FURUTA_BACKEND_H
#define FURUTA_BACKEND_H

#include "furuta.h"

#define FR_BK_VIRTUAL_TIME 1 /* may run in free-run and stepped modes */
#define FR_BK_TIMED_IO 2     /* real I/O: the loop times read + write (the
                                I/O round trip histogram of fr_stats); the
                                Python unit's BackendKind.timed_io says the
                                same (tests/hw/test_backend_units.py) */
#define FR_BK_OWN_RTT 4      /* with FR_BK_TIMED_IO: the backend measures its
                                own round trip (the serial link: command sent
                                to its answer received, in io_ns after read),
                                and the loop counts that, not read + write;
                                a missed answer (io_ns -1) is not counted */

typedef struct fr_backend_ops {
    const char *name;
    int caps;
    int (*read)(fr_backend *b, double q_m[2], double q_true[2]);
    int (*write)(fr_backend *b, double tau_nm);
    int (*safe_off)(fr_backend *b);
    void (*close)(fr_backend *b);
    void (*advance)(fr_backend *b, uint64_t periods);
} fr_backend_ops;

struct fr_backend {
    const fr_backend_ops *ops;
    double last_tau;      /* the last torque written (N*m) */
    int samples_at_write; /* 1: read() returns positions sampled by the previous
                             tick's write (one insnlist per tick), so the loop
                             dates them to that tick */
    int virtual_time;     /* 1: this instance's time is simulated (as caps) */
    int64_t io_ns;        /* set by read: the round trip of its sample (ns; 0 =
                             none, -1 = missed), copied into the record */
    double sample_dt_s;   /* set by read: the device's own time since its
                             previous sample (s; 0 = not known): the periods
                             the estimator and controller see */
    int sample_held;      /* set by read: 1 = no new sample this tick (its
                             positions are the last ones): the loop holds its
                             velocity estimate instead of seeing no motion */
};

#endif
