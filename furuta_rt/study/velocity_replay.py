"""Offline comparison of velocity estimates on a logged run: the run's measured
positions (and, for the Kalman filter's plant model, its torques) replayed
through each method of the C core, against the smoothest estimate there is,
a zero-phase (non-causal) fit, and against the true velocity where the run
has true positions (the simulated rig).  Used by ``furuta-rt velocity
compare``; docs/velocity.md describes the figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from furuta_rt import config, kalman, params
from furuta_rt.config.types import Config
from furuta_rt.core import ffi, lib
from furuta_rt.hw import backends

#: the methods compared, with the overrides that select them
METHODS: List[Tuple[str, Dict[str, Any]]] = [
    ("difference", {"method": "difference"}),
    ("filtered", {"method": "filtered"}),
    ("kalman-acceleration", {"method": "kalman", "kalman": {"model": "acceleration"}}),
    ("kalman-plant", {"method": "kalman", "kalman": {"model": "plant"}}),
]
MAX_LAG_PERIODS = 50


@dataclass
class Replay:
    name: str
    describe: str
    dq: np.ndarray  # (n, 2) rad/s


def _method_cfg(cfg: Config, over: Dict[str, Any]) -> Config:
    changes = {"velocity.method": over["method"]}
    changes.update({f"velocity.kalman.{k}": v for k, v in over.get("kalman", {}).items()})
    return config.replace(cfg, changes, "")


def describe(cfg: Config) -> str:
    v = cfg.velocity
    if v.method == "difference":
        return "eq. (60) backward difference"
    if v.method == "filtered":
        return f"filtered {v.cutoff_hz:g} Hz"
    k = v.kalman
    if k.model == "plant":
        q = ", ".join(f"{x:g}" for x in k.plant_process_noise)
        return f"kalman plant model, q [{q}] rad²/s³"
    q = ", ".join(f"{x:g}" for x in k.process_noise)
    return f"kalman const. accel., q [{q}] rad²/s⁵"


def samples_at_write(cfg: Config) -> bool:
    """The positions of a tick were read with the previous tick's write (the
    s626 with one insnlist per tick): dated one tick back, as the loop does."""
    return backends.of(cfg).read_lag_ticks(cfg) > 0


def replay(recs: np.ndarray, cfg: Config) -> np.ndarray:
    """(n, 2) velocity estimates of the method configured in ``cfg``: the
    records' measured positions through the C core's estimator, as the loop
    feeds it (the periods between samples from the tick indexes, the torque
    held since the last sample)."""
    lp = params.loop_params(cfg)
    s = ffi.new("fr_vel_state *")
    if lib.fr_vel_init(s, ffi.addressof(lp, "vel"), lp.period_s) != lib.FR_OK:
        raise ValueError("the velocity parameters were refused by the C core")
    model = ffi.addressof(lp, "model")
    n = len(recs)
    out = np.zeros((n, 2))
    qm = ffi.new("double[2]")
    dq = ffi.new("double[2]")
    qf = ffi.new("double[2]")
    tick = np.asarray(recs["tick"], dtype=np.int64)
    tau = np.asarray(recs["tau"], dtype=float)
    q1, q2 = np.asarray(recs["q1_m"], float), np.asarray(recs["q2_m"], float)
    at_write = samples_at_write(cfg)
    sample = np.concatenate([tick[:1], tick[:-1]]) if at_write else tick
    lag = 2 if at_write else 1
    for k in range(n):
        periods = int(sample[k] - sample[k - 1]) if k and sample[k] > sample[k - 1] else 1
        lib.fr_vel_model_input(s, model, float(tau[k - lag]) if k >= lag else 0.0)
        qm[0], qm[1] = float(q1[k]), float(q2[k])
        lib.fr_vel_step_q(s, qm, periods, dq, qf)
        out[k, 0], out[k, 1] = dq[0], dq[1]
    return out


def zero_phase(q: np.ndarray, T: float, half_window: int) -> np.ndarray:
    """The slope of a least-squares line (the derivative of a local quadratic,
    the same for a symmetric window) through q over ±half_window samples,
    centred: no lag.  NaN where the window leaves the data."""
    i = np.arange(-half_window, half_window + 1, dtype=float)
    c = i / (T * float(np.sum(i * i)))
    out = np.full(len(q), np.nan)
    if len(q) > 2 * half_window:
        out[half_window : len(q) - half_window] = np.correlate(q, c, mode="valid")
    return out


def true_velocity(q: np.ndarray, T: float) -> np.ndarray:
    """The central difference of the true positions (error O(T² q⃛))."""
    out = np.full(len(q), np.nan)
    out[1:-1] = (q[2:] - q[:-2]) / (2 * T)
    return out


def _smooth(x: np.ndarray, half_window: int) -> np.ndarray:
    """A centred moving average over ±half_window samples (zero phase); NaN
    where the window leaves the data or meets a NaN."""
    w = 2 * half_window + 1
    out = np.full(len(x), np.nan)
    if len(x) >= w:
        out[half_window : len(x) - half_window] = np.convolve(x, np.ones(w) / w, mode="valid")
    return out


def noise_and_lag(
    est: np.ndarray, ref: np.ndarray, mask: np.ndarray, T: float, smooth_half_window: int = 25
) -> Dict[str, float]:
    """lag_s: the delay d of the estimate behind the reference, where the two
    agree best once both are smoothed by the same zero-phase average (which
    keeps the delay and removes the noise); noise: RMS(est(t) - ref(t - d)),
    what no delay explains; rms: RMS(est - ref) as they are."""
    L = MAX_LAG_PERIODS
    se, sr = _smooth(est, smooth_half_window), _smooth(ref, smooth_half_window)
    k = np.flatnonzero(mask[L:] & np.isfinite(se[L:])) + L
    for s in range(L + 1):
        k = k[np.isfinite(sr[k - s])]
    if not len(k):
        return {"rms": math.nan, "noise": math.nan, "lag_s": math.nan}
    r = np.array([float(np.mean((se[k] - sr[k - s]) ** 2)) for s in range(L + 1)])
    b = int(np.argmin(r))
    frac = 0.0
    if 0 < b < L:
        den = r[b - 1] - 2 * r[b] + r[b + 1]
        frac = 0.5 * (r[b - 1] - r[b + 1]) / den if den > 0 else 0.0
    d = b + frac
    idx = np.arange(len(ref), dtype=float)
    ok = np.isfinite(ref)
    delayed = np.interp(idx - d, idx[ok], ref[ok])
    m = mask & np.isfinite(est) & ok
    m[:L] = False
    return {
        "rms": math.sqrt(float(np.mean((est[m] - ref[m]) ** 2))),
        "noise": math.sqrt(float(np.mean((est[m] - delayed[m]) ** 2))),
        "lag_s": d * T,
    }


def compare(
    recs: np.ndarray,
    cfg: Config,
    t_from: Optional[float] = None,
    t_to: Optional[float] = None,
    half_window_s: float = 0.025,
) -> Dict[str, Any]:
    """Every method replayed over the records, with its noise and lag per
    joint against the zero-phase reference (and the true velocity where the
    records have true positions).  The run's own method is replayed too:
    ``replay_error`` is how far that replay is from the recorded estimate
    (0 up to rounding when the records are complete and the config is the
    run's)."""
    T = float(cfg.loop.period_s)
    n = len(recs)
    t = np.asarray(recs["t"], float)
    mask = np.ones(n, bool)
    if t_from is not None:
        mask &= t >= t_from
    if t_to is not None:
        mask &= t <= t_to
    mask &= np.isfinite(recs["q1_m"]) & np.isfinite(recs["q2_m"])
    W = max(1, int(round(half_window_s / T)))
    refs: Dict[str, List[np.ndarray]] = {
        "zero_phase": [zero_phase(np.asarray(recs[c], float), T, W) for c in ("q1_m", "q2_m")]
    }
    if np.isfinite(recs["q1"]).all() and np.isfinite(recs["q2"]).all():
        refs["true"] = [true_velocity(np.asarray(recs[c], float), T) for c in ("q1", "q2")]
    own = replay(recs, cfg)
    recorded = np.stack([recs["dq1_est"], recs["dq2_est"]], axis=1)
    ok = np.isfinite(recorded).all(axis=1)
    replay_error = float(np.max(np.abs(own[ok] - recorded[ok]))) if ok.any() else math.nan
    methods: Dict[str, Any] = {}
    for name, over in METHODS:
        mcfg = _method_cfg(cfg, over)
        dq = own if describe(mcfg) == describe(cfg) else replay(recs, mcfg)
        entry: Dict[str, Any] = {
            "describe": describe(mcfg),
            "run's own": describe(mcfg) == describe(cfg),
        }
        for rname, rv in refs.items():
            entry[rname] = [noise_and_lag(dq[:, j], rv[j], mask, T) for j in range(2)]
        methods[name] = entry
    return {
        "records": int(mask.sum()),
        "period_s": T,
        "reference_half_window_s": W * T,
        "resolution_rad": _resolution(cfg),
        "run_method": describe(cfg),
        "replay_error_rad_s": replay_error,
        "methods": methods,
    }


def _resolution(cfg: Config) -> List[float]:

    return kalman.resolution_rad(cfg)


def format_table(res: Dict[str, Any]) -> str:
    refs = [r for r in ("true", "zero_phase") if r in next(iter(res["methods"].values()))]
    d = res["resolution_rad"]
    cpr = [f"{2 * math.pi / x:.0f}" if x else "exact" for x in d]
    lines = [
        f"{res['records']} records, T = {res['period_s'] * 1e3:g} ms, encoders "
        f"[{cpr[0]}, {cpr[1]}] counts/rev; the run used: {res['run_method']} "
        f"(its replay differs from the records by {res['replay_error_rad_s']:.1e} rad/s)"
    ]
    for r in refs:
        what = (
            "the true velocity (central difference of the true positions)"
            if r == "true"
            else f"the zero-phase fit over ±{res['reference_half_window_s'] * 1e3:g} ms of "
            "the measured positions (the smoothest; non-causal)"
        )
        lines += [
            "",
            f"against {what}:",
            f"{'method':46} {'noise dq1':>10} {'noise dq2':>10} {'lag dq1':>8} "
            f"{'lag dq2':>8} {'rms dq1':>9} {'rms dq2':>9}",
            f"{'':46} {'rad/s':>10} {'rad/s':>10} {'ms':>8} {'ms':>8} {'rad/s':>9} {'rad/s':>9}",
        ]
        for m in res["methods"].values():
            a, b = m[r]
            label = m["describe"] + (" *" if m["run's own"] else "")
            lines.append(
                f"{label:46} {a['noise']:10.4f} {b['noise']:10.4f} "
                f"{a['lag_s'] * 1e3:8.2f} {b['lag_s'] * 1e3:8.2f} "
                f"{a['rms']:9.4f} {b['rms']:9.4f}"
            )
    lines += [
        "",
        "noise: RMS of the estimate minus the reference delayed by the lag; lag: the "
        "delay that fits best; rms: without the delay.  * the run's own method.",
    ]
    return "\n".join(lines)


def methods_names() -> Sequence[str]:
    return [m for m, _ in METHODS]
