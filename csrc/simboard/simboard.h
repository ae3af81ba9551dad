/*
 * simboard.h -- a simulated Sensoray 626 board behind the comedilib ABI.
 *
 * The library (built as furuta_rt/_simboard*.so) exports the comedilib
 * functions of ../comedi_abi.h, so that a backend that dlopen()s
 * "libcomedi.so.0" can dlopen() this file instead and talk to a board that
 * behaves as the kernel's s626 driver does (docs/sensoray626.md),
 * with the Furuta pendulum of ../plant.c on its outputs and encoders.  It
 * also exports the simboard_* functions below to create a board, watch it
 * and break it (furuta_rt/simboard.py wraps them).
 *
 * ---- the board ----------------------------------------------------------------
 *   subdevice 0  AI       16 ch, maxdata 0x3fff, ranges +-10 V, +-5 V;
 *                          every channel reads 8192 (0 V, no noise)
 *   subdevice 1  AO       4 ch, maxdata 0x3fff, +-10 V only.  Code c drives
 *                          (c - 8191) * 10/8191 V: 0 = -10 V, 8191 = 0 V,
 *                          16382 = +10 V, 16383 clamped to 16382.  The core
 *                          rejects c > maxdata (EINVAL) before the driver
 *                          sees it.  INSN_READ returns the last code written
 *                          through comedi, 0 before the first write since
 *                          the board was attached (simboard_init) although
 *                          the output is then at 0 V.  Nothing zeroes the
 *                          output on close or process death.
 *   subdevices 2, 3, 4  DIO  16 ch each, maxdata 1 (INSN_BITS, INSN_CONFIG
 *                          input/output/query, INSN_READ/WRITE of one bit);
 *                          all outputs at attach, outputs read back.
 *   subdevice 5  COUNTER  6 ch (0A 1A 2A 0B 1B 2B), maxdata 0xffffff.
 *                          INSN_CONFIG: data[0] is the PRELOAD value and
 *                          insn.n must be 1 (other n: EINVAL); it loads the
 *                          counter, which counts on from there.  As in the
 *                          comedi core, a preload that happens to equal a
 *                          configuration id whose length is not 1 (e.g. 31 =
 *                          INSN_CONFIG_ARM, n must be 2) is refused with
 *                          EINVAL before the driver sees it.  INSN_WRITE
 *                          loads the counter with data[0] too (returns 1).
 *                          INSN_READ returns the current 24-bit count.
 *
 * ---- the amplifier's enable (a charge pump) ------------------------------------
 * With params.enable_subdev >= 0, the amplifier is enabled only while the
 * DIO channel enable_subdev/enable_channel keeps changing: within
 * enable_drop_s of plant time after its last edge (as an external charge
 * pump circuit on a real rig: docs/safety.md).  Disabled, the torque on
 * the arm is 0 whatever the DAC holds (state.tau_nm 0, state.amp_enabled 0).
 *
 * ---- encoders --------------------------------------------------------------------
 * Each joint drives one counter channel (params.arm_counter,
 * params.pend_counter; 0 = 0A and 1 = 1A by default).  A counter counts the
 * joint angle RELATIVE TO WHERE THE JOINT WAS WHEN THE COUNTER WAS LAST
 * LOADED, like a real incremental encoder: with q the true angle and
 * D = 2*pi/counts_per_rev, the joint is at count index round(q/D), and the
 * counter moves by sign*(change of that index), modulo 2^24.  counts_per_rev
 * is the TRUE resolution after the driver's decoding (1000 for a 1000-line
 * encoder with the stock driver's 1x multiplier).  At attach every counter
 * is 0.  Channels that no joint drives keep their loaded value.
 *
 * ---- time ------------------------------------------------------------------------
 * Every comedi call that touches the board (an instruction, a list, lock,
 * unlock) and every simboard_* call first integrates the plant from the last
 * update to now (CLOCK_MONOTONIC, shared by all processes) with the DAC
 * torque held: fr_plant_step in steps of 1 ms and one shorter remainder, so
 * the pendulum moves in real time whether anyone polls or not.  A single
 * catch-up integrates at most params.max_catchup_s (default 10 s) of
 * simulated time; the rest of a longer gap is skipped (the state stays where
 * the capped integration left it; state.n_time_skips counts such gaps).
 * With params.virtual_time = 2 ("ticks") every insnlist that reads a
 * counter first integrates params.virtual_tick_us: a loop reading its
 * encoders once per tick drives the board's clock, deterministically and as
 * fast as it can go (free-run and stepped loops on the hardware path).
 * With params.virtual_time = 1 only simboard_advance() moves the plant
 * (deterministic tests).  The torque on the arm is
 *   tau = volts(ao_channel) * amp_gain_a_per_v * kt_nm_per_a,
 * saturated by fr_plant_step at plant.tau_max_nm (the amplifier's current
 * limit expressed as torque).
 *
 * ---- the state file --------------------------------------------------------------
 * The board lives in a file mapped MAP_SHARED by every process that opens
 * it, so it outlives the processes (as a real board's output does) and two
 * processes see one board.  comedi_open(fn) uses $FURUTA_SIMBOARD_STATE if
 * set, else "/dev/shm/furuta-simboard-" + basename(fn) (comedi0 for
 * "/dev/comedi0").  A missing file is a missing device: comedi_open fails
 * with ENODEV.  simboard_init creates the file (a new file renamed over the
 * path; a board already there is first marked detached, so handles still
 * open on it get ENODEV, as after a driver re-attach).  Layout: one
 * struct (version SIMBOARD_STATE_VERSION, checked with its size on open):
 *   magic 'FRSB', version, size, a robust process-shared mutex (the
 *   kernel's device mutex), the simboard_params, the fr_plant (state x,
 *   time), the last update time, the DAC output and readback per channel,
 *   the DIO registers, the six 24-bit counters and the joints' last count
 *   index, the lock holder (open-file token, pid, process start time) per
 *   subdevice, the faults, and statistics.  Only this library reads it.
 *
 * ---- locks -------------------------------------------------------------------------
 * As in the kernel, a lock belongs to one open device (one comedi_open).
 * comedi_lock of a locked subdevice fails with EBUSY (even for the holder);
 * while it is held, instructions from other opens on that subdevice fail
 * with EACCES and so does their comedi_unlock.  A lock is released by
 * comedi_unlock, comedi_close, or when its holder process is dead
 * (kill(pid, 0) fails, the process is a zombie, or the pid now belongs to a
 * process with another start time).
 *
 * ---- errors ------------------------------------------------------------------------
 * comedi_* return as comedilib does (../comedi_abi.h); the error is in
 * comedi_errno() (process-global, as comedilib's) and errno.  Set
 * COMEDILIB_LOGLEVEL=2 to have failures explained on stderr.  simboard_*
 * return 0, or -1 with errno set.
 */
#ifndef FURUTA_SIMBOARD_H
#define FURUTA_SIMBOARD_H

#include <stdint.h>

#include "furuta.h"

#define SIMBOARD_STATE_VERSION 3

#define SIMBOARD_N_SUBDEV 6
#define SIMBOARD_N_AO 4
#define SIMBOARD_N_COUNTERS 6
#define SIMBOARD_N_DIO_GROUPS 3

#define SIMBOARD_AO_ZERO_CODE 8191u
#define SIMBOARD_AO_MAXDATA 0x3fffu
#define SIMBOARD_COUNTER_MASK 0xffffffu

/* start: */
#define SIMBOARD_START_X0 0        /* the plant starts at plant.x0 (q2 = 0 is up) */
#define SIMBOARD_START_HANGING 1   /* q1 = x0[0], q2 = pi, at rest */

typedef struct {
    fr_plant_params plant;     /* model, substeps per 1 ms step, counts_per_rev
                                  (>= 1, the true resolution), tau_max_nm, x0 */
    double amp_gain_a_per_v;   /* amplifier, A/V (any finite value; < 0 = wired
                                  backwards) */
    double kt_nm_per_a;        /* motor torque constant, N*m/A (finite) */
    double max_catchup_s;      /* cap of one catch-up; <= 0: 10 s */
    uint32_t ao_channel;       /* AO channel driving the amplifier, 0..3 */
    uint32_t arm_counter;      /* counter channel of the arm, 0..5 */
    uint32_t pend_counter;     /* counter channel of the pendulum, 0..5, != arm */
    int32_t arm_sign;          /* +1 or -1: counter direction per joint */
    int32_t pend_sign;
    int32_t start;             /* SIMBOARD_START_* */
    int32_t virtual_time;      /* 1: only simboard_advance moves time;
                                  2: "ticks": every insnlist that reads a
                                  counter first advances virtual_tick_us */
    int32_t virtual_tick_us;   /* the period of virtual_time 2, microseconds */
    int32_t enable_subdev;     /* the amplifier's enable input: a DIO subdevice
                                  (2..4) fed by a charge pump, or -1: none (the
                                  amplifier is always enabled) */
    uint32_t enable_channel;   /* its channel, 0..15 */
    double enable_drop_s;      /* the enable drops this long (plant time) after
                                  the last edge on that channel; it is off until
                                  the first edge.  Disabled, the motor's torque
                                  is 0 whatever the DAC holds. */
} simboard_params;

/* faults (simboard_inject).  Faults live in the state file, so they can be
 * injected from another process while a loop runs.                        */
#define SIMBOARD_FAULT_CLEAR 0           /* clear every fault, incl. VANISH */
#define SIMBOARD_FAULT_INSN_FAIL 1       /* instruction insn_index (0-based)
                                            fails with err (0 = EIO): in the next
                                            list that has that many instructions
                                            (every_list = 0), or in every list
                                            (every_list = 1).  A single-insn
                                            call (comedi_do_insn, data_read,
                                            data_write) counts as a list of one */
#define SIMBOARD_FAULT_COUNTER_STUCK 2   /* counter channel stops counting
                                            (on = 1) or counts again from where
                                            it stuck (on = 0); counts in between
                                            are lost, as with a cut cable */
#define SIMBOARD_FAULT_COUNTER_GLITCH 3  /* the next INSN_READ of channel adds
                                            counts to the value it returns, once;
                                            sticky = 1: the counter keeps them
                                            (spurious edges), 0: only that read */
#define SIMBOARD_FAULT_VANISH 4          /* on = 1: the device is gone: every
                                            call that reaches the board
                                            (instructions, lock, unlock, open)
                                            fails with ENODEV; on = 0: back */
typedef struct {
    int32_t kind;          /* SIMBOARD_FAULT_* */
    int32_t insn_index;    /* INSN_FAIL */
    int32_t every_list;    /* INSN_FAIL */
    int32_t err;           /* INSN_FAIL: errno value, 0 = EIO */
    int32_t channel;       /* COUNTER_*: 0..5 */
    int32_t on;            /* COUNTER_STUCK, VANISH */
    int32_t counts;        /* COUNTER_GLITCH */
    int32_t sticky;        /* COUNTER_GLITCH */
} simboard_fault;

typedef struct {
    uint32_t version;              /* SIMBOARD_STATE_VERSION */
    int32_t virtual_time;
    double sim_time_s;             /* plant time since attach */
    double x[4];                   /* true q1, q2 (rad), dq1, dq2 (rad/s) */
    uint32_t ao_readback[SIMBOARD_N_AO];  /* what INSN_READ returns */
    uint32_t ao_written[SIMBOARD_N_AO];   /* 1 once written through comedi */
    int32_t ao_code[SIMBOARD_N_AO];       /* code on the output (8191 = 0 V at
                                             attach), after the 16383 clamp */
    double ao_volts[SIMBOARD_N_AO];
    double volts;                  /* on the amplifier's channel */
    double tau_cmd_nm;             /* volts * gain * Kt */
    double tau_nm;                 /* after the amplifier's limit */
    uint32_t counter[SIMBOARD_N_COUNTERS];   /* current 24-bit counts */
    int32_t lock_pid[SIMBOARD_N_SUBDEV];     /* live holder's pid, 0 = none */
    uint32_t dio_state[SIMBOARD_N_DIO_GROUPS];
    uint32_t dio_io_bits[SIMBOARD_N_DIO_GROUPS];
    uint64_t n_insnlists;          /* comedi_do_insnlist calls */
    uint64_t n_single_insns;       /* comedi_do_insn / data_read / data_write */
    uint64_t n_insns;              /* instructions executed successfully */
    uint64_t n_failed;             /* lists and single calls that failed */
    uint64_t n_time_skips;         /* catch-ups capped at max_catchup_s */
    double skipped_s;              /* time skipped by those */
    /* faults in force */
    int32_t fail_insn_index;       /* -1: none */
    int32_t fail_every_list;
    int32_t fail_err;
    uint32_t stuck_mask;           /* bit c: counter c stuck */
    int32_t glitch_counts[SIMBOARD_N_COUNTERS];  /* pending glitches */
    int32_t vanished;
    int32_t amp_enabled;           /* 1: the amplifier is enabled (no enable
                                      input, or its pump toggles) */
    uint32_t hold_mask;            /* bit j: joint j held (simboard_hold) */
    double hold_q[2];              /* where the held joints are held (rad) */
    double push_tau[2];            /* the push in force (N*m), 0 after it */
    double push_left_s;            /* plant time left of it */
    simboard_params params;
} simboard_state;

/* params with the paper's Table I model, beta = 100, 10 RK4 substeps per ms,
 * 1000 counts/rev (the stock driver's 1x), tau_max 10 N*m, x0 = 0, AO 0,
 * counters 0A/1A, signs +1, real time.  amp_gain_a_per_v and kt_nm_per_a
 * are NaN: they must be set (simboard_init refuses NaN), so that no
 * default stands in for a rig's amplifier.                              */
void simboard_default_params(simboard_params *p);
/* create (or replace) the board in state_path: attached, DAC at 0 V,
 * readback 0, counters 0, DIO outputs 0, no locks, no faults.           */
int simboard_init(const char *state_path, const simboard_params *p);
/* catch up to now (unless virtual_time), then integrate `seconds` more of
 * simulated time at once (>= 0).                                        */
int simboard_advance(const char *state_path, double seconds);
/* catch up to now (unless virtual_time) and copy the board's state.     */
int simboard_read_state(const char *state_path, simboard_state *out);
int simboard_inject(const char *state_path, const simboard_fault *f);
/* teleport the plant to x (the encoders see the move).                  */
int simboard_set_plant_state(const char *state_path, const double x[4]);
/* a hand on the rig, as on a real one during commissioning:
 * push: an external torque on the arm and the pendulum (N*m, finite, each
 *   at most 10) for `seconds` of plant time (0 < seconds <= 10), the plant's
 *   dist_tau; a new push replaces one in force.
 * hold: joints of `mask` (bit 0 the arm, bit 1 the pendulum) held at q[j]
 *   at rest: after every integration step the held joint's angle is q[j]
 *   and its speed 0 (the encoders see the move); mask 0 releases both.
 *   The other joint moves on with the plant.                            */
int simboard_push(const char *state_path, double tau_arm, double tau_pend, double seconds);
int simboard_hold(const char *state_path, uint32_t mask, const double q[2]);
/* switch the time mode; leaving virtual time restarts the clock at now. */
int simboard_set_virtual_time(const char *state_path, int on);
/* the state path comedi_open(device) would use, into buf (size len).    */
int simboard_state_path(const char *device, char *buf, size_t len);
/* for wrappers: SIMBOARD_STATE_VERSION, and the sizes of simboard_params,
 * simboard_state, simboard_fault, fr_plant_params (in sizes[0..3]).     */
uint32_t simboard_abi(uint64_t sizes[4]);

#endif /* FURUTA_SIMBOARD_H */
