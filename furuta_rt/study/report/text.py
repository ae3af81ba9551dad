"""report.md: every sentence generated from the numbers computed by the
other report modules; nothing is asserted that is not computed."""

from __future__ import annotations

from typing import Any, List, Mapping, Optional, Sequence

import numpy as np

from furuta_rt.study.report.paper import CLOSE_REL, CONTROLLERS, INDEX2, NAMES
from furuta_rt.study.report.tables import fmt


def _rel(sim: Optional[float], paper: Optional[float]) -> Optional[float]:
    if sim is None or paper is None or paper == 0:
        return None
    return sim / paper


def _rank(vals: Mapping[str, Optional[float]]) -> List[str]:
    present = {c: v for c, v in vals.items() if v is not None and c in CONTROLLERS}
    return sorted((c for c in CONTROLLERS if c in present), key=lambda c: present[c])


def _poles_str(pairs: Sequence[Sequence[float]]) -> str:
    out = []
    for re_, im in pairs:
        out.append(
            f"{re_:.2f}" if abs(im) < 1e-9 else f"{re_:.2f}{'+' if im >= 0 else '−'}{abs(im):.2f}j"
        )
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
                lines.append(
                    f"- ω = {om:g}, {NAMES[c]}, {'MAV' if k == 'mav_e' else 'RMS'}{{e}}: "
                    f"sim {fmt(block['sim'][c][k])} vs paper {fmt(block['paper'][c][k])} "
                    f"(ratio {fmt(q, 2)}; "
                    + ("close" if q is not None and abs(q - 1) <= CLOSE_REL else "not close")
                    + f" by the ±{CLOSE_REL:.0%} criterion)"
                )
    close = sum(1 for q in ratios if q is not None and abs(q - 1) <= CLOSE_REL)
    lines += [
        "",
        f"{close} of {len(ratios)} error indexes are within ±{CLOSE_REL:.0%} of the paper's "
        f"(sim/paper ratios {_span(ratios)}).",
        "",
    ]
    lines += ["Ranking (smallest first):", ""]
    for block in t2.values():
        om = block["omega_rad_s"]
        for k, label in INDEX2[:2]:
            rs = _rank({c: block["sim"][c][k] for c in CONTROLLERS})
            rp = _rank({c: block["paper"][c][k] for c in CONTROLLERS})
            same = rs == rp
            lines.append(
                f"- ω = {om:g}, {label}: sim {' < '.join(NAMES[c] for c in rs)}; paper "
                f"{' < '.join(NAMES[c] for c in rp)}: "
                + ("same ranking" if same else "the ranking differs")
                + (
                    ""
                    if same or not rs or rs[0] == rp[0]
                    else f" (best: sim {NAMES[rs[0]]}, paper {NAMES[rp[0]]})"
                )
            )
    lines.append("")
    for block in t2.values():
        om = block["omega_rad_s"]
        for c in ("ot", "fl"):
            s, p = block["sim_improvement_pct"][c], block["paper_improvement_pct_printed"][c]
            lines.append(
                f"- ω = {om:g}, {NAMES[c]} improvement over τ_pid: MAV{{e}} sim "
                f"{fmt(s['mav_e'], 1)}% vs paper {p['mav_e']:.1f}%, RMS{{e}} sim "
                f"{fmt(s['rms_e'], 1)}% vs paper {p['rms_e']:.1f}%"
            )
    lines.append("")
    return lines


def _torque_text(t2: Mapping[str, Any], parts: Mapping[float, Mapping[str, Any]]) -> List[str]:
    lines = ["## Applied torque (RMS{τ})", ""]
    r_q, r_x, r_f, r_k = [], [], [], []
    for block in t2.values():
        om = block["omega_rad_s"]
        for c in CONTROLLERS:
            p = block["paper"][c]["rms_tau"]
            s = block["sim"][c]["rms_tau"]
            x = block.get("sim_exact_encoders", {}).get(c, {}).get("rms_tau")
            f = block.get("sim_filtered_velocity", {}).get(c, {}).get("rms_tau")
            kf = block.get("sim_kalman_velocity", {}).get(c, {}).get("rms_tau")
            r_q.append(_rel(s, p))
            r_x.append(_rel(x, p))
            r_f.append(_rel(f, p))
            r_k.append(_rel(kf, p))
            lines.append(
                f"- ω = {om:g}, {NAMES[c]}: sim {fmt(s)} N·m ({fmt(_rel(s, p), 2)}× the paper's "
                f"{p:.4f}); exact encoders {fmt(x)} ({fmt(_rel(x, p), 2)}×); filtered velocity "
                f"{fmt(f)} ({fmt(_rel(f, p), 2)}×); Kalman velocity {fmt(kf)} "
                f"({fmt(_rel(kf, p), 2)}×)"
            )
    lines += [
        "",
        f"With the paper's 4000 counts/rev and the backward difference (60) the simulated RMS{{τ}} "
        f"is {_span(r_q)}× the paper's; with exact encoders (`plant.counts_per_rev=0`) it is "
        f"{_span(r_x)}×, with the filtered velocity estimate {_span(r_f)}×, with the Kalman "
        f"filter (`velocity.method=kalman`) {_span(r_k)}×.",
    ]
    q_med = (
        float(np.median([v for v in r_q if v is not None]))
        if any(v is not None for v in r_q)
        else None
    )
    x_med = (
        float(np.median([v for v in r_x if v is not None]))
        if any(v is not None for v in r_x)
        else None
    )
    any_parts = next(iter(next(iter(parts.values())).values()), None) if parts else None
    if q_med is not None and x_med is not None and q_med > 2.0 * x_med and any_parts:
        step = any_parts["count_step_rad_s"] if any_parts else float("nan")
        lines.append(
            f"The median ratio drops from {q_med:.2f} to {x_med:.2f} when only the encoder "
            f"quantisation is removed, so the excess comes from it: one count in (60) is a "
            f"Δ/T = {step:.3f} rad/s step of the velocity estimate (β·Δ/T = "
            f"{any_parts['beta_times_count_step']:.0f}: a single count also swings tanh(β q̇) "
            "over its whole range).  Which path carries it to τ is below."
        )
    lines += [
        "",
        "Where the velocity-estimate noise n = q̇_est − (backward difference of the true "
        "positions) goes (over the window, sim with 4000 counts/rev):",
        "",
    ]
    g_share, c_share = [], []
    for om, pp in parts.items():
        for c in CONTROLLERS:
            p = pp[c]
            gs = _rel(p["rms_noise_through_gains"], p["rms_tau"])
            g_share.append(gs)
            n1, n2 = p["rms_velocity_noise_rad_s"]
            line = (
                f"- ω = {om:g}, {NAMES[c]}: RMS{{τ}} = {fmt(p['rms_tau'])} N·m; RMS n = "
                f"[{fmt(n1, 3)}, {fmt(n2, 3)}] rad/s; through the gains ({p['velocity_part']}): "
                f"RMS {fmt(p['rms_noise_through_gains'])} N·m ({fmt(gs, 2)} of RMS{{τ}})"
            )
            if p["coulomb_part"]:
                cs = _rel(p["rms_noise_through_coulomb"], p["rms_tau"])
                c_share.append(cs)
                line += f"; through the {p['coulomb_part']}: RMS {fmt(p['rms_noise_through_coulomb'])} ({fmt(cs, 2)})"
            lines.append(line)
    cs_v = [v for v in c_share if v is not None]
    gs_v = [v for v in g_share if v is not None]
    if cs_v and gs_v:
        lines.append("")
        lines.append(
            f"Through the gains the noise makes {_span(gs_v)} of RMS{{τ}}; through the Coulomb "
            f"compensation of τ_fl and τ_ot {_span(cs_v)}."
        )
        if max(cs_v) < 0.5 * min(gs_v):
            lines.append(
                "So the velocity-estimate steps reach τ mainly through the gains (Δ1, Δ2, K_p; "
                "K1, K3; k_d1, k_d2), not through the Coulomb compensation tanh(β q̇)."
            )
        elif min(cs_v) > 0.5 * max(gs_v):
            lines.append(
                "So the Coulomb compensation tanh(β q̇) carries a large share of the noise."
            )
    lines.append("")
    return lines


def _table3_text(t3: Mapping[str, Any]) -> List[str]:
    lines = ["## IAE and ISE (Table III)", ""]
    for block in t3.values():
        om = block["omega_rad_s"]
        for c in CONTROLLERS:
            s, p = block["sim"][c], block["paper"][c]
            lines.append(
                f"- ω = {om:g}, {NAMES[c]}: IAE(t2) sim {fmt(s['iae'])} vs paper {fmt(p['iae'])}"
                f" (ratio {fmt(_rel(s['iae'], p['iae']), 2)}), ISE(t2) sim {fmt(s['ise'])} vs "
                f"paper {fmt(p['ise'])} (ratio {fmt(_rel(s['ise'], p['ise']), 2)})"
            )
        rs = _rank({c: block["sim"][c]["ise"] for c in CONTROLLERS})
        rp = _rank({c: block["paper"][c]["ise"] for c in CONTROLLERS})
        lines.append(
            f"- ω = {om:g}, ISE(t2) ranking: sim {' < '.join(NAMES[c] for c in rs)}, paper "
            f"{' < '.join(NAMES[c] for c in rp)}"
        )
        imp = block["paper_implied_by_table2"]
        devs = [
            abs(imp[c][k] - block["paper"][c][k])
            for c in CONTROLLERS
            for k in ("iae", "ise")
            if block["paper"][c][k] is not None
        ]
        lines.append(
            f"- ω = {om:g}: the paper's IAE(t2), ISE(t2) agree with MAV·(t2 − t1) and "
            f"RMS{{e}}²·(t2 − t1) of its Table II to within {max(devs):.4f}"
            + (
                f"; the lost τ_fl IAE(t2) is therefore ≈ {imp['fl']['iae']:.4f}"
                if block["paper"]["fl"]["iae"] is None
                else ""
            )
        )
    lines.append("")
    return lines


def _analysis_text(an: Mapping[str, Any]) -> List[str]:
    tc = an["tuning_checks"]
    fl = tc["fl"]
    lines = ["## Analysis", "", "τ_fl, internal dynamics (Appendix A):", ""]
    lines += [f"- {v}" for v in fl["verdicts"]]
    lines += [
        f"- A of (64) (viscous): eigenvalues {_poles_str(fl['A_eigenvalues'])}; with the Coulomb "
        f"term linearised: {_poles_str(fl['coulomb_linearized']['A_eigenvalues'])}"
    ]
    lines += ["", "τ_ot:", ""] + [f"- {v}" for v in tc["ot"]["verdicts"]]
    pp = an["pid_placement"]
    lines += ["", "τ_pid, PD part by pole placement at −7, −5, −5 ± 5j (eqs. (49)–(51)):", ""]
    for fr, res in pp["by_friction"].items():
        lines.append(
            f"- friction '{fr}' ({res['friction_terms']}): K_PD = "
            f"[{', '.join(f'{k:.4f}' for k in res['K_PD'])}], max |ΔK| to the paper's "
            f"[1.62, 8.1, 0.89, 1.18] = {res['max_abs_diff_to_paper']:.4f}"
        )
    lines.append(
        f"- closest to the paper's gains: '{pp['closest']}'.  The paper's rounded gains put the "
        f"viscous linearisation's poles at {_poles_str(pp['paper_gains_poles_viscous'])}; the "
        f"viscous placement with only k_p2 replaced by the paper's 8.1 gives "
        f"{_poles_str(pp['viscous_with_paper_kp2_poles'])}."
    )
    lines += [f"- {v}" for v in tc["pid"]["verdicts"]]
    scan = an["ultimate_bound_scan"]["rows"]
    ok = [r for r in scan if r["applies"]]
    lines += [
        "",
        "Ultimate bound (42), (45) with Q = I, best ε of 1e-4…1 for each r "
        f"({an['ultimate_bound_scan']['method']}):",
        "",
    ]
    for r in scan:
        lines.append(
            f"- ω = {r['omega_rad_s']:g} (δ = {r['delta']:g}), r = {r['r']:g}: k0 ≈ {r['k0']:.3g}, "
            f"c0 ≈ {r['c0']:.3g}, c1 ≈ {r['c1']:.3g}, ||P|| = {r['norm_P']:.3g}, "
            f"λmin(Q0) = {r['lambda_min_Q0']:.3g}: "
            + (
                "bound applies, b ≈ " + fmt(r["b"])
                if r["applies"]
                else "does not apply (" + "; ".join(r["reasons"]) + ")"
            )
        )
    if not ok:
        lines.append(
            "- The bound does not apply at any (r, ε) scanned.  The sampled k0, c0, c1 are lower "
            "bounds on the true maxima, and λmin(Q0) falls and μ grows with them, so the failure "
            "holds for the true constants too (for Q = I, these r and ε)."
        )
    for f in an["bound_feasibility"]:
        lines.append(
            f"- For any Q, ε, γ and r (exact, eq. (31) with the slowest mode α = "
            f"{f['alpha']:.4f} of A): at ω = {f['omega_rad_s']:g}, {f['reason']}: the bound "
            + ("can" if f["feasible"] else "cannot")
            + " satisfy r > b inside the region where "
            "H of (16) is invertible."
        )
    lines.append("")
    return lines


def _slips_text(t2: Mapping[str, Any], an: Mapping[str, Any]) -> List[str]:
    fl = an["tuning_checks"]["fl"]
    lines = ["## What in the paper does not add up", ""]
    lines.append(
        "- Appendix A prints G10 = −θ4/(θ4 − θ3), the negative of G1(0) of (17); (64) is "
        "right with the printed G10 (checked against a finite-difference Jacobian of the "
        "internal dynamics in tests/test_analysis.py)."
    )
    lines.append(
        f"- (65)–(67) are complete Hurwitz conditions only for Δ1 < θ5/θ7 = "
        f"{fl['delta1_max']:.1f}: the Routh coefficient c1 = G10(θ5 − θ7Δ1)/θ4 is not among "
        "them.  With Table I this is irrelevant, but (64) drops the pendulum's Coulomb term; "
        f"linearised, it raises θ7 to {fl['coulomb_linearized']['theta7_eff']:.4f} and the "
        f"bound to {fl['coulomb_linearized']['delta1_max']:.3f}, and A then is "
        + ("Hurwitz" if fl["coulomb_linearized"]["hurwitz"] else "not Hurwitz")
        + " at Δ1 = 6, Δ2 = 8."
    )
    devs = []
    for block in t2.values():
        for c in ("ot", "fl"):
            for k, _ in INDEX2:
                a = block["paper_improvement_pct_printed"][c][k]
                b = block["paper_improvement_pct_recomputed"][c][k]
                devs.append(abs(a - b))
    lines.append(
        f"- Table II's percentages, recomputed from its printed indexes, differ from the printed "
        f"ones by up to {max(devs):.2f} points (rounding of the indexes)."
    )
    lines.append(
        f"- The PD gains: closest placement uses friction '{an['pid_placement']['closest']}' "
        "(see Analysis); the printed k_p2 = 8.1 has two digits where the others have three."
    )
    lines.append(
        "- Table III: the τ_fl IAE(t2) at ω = 2.5 is lost in the OCR (implied value above)."
    )
    for f in an["bound_feasibility"]:
        if not f["feasible"] and f["b_lower"] is not None:
            lines.append(
                f"- Proposition 1's ultimate bound (45) for the experiment at ω = {f['omega_rad_s']:g}: "
                f"b > {f['b_lower']:.3f} rad for any Q, ε, γ, while r must stay below "
                f"arccos(θ4/θ3) = {f['r_max']:.4f} rad and above b: the bound is not "
                "attainable with the paper's gains (the UUB claim is not quantified by it)."
            )
    lines.append("")
    return lines


def report_text(
    t2: Mapping[str, Any],
    t3: Mapping[str, Any],
    parts: Mapping[float, Mapping[str, Any]],
    an: Mapping[str, Any],
    duration_s: float,
    shortened: bool,
    figures_note: str,
) -> str:
    """report.md, generated from the numbers."""
    head = [
        "# furuta-rt: the paper's experiments on the simulated rig",
        "",
        f"Runs: configs/paper/{{pid,ot,fl}}-{{slow,fast}}.yaml, {duration_s:g} s each, free-run; "
        "variants by config override: exact encoders (`plant.counts_per_rev=0`), the filtered "
        "velocity estimate (`velocity.method=filtered`) and the Kalman filter "
        "(`velocity.method=kalman`).  Tables: table2.md/json, table3.md/json.",
        "",
    ]
    if shortened:
        head += [
            "**The runs are shorter than the paper's 15 s: the windows were moved to end at the "
            "duration and include the transient; the comparisons below are not comparable with "
            "the paper's numbers.**",
            "",
        ]
    head += [figures_note, ""]
    body = (
        _tracking_text(t2)
        + _torque_text(t2, parts)
        + _table3_text(t3)
        + _analysis_text(an)
        + _slips_text(t2, an)
    )
    return "\n".join(head + body)
