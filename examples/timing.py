"""A run's loop timing from the data API: the histograms the loop counted
(wake latency, compute time, the I/O round trip where the backend has one)
as a pandas table, and the worst ticks' records.

    python examples/timing.py RUN [--dir LOGDIR]
"""

from __future__ import annotations

import argparse
import sys

import pandas as pd

from furuta_rt import data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--dir", default=None)
    a = ap.parse_args(argv)
    try:
        run = data.open_run(a.run, a.dir)
    except data.DataError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{run.path.name}: timing from {run.timing_source}")
    df = run.to_dataframe()
    for key, h in run.timing.items():
        if not h.get("counts"):
            continue
        table = pd.DataFrame(
            {"from_us": h["edges"][:-1], "to_us": h["edges"][1:], "ticks": h["counts"]}
        )
        print(f"\n{key}: p50 <= {h['p50']:.2f} µs, p99 <= {h['p99']:.2f} µs, max {h['max']:.2f} µs")
        print(table[table["ticks"] > 0].to_string(index=False))
        ticks = [t for t, _ in h["worst"] if t in df.index]
        if ticks:
            print("worst ticks:")
            print(df.loc[ticks, ["t_run", "mode", "wake_latency_us", "compute_us"]].to_string())
    return 0


if __name__ == "__main__":
    sys.exit(main())
