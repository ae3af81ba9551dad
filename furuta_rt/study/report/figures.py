"""Figs. 4-9 of the paper from the simulated runs (matplotlib, Agg)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict

from furuta_rt.engine import metrics
from furuta_rt.study.report.paper import CONTROLLERS, NAMES, Runs

# ---------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------

COLORS = {"fl": "tab:blue", "ot": "tab:green", "pid": "tab:red"}


def _have_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def write_figures(runs: Runs, out_dir: Path) -> Dict[str, Path]:
    """fig4..fig9.png as the paper's (rows: ω = 1 top, ω = 2.5 bottom); needs matplotlib."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    oms = list(runs)
    specs = [
        ("fig4", "q1 [rad]", lambda r: r["q1"], "Fig. 4: arm position q1 and q_d1"),
        ("fig5", "q2 [rad]", lambda r: r["q2"], "Fig. 5: pendulum position q2"),
        ("fig6", "τ [N·m]", lambda r: r["tau"], "Fig. 6: applied torque τ"),
        ("fig7", "e1 [rad]", lambda r: metrics.errors(r)[0], "Fig. 7: tracking error e1"),
        ("fig8", "e2 [rad]", lambda r: metrics.errors(r)[1], "Fig. 8: regulation error e2"),
    ]
    paths: Dict[str, Path] = {}

    def shade(ax: Any, om: float, c: str = "fl", label: bool = True) -> None:
        t1, t2 = runs[om][c].indexes["window"]  # the index window
        ax.axvspan(
            t1, t2, color="0.85", alpha=0.5, lw=0, zorder=0, label="index window" if label else None
        )

    for name, ylabel, get, title in specs:
        if name == "fig6":  # one panel per controller: three noisy traces would cover each other
            fig, axes = plt.subplots(
                len(oms),
                len(CONTROLLERS),
                figsize=(12, 3.0 * len(oms)),
                squeeze=False,
                sharey="row",
            )
            for row, om in enumerate(oms):
                for col, c in enumerate(("fl", "ot", "pid")):
                    ax = axes[row, col]
                    rec = runs[om][c].records
                    ax.plot(rec["t"], rec["tau"], color=COLORS[c], lw=0.4, label=NAMES[c])
                    shade(ax, om, c, label=(row == 0 and col == 0))
                    ax.set_title(f"{NAMES[c]}, ω = {om:g} rad/s", fontsize=9)
                    ax.set_xlabel("t [s]")
                    ax.set_ylabel(ylabel)
                    ax.tick_params(labelleft=True)
                    ax.grid(True, lw=0.3)
            axes[0, 0].legend(fontsize=7, loc="upper right")
            fig.suptitle(title + ", one panel per controller (simulated rig)")
            fig.tight_layout()
            paths[f"{name}.png"] = out_dir / f"{name}.png"
            fig.savefig(paths[f"{name}.png"], dpi=110)
            plt.close(fig)
            continue
        fig, axes = plt.subplots(len(oms), 1, figsize=(8, 3.2 * len(oms)), squeeze=False)
        for ax, om in zip(axes[:, 0], oms):
            for c in ("fl", "ot", "pid"):
                rec = runs[om][c].records
                ax.plot(rec["t"], get(rec), color=COLORS[c], lw=0.8, label=NAMES[c])
            if name == "fig4":
                rec = runs[om]["fl"].records
                ax.plot(rec["t"], rec["qd1"], "k--", lw=0.8, label="q_d1")
            shade(ax, om)
            ax.set_ylabel(ylabel)
            ax.set_xlabel("t [s]")
            ax.set_title(f"ω = {om:g} rad/s", fontsize=9)
            ax.grid(True, lw=0.3)
            ax.legend(fontsize=7, loc="upper right")
        fig.suptitle(title + " (simulated rig)")
        fig.tight_layout()
        paths[f"{name}.png"] = out_dir / f"{name}.png"
        fig.savefig(paths[f"{name}.png"], dpi=110)
        plt.close(fig)
    fig, axes = plt.subplots(len(oms), 2, figsize=(10, 3.2 * len(oms)), squeeze=False)
    for row, om in enumerate(oms):
        for col, key in enumerate(("ise", "iae")):
            ax = axes[row, col]
            for c in ("fl", "ot", "pid"):
                res = runs[om][c]
                t1, t2 = res.indexes["window"]
                cur = metrics.curves(res.records, t1, t2)
                fit = res.indexes[f"{key}_fit"]
                ax.plot(cur["t"], cur[key], color=COLORS[c], lw=1.0, label=NAMES[c])
                if all(math.isfinite(fit[k]) for k in ("m", "b")):
                    ax.plot(cur["t"], fit["m"] * cur["t"] + fit["b"], "--", color=COLORS[c], lw=0.8)
            ax.set_title(f"{key.upper()}(t), ω = {om:g} rad/s", fontsize=9)
            ax.grid(True, lw=0.3)
            ax.legend(fontsize=7, loc="upper left")
            ax.set_xlabel("t [s]")
            ax.set_ylabel(f"{key.upper()} [{'rad²·s' if key == 'ise' else 'rad·s'}]")
    fig.suptitle("Fig. 9: ISE(t) (left) and IAE(t) (right), dashed: best-fit lines (simulated rig)")
    fig.tight_layout()
    paths["fig9.png"] = out_dir / "fig9.png"
    fig.savefig(paths["fig9.png"], dpi=110)
    plt.close(fig)
    return paths
