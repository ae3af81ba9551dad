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
from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Union

from furuta_rt.study.report.figures import _have_matplotlib, write_figures
from furuta_rt.study.report.findings import analysis_block
from furuta_rt.study.report.paper import (
    CONTROLLERS,
    PAPER_DIR,
    PAPER_TABLE2,
    PAPER_TABLE2_PCT,
    PAPER_TABLE3,
    VARIANTS,
    paper_config,
    run_all,
    shrink_window,
)
from furuta_rt.study.report.parts import torque_parts
from furuta_rt.study.report.tables import (
    table2,
    table2_markdown,
    table3,
    table3_markdown,
)
from furuta_rt.study.report.text import report_text

__all__ = [
    "PAPER_DIR",
    "CONTROLLERS",
    "PAPER_TABLE2",
    "PAPER_TABLE2_PCT",
    "PAPER_TABLE3",
    "paper_config",
    "shrink_window",
    "run_all",
    "table2",
    "table3",
    "torque_parts",
    "write_figures",
    "report_text",
    "write_report",
]


def _dump(path: Path, obj: Any) -> Path:
    path.write_text(json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n")
    return path


def write_report(
    out_dir: Union[str, Path],
    duration_s: Optional[float] = None,
    omegas: Sequence[float] = (1.0, 2.5),
) -> Dict[str, Path]:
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
    paths["analysis.json"] = _dump(
        out / "analysis.json",
        {"analysis": an, "torque_parts": {f"omega={om:g}": v for om, v in parts.items()}},
    )
    if _have_matplotlib():
        paths.update(write_figures(runs, out))
        note = (
            "Figures: fig4.png … fig9.png (Figs. 4–9 of the paper, simulated; the index "
            "window shaded).\n\n" + "\n\n".join(f"![Fig. {n}](fig{n}.png)" for n in range(4, 10))
        )
    else:
        note = (
            "Figures skipped: matplotlib is not installed (install the `[plot]` extra, "
            "`pip install 'furuta-rt[plot]'`, for fig4.png … fig9.png)."
        )
    dur = (
        duration_s
        if duration_s is not None
        else next(iter(next(iter(cfgs.values())).values())).experiment.duration_s
    )
    shortened = any(
        cfgs[om][c].experiment.window_s != paper_config(c, om).experiment.window_s
        for om in cfgs
        for c in CONTROLLERS
    )
    (out / "report.md").write_text(
        report_text(t2, t3, parts, an, float(dur), shortened, note) + "\n"
    )
    paths["report.md"] = out / "report.md"
    return paths
