"""The report's swing-up-and-track run: one free-run of fl-fast from the
hanging pendulum, its figure (swingup.png) and paragraph (`report --swing-up`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

import numpy as np

from furuta_rt import config
from furuta_rt.config.types import Config
from furuta_rt.core import lib
from furuta_rt.engine import experiment
from furuta_rt.engine.swingup import summary
from furuta_rt.study.report.paper import PAPER_DIR


def demo_config(extra: Tuple[str, ...] = ()) -> Config:
    """The paper's fast tau_fl experiment from the hanging pendulum on the
    rig's encoders (1000 counts/rev) and velocity estimate (50 Hz filtered),
    with the let-down at the end: the report's swing-up-and-track run."""
    return config.load_config(
        PAPER_DIR / "fl-fast.yaml",
        [
            "arming.mode=swing_up",
            "plant.counts_per_rev=1000",
            "velocity.method=filtered",
            "plant.initial_state.q2_rad=3.1",
            "plant.initial_state.q1_rad=0.1",
            "swing_up.let_down=true",
            *extra,
        ],
    )


def write_figure(out_dir: Any, cfg: Optional[Config] = None) -> Dict[str, Any]:
    """One swing-up-and-track run (free-run) as swingup.png (q1 and q_d1,
    q2, tau against the tick time, the swing-up and let-down shaded, the
    catch marked) and its summary as swingup.json.  Needs matplotlib."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    cfg = cfg or demo_config()
    res = experiment.free_run(cfg)
    r = res.records
    s = summary(cfg, r)
    s["mav_e"] = res.indexes["mav_e"]
    s["window_s"] = cfg.experiment.window_s
    t = (r["tick"] - r["tick"][0]) * cfg.loop.period_s
    flags = r["flags"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    axes[0].plot(t, r["q1"], label="q1")
    ctrl = (flags & (lib.FR_RECF_SWINGUP | lib.FR_RECF_LETDOWN)) == 0
    axes[0].plot(
        t[ctrl & (r["state"] == lib.FR_STATE_ENGAGED)],
        r["qd1"][ctrl & (r["state"] == lib.FR_STATE_ENGAGED)],
        "--",
        label="q_d1",
    )
    axes[1].plot(t, r["q2"], label="q2 (0 upright)")
    axes[2].plot(t, r["tau"], label="τ")
    for ax, unit in zip(axes, ("rad", "rad", "N·m")):
        for mask, color, name in (
            (flags & lib.FR_RECF_SWINGUP, "tab:orange", "swing-up"),
            (flags & lib.FR_RECF_LETDOWN, "tab:green", "let-down"),
        ):
            idx = np.nonzero(mask)[0]
            if len(idx):
                ax.axvspan(t[idx[0]], t[idx[-1]], color=color, alpha=0.15, label=name)
        for k in np.nonzero(flags & lib.FR_RECF_CAUGHT)[0]:
            ax.axvline(t[k], color="k", lw=0.8)
        ax.set_ylabel(unit)
        ax.legend(loc="upper right", fontsize=8)
    axes[2].set_xlabel("time since arming [s]")
    tc = s["time_to_catch_s"]
    axes[0].set_title(
        "fl-fast from hanging: swing-up, catch"
        + (f" after {tc:.2f} s" if tc is not None else " (not caught)")
        + ", 15 s of tracking, let-down"
    )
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
    text = (
        f"fl-fast from hanging (swingup.png, docs/swing-up.md): caught after "
        f"{s['time_to_catch_s']:.2f} s of swing-up with |q1| <= {s['q1_max_rad']:.2f} rad "
        f"and |τ| <= {s['tau_max_nm']:.2f} N·m; the 15 s experiment then gave MAV{{e}} = "
        f"{s['mav_e']:.4f} rad over [{s['window_s'][0]:g}, {s['window_s'][1]:g}] s"
    )
    if "let_down_rested" in s:
        text += (
            ", and the let-down brought the pendulum to rest"
            if s["let_down_rested"]
            else ", and the let-down timed out"
        )
    return text + "."
