"""Swing-up runs: the free-run of an experiment that starts from the hanging
pendulum (arming.mode: swing_up), and the swing-up figures of a run's
records (``run --summary-json``'s ``swing_up``).  The swing-up law and the
mode switch are in the C tick (csrc/ctrl_swingup.c, csrc/loop.c); this
module only drives the free-run clock and reads the flags.
"""

from __future__ import annotations

from typing import Any, Dict, List, Tuple

import numpy as np

from furuta_rt import params
from furuta_rt.config.types import Config
from furuta_rt.core import Loop, lib, records
from furuta_rt.hw import backends

#: free-run chunk, ticks (the loop is asked again between chunks)
CHUNK = 500


def _concat(parts: List[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else records(0)


def free_run(cfg: Config, loop: Loop) -> Tuple[np.ndarray, float]:
    """Run an armed swing-up loop flat out: until the catch (or
    swing_up.timeout_s, then disarmed), the experiment's N + 1 ticks from
    the catch tick (t = 0), and with swing_up.let_down the let-down until
    the loop disarms.  Returns (records, C wall time)."""
    period = cfg.loop.period_s
    give_up = int(round(cfg.swing_up.timeout_s / period))
    parts: List[np.ndarray] = []
    wall = 0.0
    done = 0
    caught_at = -1
    # the arm request is taken at the first tick: the loop is ARMED from there
    while caught_at < 0 and done < give_up and (done == 0 or loop.state == "ENGAGED"):
        chunk, w = loop.run(min(CHUNK, give_up - done))
        parts.append(chunk)
        wall += w
        hit = np.nonzero(chunk["flags"] & lib.FR_RECF_ENGAGED)[0]
        if len(hit):
            caught_at = done + int(hit[0])
        done += len(chunk)
    if caught_at < 0:
        if loop.state == "ENGAGED":
            loop.disarm()
            chunk, w = loop.run(1)  # the zero-torque tick that disarms
            parts.append(chunk)
            wall += w
        return _concat(parts), wall
    rest = caught_at + params.n_ticks(cfg) - done
    if rest > 0 and loop.state == "ENGAGED":
        # plant.push: the pendulum's torque on ticks caught_at + p0 .. + n - 1
        p0, n, tau = params.push_ticks(cfg)
        sim = backends.sim_rig(cfg, loop.backend) if n else None
        if n and sim is None:
            raise ValueError("plant.push needs a simulated rig (backend.kind: sim)")
        end = done + rest
        s0 = min(max(caught_at + p0, done), end)
        s1 = min(max(caught_at + p0 + n, done), end)
        for a, b, on in ((done, s0, False), (s0, s1, True), (s1, end, False)):
            if b <= a:
                continue
            if sim is not None:
                sim.held_push(0.0, tau if on else 0.0)
            chunk, w = loop.run(b - a)
            parts.append(chunk)
            wall += w
        if sim is not None:
            sim.held_push(0.0, 0.0)
    if cfg.swing_up.let_down and loop.state == "ENGAGED":
        loop.let_down()
        limit = int(round(cfg.swing_up.let_down_timeout_s / period)) + 2
        n = 0
        while loop.state == "ENGAGED" and n < limit:
            chunk, w = loop.run(min(CHUNK, limit - n))
            parts.append(chunk)
            wall += w
            n += len(chunk)
    return _concat(parts), wall


def summary(cfg: Config, recs: np.ndarray) -> Dict[str, Any]:
    """caught, time_to_catch_s (from the first swing-up tick to the first
    catch), q1_max_rad and tau_max_nm over the swing-up ticks, falls (back
    to swing-up), and with a let-down whether it came to rest."""
    flags = recs["flags"] if len(recs) else np.zeros(0, dtype=np.uint32)
    swing = (flags & lib.FR_RECF_SWINGUP) != 0
    caught = np.nonzero(flags & lib.FR_RECF_CAUGHT)[0]
    period = cfg.loop.period_s
    out: Dict[str, Any] = {
        "caught": bool(len(caught)),
        "time_to_catch_s": None,
        "q1_max_rad": float(np.abs(recs["q1_m"][swing]).max()) if swing.any() else None,
        "tau_max_nm": float(np.abs(recs["tau"][swing]).max()) if swing.any() else None,
        "falls": int(np.count_nonzero(flags & lib.FR_RECF_FELL)),
        "catches": int(len(caught)),
    }
    first = np.nonzero(swing)[0]
    if len(caught) and len(first):
        out["time_to_catch_s"] = float(
            (int(recs["tick"][caught[0]]) - int(recs["tick"][first[0]])) * period
        )
    if cfg.swing_up.let_down:
        out["let_down_rested"] = bool(np.count_nonzero(flags & lib.FR_RECF_RESTED))
    return out


def format_summary(s: Dict[str, Any]) -> str:
    """One line for `run`."""
    if not s["caught"]:
        return "  swing-up: not caught" + (
            f" (|q1| up to {s['q1_max_rad']:.2f} rad)" if s["q1_max_rad"] is not None else ""
        )
    line = (
        f"  swing-up: caught after {s['time_to_catch_s']:.2f} s, |q1| <= "
        f"{s['q1_max_rad']:.2f} rad, |tau| <= {s['tau_max_nm']:.2f} N·m"
    )
    if s["falls"]:
        line += f", {s['falls']} fall(s) back to swing-up, {s['catches']} catches"
    if "let_down_rested" in s:
        line += ", let down to rest" if s["let_down_rested"] else ", let-down timed out"
    return line
