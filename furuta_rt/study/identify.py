"""System identification of theta1..theta9 with the pendulum hanging.

The excitation: the arm follows a multisine (Schroeder phases, log-spaced
tones) plus a slow sweep (slow reversals for the Coulomb terms), tracked by
the plain arm PD (``controller.kind: armpd``, csrc/ctrl_armpd.c); the
pendulum hangs and swings, uncontrolled.  The fit: the filtered-regression
method of Moreno-Valenzuela's group.  Both rows of eq. (1),

  row 1: d/dt[th1 dq1 + th2 s^2 dq1 + th3 c dq2] + th6 dq1 + th8 tanh(b dq1) = tau
  row 2: d/dt[th3 c dq1 + th4 dq2] + th3 s dq1 dq2 - th2 s c dq1^2 - th5 s
         + th7 dq2 + th9 tanh(b dq2) = 0,     s, c = sin q2, cos q2,

(M, C, g as in csrc/model.c: q2 from upright, g2 = -th5 sin q2) are linear
in theta.  Through F = lambda/(s + lambda), F[d/dt h] = lambda (h - F[h]),
so no acceleration is ever formed: only the positions are smoothed (a
zero-phase low-pass) and differentiated once.  beta is given, not fitted.
Plain least squares on column-scaled regressors, the two rows weighted by
their residual levels; standard errors with a Newey-West (Bartlett)
correction for the residuals' correlation (the filter makes them smooth).

Nothing here moves a motor: :func:`run_excitation` runs an experiment
through the ordinary loop (free-run on a simulated rig; real time through
the supervisor's arming on hardware), everything else is offline.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from furuta_rt import config as cfgmod
from furuta_rt.config import THETA_PAPER, THETA_UNITS
from furuta_rt.config.types import Config, Identify, Reference
from furuta_rt.core import lib, trip_name
from furuta_rt.engine import experiment, logs
from furuta_rt.hw import backends
from furuta_rt.study import excitation
from furuta_rt.study.regression import (
    THETA_NAMES,
    IdentifyError,
    consistency,
    fit,
    lambda_filter,
    prediction_error,
    spoiled_by_gaps,
    tick_grid,
    zero_phase_lowpass,
)

# ---- the excitation ---------------------------------------------------------------


def schroeder_phases(n: int, sign: float = 1.0) -> List[float]:
    """Schroeder's phases phi_k = -pi k (k - 1) / n (k = 1..n): a low crest
    factor for equal tones.  ``sign`` -1 gives the mirrored set (the
    validation run's excitation: another trajectory with the same spectrum)."""
    return [sign * (-math.pi * k * (k - 1) / n) % (2 * math.pi) for k in range(1, n + 1)]


def tones(ic: Identify, variant: int = 0) -> Tuple[List[float], List[float], List[float]]:
    """(amplitudes_rad, frequencies_hz, phases_rad) of the excitation.

    Log-spaced tones from f_min_hz to f_max_hz, each amplitude ~ 1/sqrt(f)
    (the torque of the PD grows with the frequency, the arm's motion falls),
    scaled so that the peak of the multisine over the run is
    arm_amplitude_rad; plus the slow sweep (reversal_hz) on top.
    variant 0: the fit run; 1: the validation run (mirrored phases)."""
    n = ic.tones
    f = np.geomspace(ic.f_min_hz, ic.f_max_hz, n)
    a = 1.0 / np.sqrt(f)
    ph = np.array(schroeder_phases(n, 1.0 if variant == 0 else -1.0))
    t = np.arange(0.0, ic.duration_s, 1e-3)
    peak = np.max(np.abs(np.sin(2 * np.pi * np.outer(t, f) + ph) @ a))
    a = a * ic.arm_amplitude_rad / peak
    amps, freqs, phases = list(a), list(f), list(ph)
    if ic.reversal_hz > 0 and ic.reversal_amplitude_rad > 0:
        amps.append(ic.reversal_amplitude_rad)
        freqs.append(ic.reversal_hz)
        phases.append(0.0 if variant == 0 else math.pi)
    return [float(v) for v in amps], [float(v) for v in freqs], [float(v) for v in phases]


def excitation_config(cfg: Config, variant: int = 0) -> Config:
    """The config of one excitation run: the config's rig (backend, plant,
    limits, encoders, loop) with the arm PD and the multisine of
    ``identify``; the pendulum hanging.  Not the config's controller or
    reference."""
    ic = cfg.identify
    amps, freqs, phases = tones(ic, variant)
    changes: Dict[str, Any] = {
        "controller.kind": "armpd",
        "controller.armpd.kp_nm_per_rad": ic.kp_nm_per_rad,
        "controller.armpd.kd_nm_s_per_rad": ic.kd_nm_s_per_rad,
        "reference.shape": "multisine",
        "reference.offset_rad": 0.0,
        "reference.ramp_s": ic.ramp_s,
        "reference.multisine.amplitudes_rad": amps,
        "reference.multisine.frequencies_hz": freqs,
        "reference.multisine.phases_rad": phases,
        "experiment.duration_s": ic.duration_s,
        "experiment.window_s": [0.0, ic.duration_s],
        # the simulated rigs start hanging; a real one must (backend.s626.pendulum_at_start)
        "plant.initial_state.q2_rad": math.pi,
        "plant.initial_state.dq2_rad_s": 0.0,
        "arming.catch_speed_rad_s": max(cfg.arming.catch_speed_rad_s, 0.5),
        # the stuck-encoder check predicts the motion with the model, which is what
        # identification is for: a wrong one (a 20 % amplifier gain error) false-trips
        # it.  The stale-counter check and every limit stay (docs/commissioning.md).
        "safety.encoder_stuck_rad": 0.0,
    }
    changes.update(backends.of(cfg).hanging_start(cfg))  # (the backend keys stay as they are)
    return cfgmod.replace(cfg, changes, "identify's excitation run")


def reference_peaks(ref: Reference, duration_s: float) -> Tuple[float, float, float]:
    """max |q_d1|, |dq_d1|, |ddq_d1| of a multisine over the run."""
    ms = ref.multisine
    a = np.asarray(ms.amplitudes_rad)
    w = 2 * np.pi * np.asarray(ms.frequencies_hz)
    ph = np.asarray(ms.phases_rad)
    t = np.arange(0.0, duration_s, 1e-3)
    arg = np.outer(t, w) + ph
    s, c = np.sin(arg), np.cos(arg)
    return (
        float(np.max(np.abs(ref.offset_rad + s @ a))),
        float(np.max(np.abs(c @ (a * w)))),
        float(np.max(np.abs(s @ (a * w * w)))),
    )


def predict_peaks(xcfg: Config) -> Dict[str, float]:
    """The excitation run on the config's own model (the sim backend, exact
    encoders, no limits but the torque clamp): the peaks of |q1|, |dq1|,
    |dq2| and of the torque the PD asks for, as the config believes them."""
    changes = backends.model_run(xcfg)  # the backend unit that simulates the model
    changes["loop.pacing"] = "free_run"
    for k in ("q1_limit_rad", "dq1_limit_rad_s", "dq2_limit_rad_s", "jump_limit_rad"):
        changes[f"safety.{k}"] = 0.0
    changes["safety.max_consecutive_overruns"] = 0
    changes["safety.encoder_stale_s"] = 0.0
    p = cfgmod.replace(xcfg, changes, "identify's prediction run")
    recs = experiment.free_run(p).records
    return {
        "q1_rad": float(np.max(np.abs(recs["q1"]))),
        "dq1_rad_s": float(np.max(np.abs(recs["dq1_est"]))),
        "dq2_rad_s": float(np.max(np.abs(recs["dq2_est"]))),
        "tau_cmd_nm": float(np.max(np.abs(recs["tau_cmd"]))),
    }


def check_limits(cfg: Config, xcfg: Config) -> List[str]:
    """Why the excitation of xcfg would exceed the config's limits ([] = fits).

    On the reference (exact) and on the excitation run predicted with the
    config's model (predict_peaks): the arm within 80 % of
    safety.q1_limit_rad, both joint speeds within 80 % of their limits, and
    the torque the PD asks for within 1.5 x safety.tau_max_nm (a little
    clamping distorts nothing the fit sees: it uses the applied torque)."""
    s, ic = cfg.safety, cfg.identify
    qmax, dqmax, _ = reference_peaks(xcfg.reference, ic.duration_s)
    pk = predict_peaks(xcfg)
    out = []
    q1 = max(qmax, pk["q1_rad"])
    if s.q1_limit_rad > 0 and q1 > 0.8 * s.q1_limit_rad:
        out.append(
            f"identify.arm_amplitude_rad / reversal_amplitude_rad: the arm would reach "
            f"{q1:.3f} rad, beyond 80 % of safety.q1_limit_rad = {s.q1_limit_rad:g} rad"
        )
    dq1 = max(dqmax, pk["dq1_rad_s"])
    if s.dq1_limit_rad_s > 0 and dq1 > 0.8 * s.dq1_limit_rad_s:
        out.append(
            f"identify.f_max_hz / arm_amplitude_rad: the arm's speed would reach "
            f"{dq1:.2f} rad/s, beyond 80 % of safety.dq1_limit_rad_s = "
            f"{s.dq1_limit_rad_s:g} rad/s"
        )
    if s.dq2_limit_rad_s > 0 and pk["dq2_rad_s"] > 0.8 * s.dq2_limit_rad_s:
        out.append(
            f"identify.arm_amplitude_rad: the pendulum's speed would reach "
            f"{pk['dq2_rad_s']:.2f} rad/s, beyond 80 % of safety.dq2_limit_rad_s = "
            f"{s.dq2_limit_rad_s:g} rad/s"
        )
    if pk["tau_cmd_nm"] > 1.5 * s.tau_max_nm:
        out.append(
            f"identify.kp_nm_per_rad / arm_amplitude_rad: the PD would ask for "
            f"{pk['tau_cmd_nm']:.2f} N·m, more than 1.5 x safety.tau_max_nm = "
            f"{s.tau_max_nm:g} N·m"
        )
    problem = backends.of(cfg).hanging_start_problem(cfg)
    if problem:
        out.append(problem)
    return out


# ---- running the experiments --------------------------------------------------------


@dataclass
class Run:
    """One excitation run's records (engaged ticks only) and how it ended."""

    t: np.ndarray
    q1: np.ndarray
    q2: np.ndarray
    tau: np.ndarray
    qd1: np.ndarray
    tripped: str = ""  # the trip cause, "" if none
    source: str = ""
    tau_delay: float = 0.5  # periods from a record's position sample to the middle of
    # its torque's zero-order hold (torque_delay)
    # the periods the loop missed (overruns), filled in on the tick grid: one
    # row (index of the first missed sample, how many) per run of them
    gaps: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    controller: str = ""  # the controller that drove it (a logged run's header; "" unknown)

    @property
    def missed(self) -> int:
        """Missed periods within this run (a half's gaps may reach past it)."""
        lo = np.maximum(self.gaps[:, 0], 0)
        hi = np.minimum(self.gaps[:, 0] + self.gaps[:, 1], len(self.t))
        return int(np.maximum(hi - lo, 0).sum())


def torque_delay(cfg: Config) -> float:
    """Periods from the instant a record's positions were sampled to the
    middle of the interval its torque was held: 0.5 when the encoders are
    read at the start of the tick (the sim backend, s626 io: split); 1.5
    with s626 io: combined (the encoders of a record were read with the
    previous tick's DAC write, one period before this tick's torque goes
    out).  A misalignment shows as a bias of the velocity terms (theta6)."""
    return 0.5 + backends.of(cfg).read_lag_ticks(cfg)


def run_from_records(
    recs: np.ndarray, source: str, trip_name: Callable[[int], str], tau_delay: float = 0.5
) -> Run:
    """The engaged part of a run's records; a trip is kept as its cause."""
    flags = np.asarray(recs["flags"])
    n = len(flags)
    tripped = ""
    trip_idx = np.nonzero(flags & lib.FR_RECF_TRIPPED)[0]
    if len(trip_idx):
        tripped = trip_name(int(np.asarray(recs["trip_cause"])[trip_idx[0]]))
    eng = np.asarray(recs["state"]) == lib.FR_STATE_ENGAGED
    idx = np.nonzero(eng)[0]
    if len(idx) == 0:
        return Run(
            *(np.zeros(0),) * 5,
            tripped=tripped or "never engaged",
            source=source,
            tau_delay=tau_delay,
        )
    # the first engagement's contiguous engaged ticks
    start = int(idx[0])
    off = np.nonzero(~eng[start:])[0]
    stop = start + int(off[0]) if len(off) else n

    def col(name: str) -> np.ndarray:
        return np.asarray(recs[name], float)[start:stop]

    t, q1, q2, tau, qd1 = col("t"), col("q1_m"), np.unwrap(col("q2_m")), col("tau"), col("qd1")
    names = getattr(getattr(recs, "dtype", None), "names", None) or list(recs)
    gaps = np.zeros((0, 2), np.int64)
    if "tick" in names and len(t) > 1:
        k = np.asarray(recs["tick"], np.int64)[start:stop]
        k = k - k[0]
        # with io: combined (tau_delay 1.5) a record's encoders were read at
        # the previous record's tick (loop.c: samples_at_write)
        grid, kq, held, gaps = tick_grid(k, at_write=tau_delay > 1.0)
        if len(gaps):
            # The regression's filters take one sample a period.  A missed
            # period has no record while the plant went on moving: put every
            # record back on its own tick and fill the missed ones (positions
            # and the reference by straight lines, the torque held: the DAC
            # kept the last value written); `regressor` leaves out the rows
            # that a longer gap's straight line would spoil.
            t, qd1 = (np.interp(grid, k, x) for x in (t, qd1))
            q1, q2 = (np.interp(grid, kq, x) for x in (q1, q2))
            tau = tau[held]
    return Run(
        t=t,
        q1=q1,
        q2=q2,
        tau=tau,
        qd1=qd1,
        tripped=tripped,
        source=source,
        tau_delay=tau_delay,
        gaps=gaps,
    )


def load_logged_run(path: str, log_dir: Any = None) -> Run:
    """A run from a log: a run log (.frlog: a name from `log ls`, `latest`,
    or a path) or the npz of `furuta-rt run --log`.  Its torque timing
    comes from the config in the log's header."""
    from pathlib import Path

    p = Path(path)
    if p.suffix == ".npz":
        d = logs.read_npz(p)
        hdr_cfg = d["meta"].get("config", {})
        recs: Any = d
    else:
        if not p.exists() and log_dir is not None:
            p = logs.find_run(log_dir, path)
        log = logs.read_run(p)
        hdr_cfg = log.header.get("config", {})
        recs = log.records
    try:
        delay = torque_delay(cfgmod.validate(hdr_cfg))
    except cfgmod.ConfigError:
        delay = 0.5
    return excitation.with_controller(run_from_records(recs, str(p), trip_name, delay), hdr_cfg)


def split_run(run: Run) -> Tuple[Run, Run]:
    """One logged run as two: the first half to fit, the second to validate."""
    h = len(run.t) // 2

    def part(sl: slice, what: str) -> Run:
        return Run(
            run.t[sl],
            run.q1[sl],
            run.q2[sl],
            run.tau[sl],
            run.qd1[sl],
            run.tripped,
            f"{run.source} ({what} half)",
            run.tau_delay,
            # every gap, indexed from the part's start: one outside the part
            # still spoils the rows its filtered values reach inside it
            run.gaps - np.array([sl.start or 0, 0], np.int64),
            run.controller,
        )

    return part(slice(0, h), "first"), part(slice(h, None), "second")


#: runs an experiment in real time: config -> (its records, where they were logged)
RealTimeRunner = Callable[[Config], Tuple[np.ndarray, str]]


def run_excitation(xcfg: Config, realtime: Optional[RealTimeRunner] = None) -> Run:
    """One excitation experiment on the configured rig: free-run where the
    rig's time is simulated, else in real time by ``realtime`` (the CLI gives
    :func:`furuta_rt.runtime.run.realtime`: the supervisor's arming, with the
    catch window around the hanging position).  Nothing here starts a thread."""
    if backends.virtual_time_ok(xcfg):
        res = experiment.free_run(xcfg)
        return run_from_records(res.records, "free-run", trip_name, torque_delay(xcfg))
    if realtime is None:
        raise IdentifyError(
            "this rig runs in real time (a hardware backend, or the simulated "
            "board on the wall clock): run `furuta-rt identify`, which runs it "
            "through the supervisor"
        )
    recs, source = realtime(xcfg)
    return run_from_records(recs, source, trip_name, torque_delay(xcfg))


def regressor(run: Run, T: float, beta: float, ic: Identify) -> Tuple[np.ndarray, ...]:
    """(Phi1, y1, Phi2): the filtered rows of the linear-in-parameters model,
    every `decimate`-th sample after drop_s at each end.  Phi1 @ theta ~ y1
    (the filtered torque), Phi2 @ theta ~ 0."""
    lam, fc = ic.filter_lambda_1_s, ic.smooth_hz
    q1 = zero_phase_lowpass(run.q1, T, fc)
    q2 = zero_phase_lowpass(run.q2, T, fc)
    k = np.arange(len(run.tau), dtype=float)
    tau = zero_phase_lowpass(np.interp(k, k + run.tau_delay, run.tau), T, fc)
    w1 = np.gradient(q1, T)
    w2 = np.gradient(q2, T)
    s, c = np.sin(q2), np.cos(q2)
    # the terms under d/dt (h) and the others (g), per column theta1..theta9
    h = np.stack([w1, s * s * w1, c * w2, c * w1, w2], axis=1)
    g = np.stack(
        [w1, np.tanh(beta * w1), s * w1 * w2, -s * c * w1 * w1, -s, w2, np.tanh(beta * w2), tau],
        axis=1,
    )
    Fh = lambda_filter(h, T, lam)
    Fg = lambda_filter(g, T, lam)
    dh = lam * (h - Fh)  # F[d/dt h]
    n = len(q1)
    Phi1 = np.zeros((n, 9))
    Phi2 = np.zeros((n, 9))
    Phi1[:, 0] = dh[:, 0]
    Phi1[:, 1] = dh[:, 1]
    Phi1[:, 2] = dh[:, 2]
    Phi1[:, 5] = Fg[:, 0]
    Phi1[:, 7] = Fg[:, 1]
    y1 = Fg[:, 7]
    Phi2[:, 2] = dh[:, 3] + Fg[:, 2]
    Phi2[:, 1] = Fg[:, 3]
    Phi2[:, 3] = dh[:, 4]
    Phi2[:, 4] = Fg[:, 4]
    Phi2[:, 6] = Fg[:, 5]
    Phi2[:, 8] = Fg[:, 6]
    k0 = int(round(ic.drop_s / T))
    k1 = n - k0
    dec = max(1, int(round(0.005 / T)))  # one row per 5 ms: the filtered rows are smooth
    rows = np.arange(k0, max(k0, k1), dec)
    rows = rows[~spoiled(run, T, ic)[rows]]
    return Phi1[rows], y1[rows], Phi2[rows]


def spoiled(run: Run, T: float, ic: Identify) -> np.ndarray:
    """The samples whose filtered rows the run's long gaps reach."""
    return spoiled_by_gaps(run.gaps, len(run.t), T, ic.smooth_hz, ic.filter_lambda_1_s)


# ---- the whole procedure -------------------------------------------------------------


@dataclass
class Result:
    theta: List[float]
    theta_std: List[float]
    cond: float
    validation: Dict[str, Any]
    checks: Dict[str, Any]
    beta: float
    poorly_determined: List[str] = field(default_factory=list)
    runs: Dict[str, Any] = field(default_factory=dict)
    fit_cpu_s: float = 0.0

    def as_json(self) -> Dict[str, Any]:
        return {
            "theta": self.theta,
            "theta_std": self.theta_std,
            "cond": self.cond,
            "validation": self.validation,
            "checks": self.checks,
            "beta": self.beta,
            "poorly_determined": self.poorly_determined,
            "runs": self.runs,
            "fit_cpu_s": self.fit_cpu_s,
        }


def check_run(run: Run, ic: Identify, T: float, what: str) -> None:
    """Refuse a run that tripped, is too short, or has no excitation."""
    why = excitation.never_engaged(run, what)
    if why:
        raise IdentifyError(why)
    if run.tripped:
        raise IdentifyError(
            f"the {what} run ({run.source}) tripped: {run.tripped}; "
            "torque went to zero and the rest of it is not an excitation. "
            "Lower identify.arm_amplitude_rad or check the limits"
        )
    need = 2 * ic.drop_s + 2.0
    if len(run.t) * T < need:
        raise IdentifyError(
            f"the {what} run ({run.source}) has {len(run.t) * T:.2f} s of engaged "
            f"ticks; at least {need:g} s needed (2 x identify.drop_s + 2 s)"
        )
    k0 = int(round(ic.drop_s / T))
    lost = float(spoiled(run, T, ic)[k0 : len(run.t) - k0].sum()) * T
    if len(run.t) * T - 2 * ic.drop_s - lost < 2.0:
        raise IdentifyError(
            f"the {what} run ({run.source}) lost {lost:.2f} s of its rows to "
            f"{len(run.gaps)} stalls of the loop ({run.missed} missed periods, the "
            f"longest {int(run.gaps[:, 1].max(initial=0)) * T * 1e3:.0f} ms); under 2 s is left "
            "to fit. Run it again on a quieter machine (the loop's priority, "
            "docs/operator.md), or with a longer identify.duration_s"
        )
    why = excitation.cannot_identify(run, what, T)
    if why:
        raise IdentifyError(why)


def identify_runs(fit_run: Run, val_run: Run, cfg: Config) -> Result:
    """Fit on one run, validate on the other; refuse what cannot be trusted."""
    ic = cfg.identify
    T = cfg.loop.period_s
    beta = cfg.model.beta
    check_run(fit_run, ic, T, "fit")
    check_run(val_run, ic, T, "validation")
    c0 = time.process_time()
    P1, y1, P2 = regressor(fit_run, T, beta, ic)
    f = fit(P1, y1, P2)
    V1, v1, V2 = regressor(val_run, T, beta, ic)
    val = prediction_error(f.theta, V1, v1, V2)
    cpu = time.process_time() - c0
    if not math.isfinite(f.cond) or f.cond > ic.max_cond:
        raise IdentifyError(
            f"the fit is ill-conditioned: the column-scaled regressor's condition "
            f"number is {f.cond:.3g} > identify.max_cond = {ic.max_cond:g}; "
            "its columns are nearly dependent, so the parameters cannot be "
            "told apart (more tones, a larger arm_amplitude_rad or larger "
            "pendulum swings; a model.beta so small that tanh(beta dq) is "
            "linear makes the Coulomb terms look viscous)"
        )
    theta = [float(v) for v in f.theta]
    std = [float(v) for v in f.theta_std]
    poor = [
        THETA_NAMES[i]
        for i in range(9)
        if not (abs(theta[i]) > 0 and std[i] / abs(theta[i]) <= ic.poor_rel_std)
    ]
    checks = consistency(theta, std)
    val.update(rows=int(len(v1)))
    return Result(
        theta=theta,
        theta_std=std,
        cond=f.cond,
        validation=val,
        checks=checks,
        beta=beta,
        poorly_determined=poor,
        fit_cpu_s=cpu,
        runs={"fit": _run_info(fit_run), "validation": _run_info(val_run)},
    )


def _run_info(run: Run) -> Dict[str, Any]:
    return {
        "source": run.source,
        "seconds": float(len(run.t) and run.t[-1] - run.t[0]),
        "q2_range_rad": [float(np.min(run.q2)), float(np.max(run.q2))],
        "q1_range_rad": [float(np.min(run.q1)), float(np.max(run.q1))],
        "tau_max_nm": float(np.max(np.abs(run.tau))),
        "missed_periods": run.missed,
        "stalls": int(len(run.gaps)),
    }


def required_failures(res: Result) -> List[str]:
    """The consistency checks an identified model must pass to be written."""
    return [
        f"{k}: {v['what']}"
        for k, v in res.checks.items()
        if not v["ok"] and v.get("required", True)
    ]


def model_yaml(res: Result, source: str = "") -> str:
    """A `model:` section, ready to paste into a config."""
    lines = [
        "# identified by `furuta-rt identify`" + (f" ({source})" if source else ""),
        f"# column-scaled condition number {res.cond:.1f}; validation NPE "
        f"torque {res.validation['npe_torque']:.4f}, pendulum "
        f"{res.validation['npe_pendulum']:.4f}",
        "model:",
    ]

    for i in range(9):
        note = "  POORLY DETERMINED" if THETA_NAMES[i] in res.poorly_determined else ""
        lines.append(
            f"  theta{i + 1}: {res.theta[i]:.6g}   # ± {res.theta_std[i]:.2g} "
            f"{THETA_UNITS[i]}{note}"
        )
    lines.append(f"  beta: {res.beta:g}   # given, not fitted")
    return "\n".join(lines) + "\n"


def table(res: Result, truth: Optional[Sequence[float]] = None) -> str:
    """The identified theta as text."""
    out = [
        f"{'':8} {'identified':>12} {'std err':>10} {'rel':>7}  {'Table I':>8}"
        + ("  true" if truth is not None else "")
    ]
    for i in range(9):
        th, sd = res.theta[i], res.theta_std[i]
        rel = sd / abs(th) if th else math.inf
        row = f"{THETA_NAMES[i]:8} {th:12.6g} {sd:10.2g} {rel:7.1%}  {THETA_PAPER[i]:8.4g}"
        if truth is not None:
            row += f"  {truth[i]:.6g} ({(th - truth[i]) / truth[i]:+.1%})"
        if THETA_NAMES[i] in res.poorly_determined:
            row += "  poorly determined"
        out.append(row)
    return "\n".join(out)
