"""The harness shared by the benchmarks that measure what an observer of the
ring (the scope, the Foxglove stream) costs the real-time loop: rounds of a
run alone, the same run with the observer, and cyclictest, one after the
other on the same machine, then the ratio and median lines.

The runs themselves are the caller's (``one_run(with_observer: bool)``
returns the run summary's ``lat``, ``drops`` ... and what the observer saw).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable, Dict, List

import numpy as np
from bench_rt import QS, run_cyclictest

Row = Dict[str, Any]


def bench_env(prefix: str) -> Dict[str, str]:
    """The environment of the runs: their own runtime and log directories."""
    env = dict(os.environ)
    tmp = tempfile.mkdtemp(prefix=prefix)
    env.setdefault("RUNTIME_DIRECTORY", str(Path(tmp) / "run"))
    env.setdefault("LOGS_DIRECTORY", str(Path(tmp) / "logs"))
    return env


def rounds(
    n: int, seconds: float, priority: int, one_run: Callable[[bool], Row], with_what: str
) -> List[Row]:
    """``n`` rounds of: the run alone, the run with the observer, cyclictest
    (when it is installed) at the same priority and interval."""
    exe = shutil.which("cyclictest")
    rows: List[Row] = []
    for i in range(n):
        r: Row = {}
        print(f"round {i + 1}/{n}: run alone, {seconds:g} s ...", flush=True)
        r["without"] = one_run(False)
        print(f"round {i + 1}/{n}: run with {with_what} ...", flush=True)
        r["with"] = one_run(True)
        if exe:
            print(f"round {i + 1}/{n}: cyclictest ...", flush=True)
            r["cyclictest"] = run_cyclictest(exe, seconds, priority, 1000, -1)
        rows.append(r)
    return rows


def ratio_line(r: Row) -> str:
    return f"{'':>5} {'ratio with/alone':18} " + " ".join(
        f"{r['with']['lat'][k] / max(r['without']['lat'][k], 1.0):8.2f}" for k in QS
    )


def median_lines(rows: List[Row], what: str, digits: int) -> List[str]:
    """The median over rounds with / without the observer, against the
    target, and the ring drops of each round."""
    med = {
        k: (
            float(np.median([r["with"]["lat"][k] for r in rows])),
            float(np.median([r["without"]["lat"][k] for r in rows])),
        )
        for k in QS
    }
    return [
        f"median over rounds, with / without {what}: "
        + ", ".join(
            f"{k} {m[0]:.{digits}f}/{m[1]:.{digits}f} = {m[0] / max(m[1], 1.0):.2f}x"
            for k, m in med.items()
        )
        + "   (target p99 < 1.10x; ring drops 0)",
        "ring drops (RT side), without / with: "
        + ", ".join(f"{r['without']['drops']}/{r['with']['drops']}" for r in rows),
    ]
