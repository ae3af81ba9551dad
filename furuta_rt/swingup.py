"""Swing-up runs: the free-run of an experiment that starts from the hanging
pendulum (arming.mode: swing_up), and the swing-up figures of a run's
records (``run --summary-json``'s ``swing_up``).  The swing-up law and the
mode switch are in the C tick (csrc/ctrl_swingup.c, csrc/loop.c); this
module only drives the free-run clock and reads the flags.
"""
from __future__ import annotations

from typing import Any, Dict, List, Tuple

import numpy as np

from . import params
from .core import Loop, lib, records

Config = Dict[str, Any]

#: free-run chunk, ticks (the loop is asked again between chunks)
CHUNK = 500


def _concat(parts: List[np.ndarray]) -> np.ndarray:
    return np.concatenate(parts) if parts else records(0)


def free_run(cfg: Config, loop: Loop) -> Tuple[np.ndarray, float]:
    """Run an armed swing-up loop flat out: until the catch (or
    swing_up.timeout_s, then disarmed), the experiment's N + 1 ticks from
    the catch tick (t = 0), and with swing_up.let_down the let-down until
    the loop disarms.  Returns (records, C wall time)."""
    period = cfg["loop"]["period_s"]
    give_up = int(round(cfg["swing_up"]["timeout_s"] / period))
    parts: List[np.ndarray] = []
    wall = 0.0
    done = 0
    caught_at = -1
    # the arm request is taken at the first tick: the loop is ARMED from there
    while caught_at < 0 and done < give_up and (done == 0 or loop.state == "ARMED"):
        chunk, w = loop.run(min(CHUNK, give_up - done))
        parts.append(chunk)
        wall += w
        hit = np.nonzero(chunk["flags"] & lib.FR_RECF_ENGAGED)[0]
        if len(hit):
            caught_at = done + int(hit[0])
        done += len(chunk)
    if caught_at < 0:
        if loop.state == "ARMED":
            loop.disarm()
            chunk, w = loop.run(1)  # the zero-torque tick that disarms
            parts.append(chunk)
            wall += w
        return _concat(parts), wall
    rest = caught_at + params.n_ticks(cfg) - done
    if rest > 0 and loop.state == "ARMED":
        chunk, w = loop.run(rest)
        parts.append(chunk)
        wall += w
    if cfg["swing_up"]["let_down"] and loop.state == "ARMED":
        loop.let_down()
        limit = int(round(cfg["swing_up"]["let_down_timeout_s"] / period)) + 2
        n = 0
        while loop.state == "ARMED" and n < limit:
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
    period = cfg["loop"]["period_s"]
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
        out["time_to_catch_s"] = float((int(recs["tick"][caught[0]])
                                        - int(recs["tick"][first[0]])) * period)
    if cfg["swing_up"]["let_down"]:
        out["let_down_rested"] = bool(np.count_nonzero(flags & lib.FR_RECF_RESTED))
    return out


def format_summary(s: Dict[str, Any]) -> str:
    """One line for `run`."""
    if not s["caught"]:
        return "  swing-up: not caught" + (f" (|q1| up to {s['q1_max_rad']:.2f} rad)"
                                            if s["q1_max_rad"] is not None else "")
    line = (f"  swing-up: caught after {s['time_to_catch_s']:.2f} s, |q1| <= "
            f"{s['q1_max_rad']:.2f} rad, |tau| <= {s['tau_max_nm']:.2f} N·m")
    if s["falls"]:
        line += f", {s['falls']} fall(s) back to swing-up, {s['catches']} catches"
    if "let_down_rested" in s:
        line += ", let down to rest" if s["let_down_rested"] else ", let-down timed out"
    return line


def demo_config(extra: Tuple[str, ...] = ()) -> Config:
    """The paper's fast tau_fl experiment from the hanging pendulum on the
    rig's encoders (1000 counts/rev) and velocity estimate (50 Hz filtered),
    with the let-down at the end: the report's swing-up-and-track run."""
    from . import config, report

    return config.load_config(report.PAPER_DIR / "fl-fast.yaml", [
        "arming.mode=swing_up", "plant.counts_per_rev=1000", "velocity.method=filtered",
        "plant.initial_state.q2_rad=3.1", "plant.initial_state.q1_rad=0.1",
        "swing_up.let_down=true", *extra])


def write_figure(out_dir: Any, cfg: Config | None = None) -> Dict[str, Any]:
    """One swing-up-and-track run (free-run) as swingup.png (q1 and q_d1,
    q2, tau against the tick time, the swing-up and let-down shaded, the
    catch marked) and its summary as swingup.json.  Needs matplotlib."""
    import json
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from . import experiment

    cfg = cfg or demo_config()
    res = experiment.free_run(cfg)
    r = res.records
    s = summary(cfg, r)
    s["mav_e"] = res.indexes["mav_e"]
    s["window_s"] = cfg["experiment"]["window_s"]
    t = (r["tick"] - r["tick"][0]) * cfg["loop"]["period_s"]
    flags = r["flags"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(t, r["q1"], label="q1")
    ctrl = (flags & (lib.FR_RECF_SWINGUP | lib.FR_RECF_LETDOWN)) == 0
    axes[0].plot(t[ctrl & (r["state"] == lib.FR_STATE_ARMED)],
                 r["qd1"][ctrl & (r["state"] == lib.FR_STATE_ARMED)], "--", label="q_d1")
    axes[1].plot(t, r["q2"], label="q2 (0 upright)")
    axes[2].plot(t, r["tau"], label="τ")
    for ax, unit in zip(axes, ("rad", "rad", "N·m")):
        for mask, color, name in ((flags & lib.FR_RECF_SWINGUP, "tab:orange", "swing-up"),
                                  (flags & lib.FR_RECF_LETDOWN, "tab:green", "let-down")):
            idx = np.nonzero(mask)[0]
            if len(idx):
                ax.axvspan(t[idx[0]], t[idx[-1]], color=color, alpha=0.15, label=name)
        for k in np.nonzero(flags & lib.FR_RECF_CAUGHT)[0]:
            ax.axvline(t[k], color="k", lw=0.8)
        ax.set_ylabel(unit)
        ax.legend(loc="upper right", fontsize=8)
    axes[2].set_xlabel("time since arming [s]")
    tc = s["time_to_catch_s"]
    axes[0].set_title("fl-fast from hanging: swing-up, catch"
                      + (f" after {tc:.2f} s" if tc is not None else " (not caught)")
                      + ", 15 s of tracking, let-down")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    png = out / "swingup.png"
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    (out / "swingup.json").write_text(json.dumps(s, indent=2) + "\n")
    report_md = out / "report.md"
    if report_md.is_file():  # written by `furuta-rt report` just before
        with report_md.open("a") as f:
            f.write("\n## Swing-up from hanging\n\n" + report_section(s) + "\n")
    return {"swingup.png": png, "swingup.json": out / "swingup.json", "summary": s}


def report_section(s: Dict[str, Any]) -> str:
    """The report's paragraph on the swing-up-and-track run, from its numbers."""
    if not s["caught"]:
        return "fl-fast from hanging (swingup.png): the swing-up did not catch the pendulum."
    text = (f"fl-fast from hanging (swingup.png, docs/swing-up.md): caught after "
            f"{s['time_to_catch_s']:.2f} s of swing-up with |q1| <= {s['q1_max_rad']:.2f} rad "
            f"and |τ| <= {s['tau_max_nm']:.2f} N·m; the 15 s experiment then gave MAV{{e}} = "
            f"{s['mav_e']:.4f} rad over [{s['window_s'][0]:g}, {s['window_s'][1]:g}] s")
    if "let_down_rested" in s:
        text += (", and the let-down brought the pendulum to rest" if s["let_down_rested"]
                 else ", and the let-down timed out")
    return text + "."
