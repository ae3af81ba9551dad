"""The paper report: the six experiments of Sec. VI on the simulated rig,
Tables II and III beside the paper's values, Figs. 4-9, and a text that says
where the simulation agrees with the paper and where it does not.

Every sentence of ``report.md`` is generated from numbers computed here;
nothing is asserted that is not computed.  Figures need matplotlib (the
``[plot]`` extra, Agg backend); without it the tables and the text are still
written and the report says the figures were skipped.

Shortened runs (``duration_s`` below the paper's 15 s, for quick checks)
keep each window's length t2 - t1 but end it at the duration:
[max(0, D - (t2 - t1)), D].  Such windows include the transient and their
numbers are not comparable with the paper's; the report says so.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import analysis, config, experiment, metrics

__all__ = ["PAPER_DIR", "CONTROLLERS", "PAPER_TABLE2", "PAPER_TABLE2_PCT", "PAPER_TABLE3",
           "paper_config", "shrink_window", "run_all", "table2", "table3", "torque_parts",
           "write_figures", "report_text", "write_report"]

#: the paper configurations of the repository.
def _paper_dir() -> Path:
    """The paper configs: shipped in the package (setup.py copies configs/
    into it), or the source tree's configs/ in an editable install."""
    here = Path(__file__).resolve().parent
    for d in (here / "configs" / "paper", here.parent / "configs" / "paper"):
        if (d / "fl-fast.yaml").is_file():
            return d
    return here / "configs" / "paper"  # the error then names the path it looked at


PAPER_DIR = _paper_dir()
#: the controllers in the order of Tables II and III.
CONTROLLERS = ("pid", "ot", "fl")
NAMES = {"pid": "τ_pid", "ot": "τ_ot", "fl": "τ_fl"}
FILE_OF_OMEGA = {1.0: "slow", 2.5: "fast"}
INDEX2 = (("mav_e", "MAV{e} [rad]"), ("rms_e", "RMS{e} [rad]"), ("rms_tau", "RMS{τ} [N·m]"))
INDEX3 = (("iae", "IAE(t2)"), ("iae_m", "m"), ("iae_b", "b"), ("ise", "ISE(t2)"), ("ise_m", "m"),
          ("ise_b", "b"))
#: agreement with the paper's value is called "close" within this relative difference.
CLOSE_REL = 0.25

#: Table II of the paper: the measured indexes.
PAPER_TABLE2: Dict[float, Dict[str, Dict[str, float]]] = {
    1.0: {"pid": {"mav_e": 0.1341, "rms_e": 0.1405, "rms_tau": 0.1360},
          "ot": {"mav_e": 0.0864, "rms_e": 0.0772, "rms_tau": 0.1123},
          "fl": {"mav_e": 0.0656, "rms_e": 0.0567, "rms_tau": 0.1151}},
    2.5: {"pid": {"mav_e": 0.6863, "rms_e": 0.5858, "rms_tau": 0.5163},
          "ot": {"mav_e": 0.3784, "rms_e": 0.3116, "rms_tau": 0.3891},
          "fl": {"mav_e": 0.3626, "rms_e": 0.3034, "rms_tau": 0.3857}},
}
#: Table II of the paper: the printed improvements over tau_pid, %.
PAPER_TABLE2_PCT: Dict[float, Dict[str, Dict[str, float]]] = {
    1.0: {"ot": {"mav_e": 35.55, "rms_e": 45.05, "rms_tau": 17.44},
          "fl": {"mav_e": 51.06, "rms_e": 59.65, "rms_tau": 15.40}},
    2.5: {"ot": {"mav_e": 44.86, "rms_e": 46.80, "rms_tau": 24.64},
          "fl": {"mav_e": 47.16, "rms_e": 48.21, "rms_tau": 25.29}},
}
#: Table III of the paper (rows pid, ot, fl; READING.md); the fl IAE(t2) at ω = 2.5 is lost.
PAPER_TABLE3: Dict[float, Dict[str, Dict[str, Optional[float]]]] = {
    1.0: {"pid": dict(zip([k for k, _ in INDEX3], [0.8428, 0.1361, -1.2436, 0.1240, 0.0200, -0.1881]))},
    2.5: {"pid": dict(zip([k for k, _ in INDEX3], [3.4493, 0.6861, -6.9144, 1.7250, 0.3433, -3.4832]))},
}
PAPER_TABLE3[1.0]["ot"] = dict(zip([k for k, _ in INDEX3], [0.5432, 0.0790, -0.7140, 0.0374, 0.0051, -0.0476]))
PAPER_TABLE3[1.0]["fl"] = dict(zip([k for k, _ in INDEX3], [0.4124, 0.0671, -0.6073, 0.0202, 0.0033, -0.0308]))
PAPER_TABLE3[2.5]["ot"] = dict(zip([k for k, _ in INDEX3], [1.9017, 0.3835, -3.8598, 0.4881, 0.0990, -0.9992]))
PAPER_TABLE3[2.5]["fl"] = dict(zip([k for k, _ in INDEX3], [None, 0.3683, -3.6749, 0.4626, 0.0945, -0.9411]))

Runs = Dict[float, Dict[str, experiment.RunResult]]
Cfgs = Dict[float, Dict[str, Dict[str, Any]]]
#: the variants run besides the paper configuration, as config overrides.
VARIANTS: Dict[str, Tuple[str, ...]] = {
    "exact_encoders": ("plant.counts_per_rev=0",),
    "filtered_velocity": ("velocity.method=filtered",),
}


# ---------------------------------------------------------------------------
# Running the experiments
# ---------------------------------------------------------------------------


def shrink_window(window: Sequence[float], duration_s: float) -> List[float]:
    """[t1, t2] kept if it fits in the run, else the same length ending at ``duration_s``."""
    t1, t2 = float(window[0]), float(window[1])
    if t2 <= duration_s + 1e-12:
        return [t1, t2]
    return [max(0.0, duration_s - (t2 - t1)), float(duration_s)]


def paper_config(ctrl: str, omega: float, duration_s: Optional[float] = None,
                 overrides: Sequence[str] = ()) -> Dict[str, Any]:
    """configs/paper/{ctrl}-{slow|fast}.yaml with overrides, and the duration (window shrunk to fit)."""
    key = _omega_key(omega)
    cfg = config.load_config(PAPER_DIR / f"{ctrl}-{FILE_OF_OMEGA[key]}.yaml", overrides)
    if duration_s is not None:
        cfg["experiment"]["duration_s"] = float(duration_s)
        cfg["experiment"]["window_s"] = shrink_window(cfg["experiment"]["window_s"], duration_s)
    return cfg


def _omega_key(omega: float) -> float:
    for k in FILE_OF_OMEGA:
        if abs(float(omega) - k) < 1e-9:
            return k
    raise ValueError(f"the paper's experiments have ω = 1 or 2.5 rad/s, got {omega!r}")


def run_all(omegas: Iterable[float] = (1.0, 2.5), duration_s: Optional[float] = None,
            overrides: Sequence[str] = ()) -> Tuple[Runs, Cfgs]:
    """Free-run every controller at every ω; returns (runs, configs) keyed [ω][ctrl]."""
    runs: Runs = {}
    cfgs: Cfgs = {}
    for om in omegas:
        key = _omega_key(om)
        runs[key], cfgs[key] = {}, {}
        for ctrl in CONTROLLERS:
            cfg = paper_config(ctrl, key, duration_s, overrides)
            cfgs[key][ctrl] = cfg
            runs[key][ctrl] = experiment.free_run(cfg)
    return runs, cfgs


# ---------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------


def _num(v: Any) -> Optional[float]:
    """A float for JSON: NaN and inf become None."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def _pct(pid: Optional[float], x: Optional[float]) -> Optional[float]:
    """Improvement over tau_pid as the paper computes it: (pid - x) / pid * 100."""
    if pid is None or x is None or pid == 0:
        return None
    return (pid - x) / pid * 100.0


def _flat3(ix: Mapping[str, Any]) -> Dict[str, Optional[float]]:
    return {"iae": _num(ix["iae"]), "iae_m": _num(ix["iae_fit"]["m"]), "iae_b": _num(ix["iae_fit"]["b"]),
            "ise": _num(ix["ise"]), "ise_m": _num(ix["ise_fit"]["m"]), "ise_b": _num(ix["ise_fit"]["b"])}


def table2(runs: Runs, variants: Mapping[str, Runs]) -> Dict[str, Any]:
    """Table II: MAV{e}, RMS{e}, RMS{τ} simulated and measured, and the improvements over τ_pid."""
    out: Dict[str, Any] = {}
    for om, rr in runs.items():
        sim = {c: {k: _num(rr[c].indexes[k]) for k, _ in INDEX2} for c in CONTROLLERS}
        paper = PAPER_TABLE2[om]
        block: Dict[str, Any] = {
            "omega_rad_s": om,
            "window_s": rr["pid"].indexes["window"],
            "paper_window_s": [8.71, 15.0] if om == 1.0 else [9.97, 15.0],
            "sim": sim,
            "paper": paper,
            "sim_improvement_pct": {c: {k: _pct(sim["pid"][k], sim[c][k]) for k, _ in INDEX2}
                                    for c in ("ot", "fl")},
            "paper_improvement_pct_printed": PAPER_TABLE2_PCT[om],
            "paper_improvement_pct_recomputed": {c: {k: _pct(paper["pid"][k], paper[c][k]) for k, _ in INDEX2}
                                                 for c in ("ot", "fl")},
            "state": {c: rr[c].state for c in CONTROLLERS},
        }
        for name, vr in variants.items():
            block[f"sim_{name}"] = {c: {k: _num(vr[om][c].indexes[k]) for k, _ in INDEX2}
                                    for c in CONTROLLERS}
        out[f"omega={om:g}"] = block
    return out


def table3(runs: Runs) -> Dict[str, Any]:
    """Table III: IAE(t2), ISE(t2) and their best-fit lines, simulated and measured."""
    out: Dict[str, Any] = {}
    for om, rr in runs.items():
        paper2 = PAPER_TABLE2[om]
        pw = [8.71, 15.0] if om == 1.0 else [9.97, 15.0]
        span = pw[1] - pw[0]
        out[f"omega={om:g}"] = {
            "omega_rad_s": om,
            "window_s": rr["pid"].indexes["window"],
            "sim": {c: _flat3(rr[c].indexes) for c in CONTROLLERS},
            "paper": PAPER_TABLE3[om],
            # READING.md: IAE(t2) = MAV (t2 - t1), ISE(t2) = RMS{e}^2 (t2 - t1)
            "paper_implied_by_table2": {c: {"iae": paper2[c]["mav_e"] * span,
                                            "ise": paper2[c]["rms_e"] ** 2 * span}
                                        for c in CONTROLLERS},
        }
    return out


def _f(v: Optional[float], nd: int = 4) -> str:
    return "—" if v is None else f"{v:.{nd}f}"


def _fp(v: Optional[float], p: Optional[float]) -> str:
    return _f(v) + ("" if p is None else f" ({p:.2f}%)")


def table2_markdown(t2: Mapping[str, Any]) -> str:
    lines = ["# Table II: MAV and RMS indexes, simulation beside the paper", "",
             "Percentages: improvement over τ_pid, (pid − x)/pid·100, as in the paper.  "
             "sim: the paper configuration on the simulated rig (4000 counts/rev, eq. (60)); "
             "exact encoders: `plant.counts_per_rev=0`; filtered velocity: `velocity.method=filtered`.", ""]
    for block in t2.values():
        om = block["omega_rad_s"]
        w = block["window_s"]
        lines += [f"## ω = {om:g} rad/s, window [{w[0]:g}, {w[1]:g}] s "
                  f"(paper: [{block['paper_window_s'][0]:g}, {block['paper_window_s'][1]:g}] s)", "",
                  "| index | source | τ_pid | τ_ot (%) | τ_fl (%) |", "|---|---|---|---|---|"]
        sources = [("sim", "sim", "sim_improvement_pct"),
                   ("paper", "paper", "paper_improvement_pct_printed")]
        sources += [(k, k[4:].replace("_", " "), None) for k in block if k.startswith("sim_")
                    and k != "sim_improvement_pct"]
        for key, label in INDEX2:
            for src, name, pct in sources:
                vals = block[src]
                pcts = block[pct] if pct else {c: {key: _pct(vals["pid"][key], vals[c][key])}
                                                 for c in ("ot", "fl")}
                lines.append(f"| {label} | {name} | {_f(vals['pid'][key])} | "
                             f"{_fp(vals['ot'][key], pcts['ot'][key])} | {_fp(vals['fl'][key], pcts['fl'][key])} |")
        lines.append("")
    return "\n".join(lines)


def table3_markdown(t3: Mapping[str, Any]) -> str:
    lines = ["# Table III: IAE(t2), ISE(t2) and the best-fit lines l = m t + b", "",
             "Paper rows as READING.md reads the OCR (pid, ot, fl); the τ_fl IAE(t2) entry for "
             "ω = 2.5 is lost (—).", ""]
    for block in t3.values():
        om = block["omega_rad_s"]
        w = block["window_s"]
        lines += [f"## ω = {om:g} rad/s, window [{w[0]:g}, {w[1]:g}] s", "",
                  "| controller | source | IAE(t2) | m | b | ISE(t2) | m | b |",
                  "|---|---|---|---|---|---|---|---|"]
        for c in CONTROLLERS:
            for src in ("sim", "paper"):
                row = block[src][c]
                lines.append(f"| {NAMES[c]} | {src} | " + " | ".join(_f(row[k]) for k, _ in INDEX3) + " |")
        lost = block["paper_implied_by_table2"]["fl"]["iae"]
        if block["paper"]["fl"]["iae"] is None:
            lines += ["", f"The lost τ_fl IAE(t2) is implied by Table II as MAV·(t2 − t1) = {lost:.4f}."]
        lines.append("")
    return "\n".join(lines)


# ---------------------------------------------------------------------------
# What the torque is made of
# ---------------------------------------------------------------------------


def _coulomb_part_fl(th: Sequence[float], beta: float, q2: np.ndarray, dq1: np.ndarray,
                     dq2: np.ndarray) -> np.ndarray:
    """The Coulomb compensation in τ_fl (11): (fz1 + fz2)_Coulomb / (−(gz1 + gz2)), fz_C = −M⁻¹ f_c."""
    s, c = np.sin(q2), np.cos(q2)
    m11, m12, m22 = th[0] + th[1] * s * s, th[2] * c, th[3]
    det = m11 * m22 - m12 * m12
    f1, f2 = th[7] * np.tanh(beta * dq1), th[8] * np.tanh(beta * dq2)
    fz1 = -(m22 * f1 - m12 * f2) / det
    fz2 = -(-m12 * f1 + m11 * f2) / det
    return (fz1 + fz2) / (-analysis.gz_sum(th, q2))


def _ot_G_N(th: Sequence[float], ot: Mapping[str, Any], q2: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """G(q2), N(q2) of (56)."""
    s, c = np.sin(q2), np.cos(q2)
    th_den = th[1] if ot["variant"] == "printed" else th[3]
    m11 = th[0] + th[1] * s * s
    G = (m11 * ot["h"] - th[2] * ot["r_star"]) / (th[2] * ot["h"] * c * c - th_den * ot["r_star"])
    N = (m11 - G * th[2] * c * c) / ot["r_star"]
    return G, N


def _parts(cfg: Mapping[str, Any], q2: np.ndarray, dq1: np.ndarray,
           dq2: np.ndarray) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """(gain × velocity-estimate part, Coulomb-compensation part or None) of the configured τ."""
    th = [float(cfg["model"][f"theta{i}"]) for i in range(1, 10)]
    beta = float(cfg["model"]["beta"])
    ctrl = cfg["controller"]
    if ctrl["kind"] == "fl":
        g = ctrl["fl"]
        den = -analysis.gz_sum(th, q2)
        vel = ((g["delta1"] + g["kp"]) * dq1 + (g["delta2"] + g["kp"]) * dq2) / den
        return vel, _coulomb_part_fl(th, beta, q2, dq1, dq2)
    if ctrl["kind"] == "ot":
        ot = ctrl["ot"]
        G, N = _ot_G_N(th, ot, q2)
        c = np.cos(q2)
        vel = (-ot["k1"] * N * (ot["r_star"] * dq1 + ot["h"] * c * dq2) - N * ot["k3"] * dq2
               + th[5] * dq1 - G * c * th[6] * dq2)
        coul = th[7] * np.tanh(beta * dq1) - G * c * th[8] * np.tanh(beta * dq2)
        return vel, coul
    kd1, kd2 = ctrl["pid"]["k_pd"][2:]
    return kd1 * dq1 + kd2 * dq2, None


PART_NAMES = {
    "fl": ("((Δ1 + K_p) q̇1 + (Δ2 + K_p) q̇2) / (−(g_z1 + g_z2)) of (9)–(11)",
           "Coulomb compensation in f_z1 + f_z2 of (11)"),
    "ot": ("−K1 N (r* q̇1 + h cos q2 q̇2) − K3 N q̇2 + θ6 q̇1 − G cos q2 θ7 q̇2 of (56)",
           "Coulomb compensation θ8 tanh(β q̇1) − G cos q2 θ9 tanh(β q̇2) of (56)"),
    "pid": ("k_d1 q̇1 + k_d2 q̇2 of (49)", None),
}


def torque_parts(result: experiment.RunResult, cfg: Mapping[str, Any]) -> Dict[str, Any]:
    """How much of τ the noise of the velocity estimate makes, and by which path.

    The noise is n = q̇_est − (q_k − q_{k−1})/T of the *true* recorded
    positions (the backward difference of the true positions differs from
    the true velocity by O(T q̈), ~0.01 rad/s here, against the 1.57 rad/s of
    one encoder count).  Over the window, RMS of: τ; n (per joint); the
    gains times n (the part of τ linear in the velocity estimate, with its
    coefficients at the measured q2); and, for τ_fl and τ_ot, the change of
    the Coulomb compensation, c(q̇_est) − c(q̇_true).  Also one encoder count
    in (60), Δ/T, and β Δ/T.
    """
    rec = result.records
    t1, t2 = cfg["experiment"]["window_s"]
    m = metrics.window_mask(rec["t"], t1, t2)
    kind = cfg["controller"]["kind"]
    T = float(cfg["loop"]["period_s"])
    true = [np.diff(rec[k], prepend=rec[k][:1]) / T for k in ("q1", "q2")]
    q2 = rec["q2_m"][m]
    est = (rec["dq1_est"][m], rec["dq2_est"][m])
    tru = (true[0][m], true[1][m])
    v_est, c_est = _parts(cfg, q2, *est)
    v_tru, c_tru = _parts(cfg, q2, *tru)
    tw = rec["t"][m]
    span = t2 - t1

    def rms(v: Optional[np.ndarray]) -> Optional[float]:
        if v is None or len(v) < 2:
            return None
        return _num(math.sqrt(metrics.cumtrapz(tw, v * v)[-1] / span))

    cpr = int(cfg["plant"]["counts_per_rev"])
    step = (2.0 * math.pi / cpr) / T if cpr else 0.0
    vname, cname = PART_NAMES[kind]
    return {
        "velocity_part": vname, "coulomb_part": cname,
        "rms_tau": rms(rec["tau"][m]),
        "rms_velocity_noise_rad_s": [rms(est[0] - tru[0]), rms(est[1] - tru[1])],
        "rms_noise_through_gains": rms(v_est - v_tru),
        "rms_noise_through_coulomb": None if c_est is None else rms(c_est - c_tru),
        "count_step_rad_s": step, "beta_times_count_step": float(cfg["model"]["beta"]) * step,
    }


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
        ax.axvspan(t1, t2, color="0.85", alpha=0.5, lw=0, zorder=0,
                   label="index window" if label else None)

    for name, ylabel, get, title in specs:
        if name == "fig6":  # one panel per controller: three noisy traces would cover each other
            fig, axes = plt.subplots(len(oms), len(CONTROLLERS), figsize=(12, 3.0 * len(oms)),
                                     squeeze=False, sharey="row")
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


# ---------------------------------------------------------------------------
# Analysis block and the text
# ---------------------------------------------------------------------------

PAPER_POLES = (-7.0, -5.0, complex(-5, 5), complex(-5, -5))
PAPER_K_PD = (1.62, 8.1, 0.89, 1.18)


BOUND_RADII = (0.05, 0.2, 0.5)
BOUND_EPS = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)


def _bound_row(th: Sequence[float], beta: float, gains: Mapping[str, float], om: float,
               r: float) -> Dict[str, Any]:
    """The ultimate bound at radius r for q_d1 = sin(ω t), δ = max(1, ω, ω²), best ε of BOUND_EPS.

    Best: the bound applies with the smallest b; else the largest λmin(Q0).
    """
    delta = max(1.0, om, om * om)
    results = [analysis.ultimate_bound(th, beta, gains, r, eps=eps, delta=delta, n_samples=1500, seed=1)
               for eps in BOUND_EPS]

    def score(ub: Dict[str, Any]) -> Tuple[int, float]:
        if ub["applies"]:
            return (1, -float(ub["b"]))
        return (0, float(ub["lambda_min_Q0"]))

    ub = max(results, key=score)
    keep = ("eps", "k0", "c0", "c1", "norm_P", "lambda_min_Q0", "mu", "b", "applies", "reasons", "method")
    return {"omega_rad_s": om, "delta": delta, "r": r, **{k: ub[k] for k in keep}}


def analysis_block(cfgs: Cfgs) -> Dict[str, Any]:
    """Tuning checks of the three paper configurations, the PD placement and an ultimate-bound scan."""
    any_om = next(iter(cfgs))
    c = cfgs[any_om]
    th = [float(c["fl"]["model"][f"theta{i}"]) for i in range(1, 10)]
    beta = float(c["fl"]["model"]["beta"])
    place = {}
    for fr in ("none", "viscous", "full"):
        K = analysis.place_pid(PAPER_POLES, th, beta, fr)
        place[fr] = {"K_PD": [float(k) for k in K],
                     "K_PD_rounded": [float(f"{k:.3g}") for k in K],
                     "max_abs_diff_to_paper": float(np.max(np.abs(K - np.array(PAPER_K_PD)))),
                     "friction_terms": analysis.LIN_FRICTION_TERMS[fr]}
    closest = min(place, key=lambda fr: place[fr]["max_abs_diff_to_paper"])
    viscous_k = np.array(place["viscous"]["K_PD"])
    only_kp2 = viscous_k.copy()
    only_kp2[1] = PAPER_K_PD[1]
    fl = c["fl"]["controller"]["fl"]
    gains = {"kp": fl["kp"], "delta1": fl["delta1"], "delta2": fl["delta2"]}
    scan = [_bound_row(th, beta, gains, om, r) for om in cfgs for r in BOUND_RADII]
    return {
        "tuning_checks": {k: analysis.tuning_checks(c[k]) for k in CONTROLLERS},
        "pid_placement": {"poles": [[p.real, p.imag] for p in map(complex, PAPER_POLES)],
                          "paper_K_PD": list(PAPER_K_PD), "by_friction": place, "closest": closest,
                          "paper_gains_poles_viscous": analysis.eig_pairs(
                              analysis.closed_loop_eigenvalues(th, PAPER_K_PD, beta, "viscous")),
                          "viscous_with_paper_kp2_poles": analysis.eig_pairs(
                              analysis.closed_loop_eigenvalues(th, only_kp2, beta, "viscous"))},
        "bound_feasibility": [{"omega_rad_s": om, **analysis.bound_feasibility(
            th, gains["delta1"], gains["delta2"], om * om * c["fl"]["reference"]["amplitude_rad"], beta)}
            for om in cfgs],
        "ultimate_bound_scan": {"Q": "identity", "eps_grid": list(BOUND_EPS),
                                "method": scan[0]["method"] if scan else "", "rows": scan},
    }


def _rel(sim: Optional[float], paper: Optional[float]) -> Optional[float]:
    if sim is None or paper is None or paper == 0:
        return None
    return sim / paper


def _rank(vals: Mapping[str, Optional[float]]) -> List[str]:
    return sorted((c for c in CONTROLLERS if vals[c] is not None), key=lambda c: vals[c])


def _poles_str(pairs: Sequence[Sequence[float]]) -> str:
    out = []
    for re_, im in pairs:
        out.append(f"{re_:.2f}" if abs(im) < 1e-9 else f"{re_:.2f}{'+' if im >= 0 else '−'}{abs(im):.2f}j")
    return ", ".join(out)


def _span(xs: Sequence[Optional[float]]) -> str:
    v = [x for x in xs if x is not None]
    return "n/a" if not v else f"{min(v):.2f}–{max(v):.2f}"


def _tracking_text(t2: Mapping[str, Any]) -> List[str]:
    lines = ["## Tracking and regulation errors (Table II)", ""]
    ratios = []
    for block in t2.values():
        om = block["omega_rad_s"]
        for c in CONTROLLERS:
            for k in ("mav_e", "rms_e"):
                q = _rel(block["sim"][c][k], block["paper"][c][k])
                ratios.append(q)
                lines.append(f"- ω = {om:g}, {NAMES[c]}, {'MAV' if k == 'mav_e' else 'RMS'}{{e}}: "
                             f"sim {_f(block['sim'][c][k])} vs paper {_f(block['paper'][c][k])} "
                             f"(ratio {_f(q, 2)}; "
                             + ("close" if q is not None and abs(q - 1) <= CLOSE_REL else "not close")
                             + f" by the ±{CLOSE_REL:.0%} criterion)")
    close = sum(1 for q in ratios if q is not None and abs(q - 1) <= CLOSE_REL)
    lines += ["", f"{close} of {len(ratios)} error indexes are within ±{CLOSE_REL:.0%} of the paper's "
              f"(sim/paper ratios {_span(ratios)}).", ""]
    lines += ["Ranking (smallest first):", ""]
    for block in t2.values():
        om = block["omega_rad_s"]
        for k, label in INDEX2[:2]:
            rs = _rank({c: block["sim"][c][k] for c in CONTROLLERS})
            rp = _rank({c: block["paper"][c][k] for c in CONTROLLERS})
            same = rs == rp
            lines.append(f"- ω = {om:g}, {label}: sim {' < '.join(NAMES[c] for c in rs)}; paper "
                         f"{' < '.join(NAMES[c] for c in rp)}: "
                         + ("same ranking" if same else "the ranking differs")
                         + ("" if same or not rs or rs[0] == rp[0] else
                            f" (best: sim {NAMES[rs[0]]}, paper {NAMES[rp[0]]})"))
    lines.append("")
    for block in t2.values():
        om = block["omega_rad_s"]
        for c in ("ot", "fl"):
            s, p = block["sim_improvement_pct"][c], block["paper_improvement_pct_printed"][c]
            lines.append(f"- ω = {om:g}, {NAMES[c]} improvement over τ_pid: MAV{{e}} sim "
                         f"{_f(s['mav_e'], 1)}% vs paper {p['mav_e']:.1f}%, RMS{{e}} sim "
                         f"{_f(s['rms_e'], 1)}% vs paper {p['rms_e']:.1f}%")
    lines.append("")
    return lines


def _torque_text(t2: Mapping[str, Any], parts: Mapping[float, Mapping[str, Any]]) -> List[str]:
    lines = ["## Applied torque (RMS{τ})", ""]
    r_q, r_x, r_f = [], [], []
    for block in t2.values():
        om = block["omega_rad_s"]
        for c in CONTROLLERS:
            p = block["paper"][c]["rms_tau"]
            s = block["sim"][c]["rms_tau"]
            x = block.get("sim_exact_encoders", {}).get(c, {}).get("rms_tau")
            f = block.get("sim_filtered_velocity", {}).get(c, {}).get("rms_tau")
            r_q.append(_rel(s, p))
            r_x.append(_rel(x, p))
            r_f.append(_rel(f, p))
            lines.append(f"- ω = {om:g}, {NAMES[c]}: sim {_f(s)} N·m ({_f(_rel(s, p), 2)}× the paper's "
                         f"{p:.4f}); exact encoders {_f(x)} ({_f(_rel(x, p), 2)}×); filtered velocity "
                         f"{_f(f)} ({_f(_rel(f, p), 2)}×)")
    lines += ["", f"With the paper's 4000 counts/rev and the backward difference (60) the simulated RMS{{τ}} "
              f"is {_span(r_q)}× the paper's; with exact encoders (`plant.counts_per_rev=0`) it is "
              f"{_span(r_x)}×, with the filtered velocity estimate {_span(r_f)}×."]
    q_med = float(np.median([v for v in r_q if v is not None])) if any(v is not None for v in r_q) else None
    x_med = float(np.median([v for v in r_x if v is not None])) if any(v is not None for v in r_x) else None
    any_parts = next(iter(next(iter(parts.values())).values()), None) if parts else None
    if q_med is not None and x_med is not None and q_med > 2.0 * x_med:
        step = any_parts["count_step_rad_s"] if any_parts else float("nan")
        lines.append(f"The median ratio drops from {q_med:.2f} to {x_med:.2f} when only the encoder "
                     f"quantisation is removed, so the excess comes from it: one count in (60) is a "
                     f"Δ/T = {step:.3f} rad/s step of the velocity estimate (β·Δ/T = "
                     f"{any_parts['beta_times_count_step']:.0f}: a single count also swings tanh(β q̇) "
                     "over its whole range).  Which path carries it to τ is below.")
    lines += ["", "Where the velocity-estimate noise n = q̇_est − (backward difference of the true "
              "positions) goes (over the window, sim with 4000 counts/rev):", ""]
    g_share, c_share = [], []
    for om, pp in parts.items():
        for c in CONTROLLERS:
            p = pp[c]
            gs = _rel(p["rms_noise_through_gains"], p["rms_tau"])
            g_share.append(gs)
            n1, n2 = p["rms_velocity_noise_rad_s"]
            line = (f"- ω = {om:g}, {NAMES[c]}: RMS{{τ}} = {_f(p['rms_tau'])} N·m; RMS n = "
                    f"[{_f(n1, 3)}, {_f(n2, 3)}] rad/s; through the gains ({p['velocity_part']}): "
                    f"RMS {_f(p['rms_noise_through_gains'])} N·m ({_f(gs, 2)} of RMS{{τ}})")
            if p["coulomb_part"]:
                cs = _rel(p["rms_noise_through_coulomb"], p["rms_tau"])
                c_share.append(cs)
                line += f"; through the {p['coulomb_part']}: RMS {_f(p['rms_noise_through_coulomb'])} ({_f(cs, 2)})"
            lines.append(line)
    cs_v = [v for v in c_share if v is not None]
    gs_v = [v for v in g_share if v is not None]
    if cs_v and gs_v:
        lines.append("")
        lines.append(f"Through the gains the noise makes {_span(gs_v)} of RMS{{τ}}; through the Coulomb "
                     f"compensation of τ_fl and τ_ot {_span(cs_v)}.")
        if max(cs_v) < 0.5 * min(gs_v):
            lines.append("So the velocity-estimate steps reach τ mainly through the gains (Δ1, Δ2, K_p; "
                         "K1, K3; k_d1, k_d2), not through the Coulomb compensation tanh(β q̇).")
        elif min(cs_v) > 0.5 * max(gs_v):
            lines.append("So the Coulomb compensation tanh(β q̇) carries a large share of the noise.")
    lines.append("")
    return lines


def _table3_text(t3: Mapping[str, Any]) -> List[str]:
    lines = ["## IAE and ISE (Table III)", ""]
    for block in t3.values():
        om = block["omega_rad_s"]
        for c in CONTROLLERS:
            s, p = block["sim"][c], block["paper"][c]
            lines.append(f"- ω = {om:g}, {NAMES[c]}: IAE(t2) sim {_f(s['iae'])} vs paper {_f(p['iae'])}"
                         f" (ratio {_f(_rel(s['iae'], p['iae']), 2)}), ISE(t2) sim {_f(s['ise'])} vs "
                         f"paper {_f(p['ise'])} (ratio {_f(_rel(s['ise'], p['ise']), 2)})")
        rs = _rank({c: block["sim"][c]["ise"] for c in CONTROLLERS})
        rp = _rank({c: block["paper"][c]["ise"] for c in CONTROLLERS})
        lines.append(f"- ω = {om:g}, ISE(t2) ranking: sim {' < '.join(NAMES[c] for c in rs)}, paper "
                     f"{' < '.join(NAMES[c] for c in rp)}")
        imp = block["paper_implied_by_table2"]
        devs = [abs(imp[c][k] - block["paper"][c][k]) for c in CONTROLLERS for k in ("iae", "ise")
                if block["paper"][c][k] is not None]
        lines.append(f"- ω = {om:g}: the paper's IAE(t2), ISE(t2) agree with MAV·(t2 − t1) and "
                     f"RMS{{e}}²·(t2 − t1) of its Table II to within {max(devs):.4f}"
                     + (f"; the lost τ_fl IAE(t2) is therefore ≈ {imp['fl']['iae']:.4f}"
                        if block["paper"]["fl"]["iae"] is None else ""))
    lines.append("")
    return lines


def _analysis_text(an: Mapping[str, Any]) -> List[str]:
    tc = an["tuning_checks"]
    fl = tc["fl"]
    lines = ["## Analysis", "", "τ_fl, internal dynamics (Appendix A):", ""]
    lines += [f"- {v}" for v in fl["verdicts"]]
    lines += [f"- A of (64) (viscous): eigenvalues {_poles_str(fl['A_eigenvalues'])}; with the Coulomb "
              f"term linearised: {_poles_str(fl['coulomb_linearized']['A_eigenvalues'])}"]
    lines += ["", "τ_ot:", ""] + [f"- {v}" for v in tc["ot"]["verdicts"]]
    pp = an["pid_placement"]
    lines += ["", "τ_pid, PD part by pole placement at −7, −5, −5 ± 5j (eqs. (49)–(51)):", ""]
    for fr, res in pp["by_friction"].items():
        lines.append(f"- friction '{fr}' ({res['friction_terms']}): K_PD = "
                     f"[{', '.join(f'{k:.4f}' for k in res['K_PD'])}], max |ΔK| to the paper's "
                     f"[1.62, 8.1, 0.89, 1.18] = {res['max_abs_diff_to_paper']:.4f}")
    lines.append(f"- closest to the paper's gains: '{pp['closest']}'.  The paper's rounded gains put the "
                 f"viscous linearisation's poles at {_poles_str(pp['paper_gains_poles_viscous'])}; the "
                 f"viscous placement with only k_p2 replaced by the paper's 8.1 gives "
                 f"{_poles_str(pp['viscous_with_paper_kp2_poles'])}.")
    lines += [f"- {v}" for v in tc["pid"]["verdicts"]]
    scan = an["ultimate_bound_scan"]["rows"]
    ok = [r for r in scan if r["applies"]]
    lines += ["", "Ultimate bound (42), (45) with Q = I, best ε of 1e-4…1 for each r "
              f"({an['ultimate_bound_scan']['method']}):", ""]
    for r in scan:
        lines.append(f"- ω = {r['omega_rad_s']:g} (δ = {r['delta']:g}), r = {r['r']:g}: k0 ≈ {r['k0']:.3g}, "
                     f"c0 ≈ {r['c0']:.3g}, c1 ≈ {r['c1']:.3g}, ||P|| = {r['norm_P']:.3g}, "
                     f"λmin(Q0) = {r['lambda_min_Q0']:.3g}: "
                     + ("bound applies, b ≈ " + _f(r["b"]) if r["applies"] else
                        "does not apply (" + "; ".join(r["reasons"]) + ")"))
    if not ok:
        lines.append("- The bound does not apply at any (r, ε) scanned.  The sampled k0, c0, c1 are lower "
                     "bounds on the true maxima, and λmin(Q0) falls and μ grows with them, so the failure "
                     "holds for the true constants too (for Q = I, these r and ε).")
    for f in an["bound_feasibility"]:
        lines.append(f"- For any Q, ε, γ and r (exact, eq. (31) with the slowest mode α = "
                     f"{f['alpha']:.4f} of A): at ω = {f['omega_rad_s']:g}, {f['reason']}: the bound "
                     + ("can" if f["feasible"] else "cannot") + " satisfy r > b inside the region where "
                     "H of (16) is invertible.")
    lines.append("")
    return lines


def _slips_text(t2: Mapping[str, Any], an: Mapping[str, Any]) -> List[str]:
    fl = an["tuning_checks"]["fl"]
    lines = ["## What in the paper does not add up", ""]
    lines.append("- Appendix A prints G10 = −θ4/(θ4 − θ3), the negative of G1(0) of (17); (64) is "
                 "right with the printed G10 (checked against a finite-difference Jacobian of the "
                 "internal dynamics in tests/test_analysis.py).")
    lines.append(f"- (65)–(67) are complete Hurwitz conditions only for Δ1 < θ5/θ7 = "
                 f"{fl['delta1_max']:.1f}: the Routh coefficient c1 = G10(θ5 − θ7Δ1)/θ4 is not among "
                 "them.  With Table I this is irrelevant, but (64) drops the pendulum's Coulomb term; "
                 f"linearised, it raises θ7 to {fl['coulomb_linearized']['theta7_eff']:.4f} and the "
                 f"bound to {fl['coulomb_linearized']['delta1_max']:.3f}, and A then is "
                 + ("Hurwitz" if fl["coulomb_linearized"]["hurwitz"] else "not Hurwitz")
                 + f" at Δ1 = 6, Δ2 = 8.")
    devs = []
    for block in t2.values():
        for c in ("ot", "fl"):
            for k, _ in INDEX2:
                a = block["paper_improvement_pct_printed"][c][k]
                b = block["paper_improvement_pct_recomputed"][c][k]
                devs.append(abs(a - b))
    lines.append(f"- Table II's percentages, recomputed from its printed indexes, differ from the printed "
                 f"ones by up to {max(devs):.2f} points (rounding of the indexes).")
    lines.append(f"- The PD gains: closest placement uses friction '{an['pid_placement']['closest']}' "
                 "(see Analysis); the printed k_p2 = 8.1 has two digits where the others have three.")
    lines.append("- Table III: the τ_fl IAE(t2) at ω = 2.5 is lost in the OCR (implied value above).")
    for f in an["bound_feasibility"]:
        if not f["feasible"] and f["b_lower"] is not None:
            lines.append(f"- Proposition 1's ultimate bound (45) for the experiment at ω = {f['omega_rad_s']:g}: "
                         f"b > {f['b_lower']:.3f} rad for any Q, ε, γ, while r must stay below "
                         f"arccos(θ4/θ3) = {f['r_max']:.4f} rad and above b: the bound is not "
                         "attainable with the paper's gains (the UUB claim is not quantified by it).")
    lines.append("")
    return lines


def report_text(t2: Mapping[str, Any], t3: Mapping[str, Any], parts: Mapping[float, Mapping[str, Any]],
                an: Mapping[str, Any], duration_s: float, shortened: bool, figures_note: str) -> str:
    """report.md, generated from the numbers."""
    head = ["# furuta-rt: the paper's experiments on the simulated rig", "",
            f"Runs: configs/paper/{{pid,ot,fl}}-{{slow,fast}}.yaml, {duration_s:g} s each, free-run; "
            "variants by config override: exact encoders (`plant.counts_per_rev=0`) and the filtered "
            "velocity estimate (`velocity.method=filtered`).  Tables: table2.md/json, table3.md/json.",
            ""]
    if shortened:
        head += ["**The runs are shorter than the paper's 15 s: the windows were moved to end at the "
                 "duration and include the transient; the comparisons below are not comparable with "
                 "the paper's numbers.**", ""]
    head += [figures_note, ""]
    body = _tracking_text(t2) + _torque_text(t2, parts) + _table3_text(t3) + _analysis_text(an) \
        + _slips_text(t2, an)
    return "\n".join(head + body)


def _dump(path: Path, obj: Any) -> Path:
    path.write_text(json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n")
    return path


def write_report(out_dir: Union[str, Path], duration_s: Optional[float] = None,
                 omegas: Sequence[float] = (1.0, 2.5)) -> Dict[str, Path]:
    """Run the paper's experiments and write tables, figures and report.md into ``out_dir``.

    ``duration_s`` overrides the 15 s of the paper configs (windows shrink to
    fit, see the module docstring).  Returns {file name: path} of what was
    written; figures are skipped, with a note in report.md, when matplotlib
    is not installed.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs, cfgs = run_all(omegas, duration_s)
    variants = {name: run_all(omegas, duration_s, ov)[0] for name, ov in VARIANTS.items()}
    t2 = table2(runs, variants)
    t3 = table3(runs)
    parts = {om: {c: torque_parts(runs[om][c], cfgs[om][c]) for c in CONTROLLERS} for om in runs}
    an = analysis_block(cfgs)
    paths: Dict[str, Path] = {}
    paths["table2.json"] = _dump(out / "table2.json", t2)
    (out / "table2.md").write_text(table2_markdown(t2) + "\n")
    paths["table2.md"] = out / "table2.md"
    paths["table3.json"] = _dump(out / "table3.json", t3)
    (out / "table3.md").write_text(table3_markdown(t3) + "\n")
    paths["table3.md"] = out / "table3.md"
    paths["analysis.json"] = _dump(out / "analysis.json", {"analysis": an, "torque_parts": {
        f"omega={om:g}": v for om, v in parts.items()}})
    if _have_matplotlib():
        paths.update(write_figures(runs, out))
        note = ("Figures: fig4.png … fig9.png (Figs. 4–9 of the paper, simulated; the index "
                "window shaded).\n\n" + "\n\n".join(
                    f"![Fig. {n}](fig{n}.png)" for n in range(4, 10)))
    else:
        note = ("Figures skipped: matplotlib is not installed (install the `[plot]` extra, "
                "`pip install 'furuta-rt[plot]'`, for fig4.png … fig9.png).")
    dur = duration_s if duration_s is not None else next(iter(next(iter(cfgs.values())).values()))[
        "experiment"]["duration_s"]
    shortened = any(cfgs[om][c]["experiment"]["window_s"] != paper_config(c, om)["experiment"]["window_s"]
                    for om in cfgs for c in CONTROLLERS)
    (out / "report.md").write_text(report_text(t2, t3, parts, an, float(dur), shortened, note) + "\n")
    paths["report.md"] = out / "report.md"
    return paths
