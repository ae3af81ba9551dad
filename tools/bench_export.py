#!/usr/bin/env python3
"""Peak memory and time of `log dump` and `log ls` on a large run log
(issue 21, item 13: a 1.2 M-record log, 173 MB, under 300 MB RSS).

Makes a log of ``--records`` records (blocks of 1000, as the drain writes
them), then runs, each in a child of its own (peak RSS from wait4's
ru_maxrss): `log dump` as csv, json and npz (``--formats``: also mat and
mcap, each a few minutes), `log ls`, and as the reference in the same run,
reading the whole log into memory (what the exports did before, plus their
per-value conversion on top).

    .venv/bin/python tools/bench_export.py --records 1200000
    .venv/bin/python tools/bench_export.py --records 1200000 --formats mat,mcap
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
CHILD = """
import os, sys
pid = os.fork()
if pid == 0:
    try:
        if sys.argv[1] == "--whole":
            from furuta_rt.engine import logs
            logs.read_run(sys.argv[2])
        else:
            from furuta_rt.cli import main
            main(sys.argv[1:])
    except SystemExit as e:
        os._exit(e.code or 0)
    os._exit(0)
_, status, ru = os.wait4(pid, 0)
print(os.waitstatus_to_exitcode(status), ru.ru_maxrss)
"""


def make_log(path: Path, n: int) -> Path:
    from furuta_rt import config
    from furuta_rt.core import RECORD_DTYPE, lib
    from furuta_rt.engine import logs

    w = logs.LogWriter(path, logs.header(config.defaults()))
    for a in range(0, n, 1000):
        r = np.zeros(min(1000, n - a), dtype=RECORD_DTYPE)
        k = np.arange(a, a + len(r))
        r["tick"], r["t"], r["q1"], r["tau"] = k, k * 1e-3, np.sin(k * 1e-3), np.cos(k * 1e-3)
        r["state"] = lib.FR_STATE_ENGAGED
        r["flags"][k == 0] = lib.FR_RECF_ENGAGED
        w.records(r)
    w.event("stop")
    w.close()
    return path


def measure(args: list, env: dict) -> tuple:
    t0 = time.monotonic()
    out = subprocess.run(
        [sys.executable, "-c", CHILD, *args], capture_output=True, text=True, env=env
    )
    rc, kb = out.stdout.split()[-2:]
    return int(rc), int(kb) / 1024, time.monotonic() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=1_200_000)
    ap.add_argument("--formats", default="csv,json,npz")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-export-") as d:
        p = make_log(Path(d) / "run-20260101-000000-fl.frlog", a.records)
        env = {**os.environ, "LOGS_DIRECTORY": d}
        print(f"log: {a.records} records, {p.stat().st_size / 1e6:.0f} MB")
        rows = [("reference: the whole log read into memory", ["--whole", str(p)])]
        for fmt in a.formats.split(","):
            out = Path(d) / f"out.{fmt}"
            rows.append((f"log dump --format {fmt}", ["log", "dump", str(p), "--format", fmt,
                                                      "--out", str(out)]))  # fmt: skip
        rows.append(("log ls", ["log", "ls"]))
        for what, args in rows:
            rc, mb, s = measure(args, env)
            print(f"  {what:45s} peak RSS {mb:7.1f} MB  {s:6.1f} s  exit {rc}")


if __name__ == "__main__":
    main()
