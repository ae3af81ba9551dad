"""Tables II and III of the simulation beside the paper's, as JSON-able
dicts and as markdown."""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Tuple

from furuta_rt.study.report.paper import (
    CONTROLLERS,
    INDEX2,
    INDEX3,
    NAMES,
    PAPER_TABLE2,
    PAPER_TABLE2_PCT,
    PAPER_TABLE3,
    Runs,
)

# ---------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------


def num_or_none(v: Any) -> Optional[float]:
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
    return {
        "iae": num_or_none(ix["iae"]),
        "iae_m": num_or_none(ix["iae_fit"]["m"]),
        "iae_b": num_or_none(ix["iae_fit"]["b"]),
        "ise": num_or_none(ix["ise"]),
        "ise_m": num_or_none(ix["ise_fit"]["m"]),
        "ise_b": num_or_none(ix["ise_fit"]["b"]),
    }


def table2(runs: Runs, variants: Mapping[str, Runs]) -> Dict[str, Any]:
    """Table II: MAV{e}, RMS{e}, RMS{τ} simulated and measured, and the improvements over τ_pid."""
    out: Dict[str, Any] = {}
    for om, rr in runs.items():
        sim = {c: {k: num_or_none(rr[c].indexes[k]) for k, _ in INDEX2} for c in CONTROLLERS}
        paper = PAPER_TABLE2[om]
        block: Dict[str, Any] = {
            "omega_rad_s": om,
            "window_s": rr["pid"].indexes["window"],
            "paper_window_s": [8.71, 15.0] if om == 1.0 else [9.97, 15.0],
            "sim": sim,
            "paper": paper,
            "sim_improvement_pct": {
                c: {k: _pct(sim["pid"][k], sim[c][k]) for k, _ in INDEX2} for c in ("ot", "fl")
            },
            "paper_improvement_pct_printed": PAPER_TABLE2_PCT[om],
            "paper_improvement_pct_recomputed": {
                c: {k: _pct(paper["pid"][k], paper[c][k]) for k, _ in INDEX2} for c in ("ot", "fl")
            },
            "state": {c: rr[c].state for c in CONTROLLERS},
        }
        for name, vr in variants.items():
            block[f"sim_{name}"] = {
                c: {k: num_or_none(vr[om][c].indexes[k]) for k, _ in INDEX2} for c in CONTROLLERS
            }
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
            # docs/conventions.md: IAE(t2) = MAV (t2 - t1), ISE(t2) = RMS{e}^2 (t2 - t1)
            "paper_implied_by_table2": {
                c: {"iae": paper2[c]["mav_e"] * span, "ise": paper2[c]["rms_e"] ** 2 * span}
                for c in CONTROLLERS
            },
        }
    return out


def fmt(v: Optional[float], nd: int = 4) -> str:
    return "—" if v is None else f"{v:.{nd}f}"


def fmt_pct(v: Optional[float], p: Optional[float]) -> str:
    return fmt(v) + ("" if p is None else f" ({p:.2f}%)")


def table2_markdown(t2: Mapping[str, Any]) -> str:
    lines = [
        "# Table II: MAV and RMS indexes, simulation beside the paper",
        "",
        "Percentages: improvement over τ_pid, (pid − x)/pid·100, as in the paper.  "
        "sim: the paper configuration on the simulated rig (4000 counts/rev, eq. (60)); "
        "exact encoders: `plant.counts_per_rev=0`; filtered velocity: `velocity.method=filtered`; "
        "kalman velocity: `velocity.method=kalman` (docs/velocity.md).",
        "",
    ]
    for block in t2.values():
        om = block["omega_rad_s"]
        w = block["window_s"]
        lines += [
            f"## ω = {om:g} rad/s, window [{w[0]:g}, {w[1]:g}] s "
            f"(paper: [{block['paper_window_s'][0]:g}, {block['paper_window_s'][1]:g}] s)",
            "",
            "| index | source | τ_pid | τ_ot (%) | τ_fl (%) |",
            "|---|---|---|---|---|",
        ]
        sources: List[Tuple[str, str, Optional[str]]] = [
            ("sim", "sim", "sim_improvement_pct"),
            ("paper", "paper", "paper_improvement_pct_printed"),
        ]
        sources += [
            (k, k[4:].replace("_", " "), None)
            for k in block
            if k.startswith("sim_") and k != "sim_improvement_pct"
        ]
        for key, label in INDEX2:
            for src, name, pct in sources:
                vals = block[src]
                pcts = (
                    block[pct]
                    if pct
                    else {c: {key: _pct(vals["pid"][key], vals[c][key])} for c in ("ot", "fl")}
                )
                lines.append(
                    f"| {label} | {name} | {fmt(vals['pid'][key])} | "
                    f"{fmt_pct(vals['ot'][key], pcts['ot'][key])} | {fmt_pct(vals['fl'][key], pcts['fl'][key])} |"
                )
        lines.append("")
    return "\n".join(lines)


def table3_markdown(t3: Mapping[str, Any]) -> str:
    lines = [
        "# Table III: IAE(t2), ISE(t2) and the best-fit lines l = m t + b",
        "",
        "Paper rows as docs/conventions.md reads the OCR (pid, ot, fl); the τ_fl IAE(t2) entry for "
        "ω = 2.5 is lost (—).",
        "",
    ]
    for block in t3.values():
        om = block["omega_rad_s"]
        w = block["window_s"]
        lines += [
            f"## ω = {om:g} rad/s, window [{w[0]:g}, {w[1]:g}] s",
            "",
            "| controller | source | IAE(t2) | m | b | ISE(t2) | m | b |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c in CONTROLLERS:
            for src in ("sim", "paper"):
                row = block[src][c]
                lines.append(
                    f"| {NAMES[c]} | {src} | " + " | ".join(fmt(row[k]) for k, _ in INDEX3) + " |"
                )
        lost = block["paper_implied_by_table2"]["fl"]["iae"]
        if block["paper"]["fl"]["iae"] is None:
            lines += [
                "",
                f"The lost τ_fl IAE(t2) is implied by Table II as MAV·(t2 − t1) = {lost:.4f}.",
            ]
        lines.append("")
    return "\n".join(lines)
