"""One's own runs through the paper's lens: the indexes of a run log per
engagement, the paper's figure layout for one run, runs side by side, and
the paper's tables and figures for one's own experiments.

The indexes are computed exactly as ``furuta-rt run`` computes them
(:func:`furuta_rt.experiment.run_window` then
:func:`furuta_rt.experiment.safe_indexes`), over each engagement's records,
so ``log summary`` of a run equals what ``run`` printed for it.  Figures
need matplotlib (the ``[plot]`` extra).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from furuta_rt import config as cfgmod
from furuta_rt.config.types import Config
from furuta_rt.core import lib, trip_name
from furuta_rt.engine import experiment, logs, metrics
from furuta_rt.hw import backends

COLORS = [
    "tab:blue",
    "tab:red",
    "tab:green",
    "tab:purple",
    "tab:orange",
    "tab:brown",
    "tab:pink",
    "tab:olive",
    "tab:cyan",
    "tab:gray",
]


@dataclass
class Study:
    """One run (or one engagement of it) to analyse."""

    label: str
    cfg: Config
    records: np.ndarray  # the engaged ticks, t from 0 (as `run` keeps them)
    window: Tuple[float, float]
    indexes: Dict[str, Any] = field(default_factory=dict)
    source: str = ""
    engagement: int = 1
    end: str = ""  # how the engagement ended: "tripped: q2_limit", "disarmed", "stopped"
    note: str = ""  # why there are no indexes (a window outside the engagement), or ""
    let_down_s: float = 0.0  # the let-down after it, not counted as engaged time
    let_down: Optional[np.ndarray] = None  # its ticks (plotted apart, marked)


def let_down_ticks(seg: np.ndarray) -> np.ndarray:
    """The let-down's ticks of one engagement (FR_RECF_LETDOWN)."""
    return seg[(seg["flags"] & lib.FR_RECF_LETDOWN) != 0]


def break_wraps(t: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """(t, y) with a NaN between samples where y jumps by more than pi (q2
    wrapping at +-pi), so a line plot leaves a gap there, not a vertical line."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    jumps = np.nonzero(np.abs(np.diff(y)) > math.pi)[0] + 1
    if not len(jumps):
        return t, y
    return np.insert(t, jumps, np.nan), np.insert(y, jumps, np.nan)


def controlled(seg: np.ndarray) -> np.ndarray:
    """The ticks under control of one engagement: ENGAGED, and before the
    let-down (the swing-down law after a disarm, FR_RECF_LETDOWN, runs in
    the ENGAGED state but tracks nothing)."""
    eng = seg["state"] == lib.FR_STATE_ENGAGED
    down = np.nonzero(seg["flags"] & lib.FR_RECF_LETDOWN)[0]
    if len(down):
        eng[int(down[0]) :] = False
    return seg[eng]


def let_down_s(seg: np.ndarray, period_s: float) -> float:
    return float(np.count_nonzero(seg["flags"] & lib.FR_RECF_LETDOWN)) * period_s


def window_note(rec: np.ndarray, t1: float, t2: float) -> str:
    """A message when [t1, t2] is not inside the controlled ticks (the
    indexes are then NaN), else ""."""
    if not len(rec):
        return f"no indexes: control was never engaged for the window [{t1:g}, {t2:g}] s"
    end = float(rec["t"][-1])
    if t2 > end + 1e-9 or t1 < -1e-9:
        return (
            f"no indexes: the window [{t1:g}, {t2:g}] s is outside this engagement "
            f"(controlled for [0, {end:.3f}] s); give --window T1 T2 within it"
        )
    return ""


def _cfg_of(run: logs.RunLog) -> Config:
    raw = run.header.get("config")
    if not isinstance(raw, dict):
        raise logs.LogError(f"{run.path}: the header holds no config")
    try:
        return cfgmod.validate(raw, source=f"{run.path} (the config in its header)")
    except cfgmod.ConfigError as e:
        raise logs.LogError(str(e)) from None


def _end_of(seg: np.ndarray) -> str:
    tripped = np.nonzero(seg["flags"] & lib.FR_RECF_TRIPPED)[0]
    if len(tripped):
        return f"tripped: {trip_name(int(seg['trip_cause'][tripped[0]]))}"
    if len(seg) and seg["state"][-1] != lib.FR_STATE_ENGAGED:
        return "disarmed or stopped"
    return "still engaged at the end of the log"


def engagements(
    run: logs.RunLog, window: Optional[Sequence[float]] = None, label: Optional[str] = None
) -> List[Study]:
    """Each engagement of a run log with the paper's indexes over ``window``
    (default: the run's experiment.window_s), t restarting at each."""
    cfg = _cfg_of(run)
    t1, t2 = (
        (float(window[0]), float(window[1]))
        if window
        else tuple(float(x) for x in cfg.experiment.window_s)
    )
    out: List[Study] = []
    segs = logs.engagements(run.records)
    for i, sl in enumerate(segs, start=1):
        seg = run.records[sl]
        # the engaged ticks, as `run` takes them (experiment.run_window also cuts at
        # experiment.duration_s, past every valid window: the indexes are the same)
        rec = controlled(seg)
        name = label or run.path.stem
        ix = experiment.safe_indexes(rec, t1, t2)
        ix.setdefault("positions", "measured" if metrics.uses_measured(rec) else "true")
        out.append(
            Study(
                f"{name}" + (f" #{i}" if len(segs) > 1 else ""),
                cfg,
                rec,
                (t1, t2),
                ix,
                str(run.path),
                i,
                _end_of(seg),
                window_note(rec, t1, t2),
                let_down_s(seg, float(cfg.loop.period_s)),
                let_down_ticks(seg),
            )
        )
    return out


def study_of(
    run: logs.RunLog,
    engagement: int = 1,
    window: Optional[Sequence[float]] = None,
    label: Optional[str] = None,
) -> Study:
    studies = engagements(run, window, label)
    if not studies:
        raise logs.LogError(f"{run.path}: control never engaged in this run (no engagement)")
    if engagement == 0 or not -len(studies) <= engagement <= len(studies):
        raise logs.LogError(
            f"no engagement {engagement}: this run has {len(studies)} "
            "(numbered 1.., or -1 for the last)"
        )
    return studies[engagement - 1 if engagement > 0 else engagement]


def study_of_config(cfg: Config, label: str) -> Study:
    """A config run free on the simulated rig (its run has no log file)."""
    if not backends.virtual_time_ok(cfg):
        raise ValueError(
            f"{label}: not a simulated config that can run free; run it with "
            "`furuta-rt run --config ...` and give its log to --from-logs"
        )
    res = experiment.free_run(cfg)
    t1, t2 = (float(x) for x in cfg.experiment.window_s)
    rec = experiment.run_window(cfg, res.records)
    return Study(
        label,
        cfg,
        rec,
        (t1, t2),
        res.indexes,
        label,
        1,
        f"tripped: {res.trip_cause}" if res.state == "TRIPPED" else "completed",
    )


# ---- tables ----------------------------------------------------------------------------


def _num(v: Any) -> Optional[float]:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def summary_rows(studies: Sequence[Study]) -> List[Dict[str, Any]]:
    rows = []
    for s in studies:
        ix = s.indexes
        rows.append(
            {
                "run": s.label,
                "source": s.source,
                "engagement": s.engagement,
                "controller": s.cfg.controller.kind,
                "omega_rad_s": s.cfg.reference.omega_rad_s,
                "engaged_s": float(s.records["t"][-1]) if len(s.records) else 0.0,
                "window": list(s.window),
                "positions": ix.get("positions", "true"),
                "mav_e": _num(ix["mav_e"]),
                "rms_e": _num(ix["rms_e"]),
                "rms_tau": _num(ix["rms_tau"]),
                "iae": _num(ix["iae"]),
                "ise": _num(ix["ise"]),
                "iae_fit": {k: _num(v) for k, v in ix["iae_fit"].items()},
                "ise_fit": {k: _num(v) for k, v in ix["ise_fit"].items()},
                "end": s.end,
                "note": s.note,
                "let_down_s": s.let_down_s,
            }
        )
    return rows


def _f(v: Optional[float], nd: int = 4) -> str:
    return "–" if v is None else f"{v:.{nd}f}"


def table2_markdown(rows: Sequence[Dict[str, Any]]) -> str:
    """Table II's layout: MAV{e}, RMS{e}, RMS{tau}, one row per run."""
    out = [
        "| run | controller | ω [rad/s] | window [s] | MAV{e} [rad] | RMS{e} [rad] | "
        "RMS{τ} [N·m] | end |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['run']} | {r['controller']} | {r['omega_rad_s']:g} | "
            f"[{r['window'][0]:g}, {r['window'][1]:g}] | {_f(r['mav_e'])} | "
            f"{_f(r['rms_e'])} | {_f(r['rms_tau'])} | {r['end']} |"
        )
    return "\n".join(out)


def table3_markdown(rows: Sequence[Dict[str, Any]]) -> str:
    """Table III's layout: IAE(t2), ISE(t2) and the best-fit lines."""
    out = [
        "| run | IAE(t2) [rad·s] | IAE fit m | IAE fit b | ISE(t2) [rad²·s] | ISE fit m | "
        "ISE fit b |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        out.append(
            f"| {r['run']} | {_f(r['iae'])} | {_f(r['iae_fit']['m'], 5)} | "
            f"{_f(r['iae_fit']['b'], 5)} | {_f(r['ise'])} | {_f(r['ise_fit']['m'], 5)} | "
            f"{_f(r['ise_fit']['b'], 5)} |"
        )
    return "\n".join(out)


def side_by_side(rows: Sequence[Dict[str, Any]]) -> str:
    """The indexes with one column per run (log compare)."""
    names = [r["run"] for r in rows]
    w = max([12] + [len(n) for n in names])
    lines = [f"{'':<22}" + "".join(f"{n:>{w + 2}}" for n in names)]
    spec = [
        ("controller", "", lambda r: r["controller"]),
        ("window [s]", "", lambda r: f"[{r['window'][0]:g}, {r['window'][1]:g}]"),
        ("MAV{e}", "rad", lambda r: _f(r["mav_e"])),
        ("RMS{e}", "rad", lambda r: _f(r["rms_e"])),
        ("RMS{tau}", "N·m", lambda r: _f(r["rms_tau"])),
        ("IAE(t2)", "rad·s", lambda r: _f(r["iae"])),
        ("ISE(t2)", "rad²·s", lambda r: _f(r["ise"])),
        ("IAE fit m", "rad", lambda r: _f(r["iae_fit"]["m"], 5)),
        ("ISE fit m", "rad²", lambda r: _f(r["ise_fit"]["m"], 5)),
        ("end", "", lambda r: r["end"]),
    ]
    for name, unit, get in spec:
        head = f"{name} [{unit}]" if unit else name
        lines.append(f"{head:<22}" + "".join(f"{str(get(r)):>{w + 2}}" for r in rows))
    return "\n".join(lines)


# ---- figures -------------------------------------------------------------------------


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _shade(ax: Any, window: Tuple[float, float], label: bool) -> None:
    ax.axvspan(
        window[0],
        window[1],
        color="0.85",
        alpha=0.5,
        lw=0,
        label="index window" if label else None,
        zorder=0,
    )


PANELS = [
    ("q1 [rad]", lambda r: r["q1_m"] if metrics.uses_measured(r) else r["q1"], "arm position q1"),
    (
        "q2 [rad]",
        lambda r: r["q2_m"] if metrics.uses_measured(r) else r["q2"],
        "pendulum position q2",
    ),
    ("e1 [rad]", lambda r: metrics.errors(r)[0], "tracking error e1 = q_d1 − q1"),
    ("τ [N·m]", lambda r: r["tau"], "applied torque τ"),
]


def plot_runs(studies: Sequence[Study], out: Union[str, Path], title: str = "") -> Path:
    """The paper's figure layout for one run (or runs overlaid): q1 with
    q_d1, q2, e1, τ against t, the index window shaded.  τ of several runs
    gets one panel per run, so noisy traces do not cover each other."""
    plt = _plt()
    fig = figure_runs(studies, title)
    p = Path(out)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def _mark_let_down(ax: Any, s: Study, k: int, first: bool) -> None:
    """The let-down's ticks after the engagement: grey, its span hatched."""
    d = s.let_down
    if d is None or not len(d):
        return
    t = d["t"]
    if k < 3:
        ax.plot(*break_wraps(t, PANELS[k][1](d)), color="0.45", lw=0.8, ls=":")
    else:
        ax.plot(t, d["tau"], color="0.45", lw=0.5, ls=":")
    ax.axvspan(
        float(t[0]), float(t[-1]), color="0.6", alpha=0.15, hatch="//", lw=0,
        label="let-down (not indexed)" if first else None, zorder=0,
    )  # fmt: skip


def figure_runs(studies: Sequence[Study], title: str = "") -> Any:
    """The figure of :func:`plot_runs` (matplotlib), not yet saved."""
    plt = _plt()
    n_tau = len(studies) if len(studies) > 1 else 1
    rows = 3 + n_tau
    fig, axes = plt.subplots(rows, 1, figsize=(9, 2.2 * rows), sharex=True, squeeze=False)
    ax = axes[:, 0]
    for i, s in enumerate(studies):
        c = COLORS[i % len(COLORS)]
        r = s.records
        for k, (_, get, _name) in enumerate(PANELS[:3]):
            # q2 wraps at +-pi: a gap there, not a vertical line across the panel
            ax[k].plot(*break_wraps(r["t"], get(r)), color=c, lw=0.9, label=s.label)
            _mark_let_down(ax[k], s, k, first=i == 0 and k == 0)
        if i == 0 or len(studies) > 1:
            ax[0].plot(
                r["t"],
                r["qd1"],
                "--",
                color="k" if len(studies) == 1 else c,
                lw=0.8,
                label="q_d1" if len(studies) == 1 else f"q_d1 ({s.label})",
            )
        tau_ax = ax[3 + (i if len(studies) > 1 else 0)]
        tau_ax.plot(r["t"], r["tau"], color=c, lw=0.5, label=s.label)
        _mark_let_down(tau_ax, s, 3, first=False)
        if s.note:  # an empty window: say so on the figure, not an empty shade
            ax[0].text(
                0.01, 0.04 + 0.1 * i, f"{s.label}: {s.note}", transform=ax[0].transAxes,
                fontsize=7, color="#c62828", va="bottom",
            )  # fmt: skip
    for k, a in enumerate(ax):
        label, name = (PANELS[min(k, 3)][0], PANELS[min(k, 3)][2])
        a.set_ylabel(label)
        a.set_title(
            name + (f" ({studies[k - 3].label})" if k >= 3 and len(studies) > 1 else ""), fontsize=9
        )
        win = studies[min(max(k - 3, 0), len(studies) - 1)].window
        _shade(a, win, k == 0)
        a.grid(True, lw=0.3)
        a.legend(fontsize=7, loc="upper right")
        a.set_xlabel("t [s] (from engagement)")
        a.tick_params(labelbottom=True)
    fig.suptitle(title or ", ".join(s.label for s in studies))
    fig.tight_layout()
    return fig


def own_figures(studies: Sequence[Study], out_dir: Path) -> Dict[str, Path]:
    """Figs. 4-9 of the paper for one's own runs (one series per run; Fig. 6
    one panel per run), units on every axis, the index window shaded."""
    plt = _plt()
    paths: Dict[str, Path] = {}
    specs = [
        ("fig4", "q1 [rad]", PANELS[0][1], "Fig. 4: arm position q1 and q_d1"),
        ("fig5", "q2 [rad]", PANELS[1][1], "Fig. 5: pendulum position q2"),
        ("fig7", "e1 [rad]", lambda r: metrics.errors(r)[0], "Fig. 7: tracking error e1"),
        ("fig8", "e2 [rad]", lambda r: metrics.errors(r)[1], "Fig. 8: regulation error e2"),
    ]
    for name, ylabel, get, title in specs:
        fig, ax = plt.subplots(1, 1, figsize=(9, 3.4))
        for i, s in enumerate(studies):
            c = COLORS[i % len(COLORS)]
            ax.plot(s.records["t"], get(s.records), color=c, lw=0.8, label=s.label)
            if name == "fig4":
                ax.plot(
                    s.records["t"],
                    s.records["qd1"],
                    "--",
                    color=c,
                    lw=0.7,
                    alpha=0.8,
                    label=f"q_d1 ({s.label})",
                )
        _shade(ax, studies[0].window, True)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="upper right")
        fig.suptitle(title)
        fig.tight_layout()
        paths[f"{name}.png"] = out_dir / f"{name}.png"
        fig.savefig(paths[f"{name}.png"], dpi=110)
        plt.close(fig)
    fig, axes = plt.subplots(
        len(studies), 1, figsize=(9, 2.2 * len(studies) + 0.6), sharex=True, squeeze=False
    )
    for i, (a, s) in enumerate(zip(axes[:, 0], studies)):
        a.plot(s.records["t"], s.records["tau"], color=COLORS[i % len(COLORS)], lw=0.5)
        _shade(a, s.window, i == 0)
        a.set_ylabel("τ [N·m]")
        a.set_title(s.label, fontsize=9)
        a.set_xlabel("t [s]")
        a.tick_params(labelbottom=True)
        a.grid(True, lw=0.3)
    fig.suptitle("Fig. 6: applied torque τ, one panel per run")
    fig.tight_layout()
    paths["fig6.png"] = out_dir / "fig6.png"
    fig.savefig(paths["fig6.png"], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), squeeze=False)
    for col, (key, unit) in enumerate((("ise", "rad²·s"), ("iae", "rad·s"))):
        a = axes[0, col]
        for i, s in enumerate(studies):
            c = COLORS[i % len(COLORS)]
            try:
                cur = metrics.curves(s.records, *s.window)
            except ValueError:
                continue
            a.plot(cur["t"], cur[key], color=c, lw=1.0, label=s.label)
            fit = s.indexes[f"{key}_fit"]
            if all(math.isfinite(fit[k]) for k in ("m", "b")):
                a.plot(cur["t"], fit["m"] * cur["t"] + fit["b"], "--", color=c, lw=0.8)
        a.set_title(f"{key.upper()}(t) over the index window; dashed: best-fit lines", fontsize=9)
        a.set_xlabel("t [s]")
        a.set_ylabel(f"{key.upper()} [{unit}]")
        a.grid(True, lw=0.3)
        a.legend(fontsize=7, loc="upper left")
    fig.suptitle("Fig. 9: ISE(t) and IAE(t)")
    fig.tight_layout()
    paths["fig9.png"] = out_dir / "fig9.png"
    fig.savefig(paths["fig9.png"], dpi=110)
    plt.close(fig)
    return paths


def write_own_report(out_dir: Union[str, Path], studies: Sequence[Study]) -> Dict[str, Path]:
    """table2/table3 (.md, .json), fig4..fig9.png and report.md for one's runs."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = summary_rows(studies)
    paths: Dict[str, Path] = {}
    t2 = [
        {
            k: r[k]
            for k in (
                "run",
                "source",
                "engagement",
                "controller",
                "omega_rad_s",
                "window",
                "positions",
                "mav_e",
                "rms_e",
                "rms_tau",
                "end",
            )
        }
        for r in rows
    ]
    t3 = [{k: r[k] for k in ("run", "window", "iae", "ise", "iae_fit", "ise_fit")} for r in rows]
    for name, obj, md in (
        ("table2", t2, table2_markdown(rows)),
        ("table3", t3, table3_markdown(rows)),
    ):
        paths[f"{name}.json"] = out / f"{name}.json"
        paths[f"{name}.json"].write_text(json.dumps(obj, indent=2, ensure_ascii=False) + "\n")
        paths[f"{name}.md"] = out / f"{name}.md"
        paths[f"{name}.md"].write_text(md + "\n")
    try:
        figs = own_figures(studies, out)
        note = ""
    except ImportError:
        figs = {}
        note = "Figures skipped: matplotlib is not installed (`pip install 'furuta-rt[plot]'`)."
    paths.update(figs)
    text = [
        "# furuta-rt: the paper's indexes and figures for these runs",
        "",
        "Runs: " + ", ".join(f"{s.label} ({s.source})" for s in studies) + ".",
        "",
        "Indexes as the paper defines them (trapezoidal rule over the samples in the window, "
        "both ends included); e from the true positions in simulation and the measured "
        "ones on hardware.",
        "",
        "## Table II (tracking and torque)",
        "",
        table2_markdown(rows),
        "",
        "## Table III (IAE, ISE and their best-fit lines)",
        "",
        table3_markdown(rows),
        "",
        "## Figures",
        "",
    ]
    if note:
        text.append(note)
    for name, caption in (
        ("fig4", "Fig. 4: q1 and q_d1"),
        ("fig5", "Fig. 5: q2"),
        ("fig6", "Fig. 6: τ, one panel per run"),
        ("fig7", "Fig. 7: e1"),
        ("fig8", "Fig. 8: e2"),
        ("fig9", "Fig. 9: ISE(t) and IAE(t)"),
    ):
        if f"{name}.png" in figs:
            text += [f"![{caption}]({name}.png)", ""]
    paths["report.md"] = out / "report.md"
    paths["report.md"].write_text("\n".join(text) + "\n")
    return paths
