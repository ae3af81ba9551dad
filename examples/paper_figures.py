"""The paper's figures and Table II from one's own runs, through the data API.

    python examples/paper_figures.py RUN [RUN ...] [--dir LOGDIR] [--out DIR]

RUN: a run file, or a name in LOGDIR as `furuta-rt log ls` shows it
(`latest` too).  Writes into DIR (default: .):

* ``tracking.png``: the layout of the paper's Figs. 4-6, each run overlaid:
  q1 with the reference q_d1, the pendulum angle q2, the tracking error e1
  and the applied torque tau over the trajectory time t (first engagement);
* ``indexes.png``: the paper's Fig. 7/8 bars: MAV{e}, RMS{e}, RMS{tau} per run;
* ``table2.csv``: the indexes side by side (``furuta_rt.data.compare``).

Needs pandas and matplotlib (the [data] and [plot] extras).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from furuta_rt import data


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--dir", default=None, help="the log directory of the run names")
    ap.add_argument("--out", default=".", help="where the figures go")
    ap.add_argument("--engagement", type=int, default=1)
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        runs = [data.open_run(r, a.dir) for r in a.runs]
        frames = [r.to_dataframe(engagement=a.engagement) for r in runs]
        table = data.compare(runs, engagement=a.engagement)
    except data.DataError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    fig, ax = plt.subplots(4, 1, sharex=True, figsize=(7, 8))
    for df in frames:
        on = df[df["mode"] == "control"]
        label = f"{df.attrs['run']} ({df.attrs['controller']})"
        ax[0].plot(on["t"], on["q1"], label=label)
        ax[1].plot(on["t"], on["q2"])
        ax[2].plot(on["t"], on["e1"])
        ax[3].plot(on["t"], on["tau"])
    ax[0].plot(on["t"], on["qd1"], "k--", lw=0.8, label="$q_{d1}$")
    units = frames[0].attrs["units"]
    for a_, col, name in zip(ax, ("q1", "q2", "e1", "tau"), ("$q_1$", "$q_2$", "$e_1$", r"$\tau$")):
        a_.set_ylabel(f"{name} [{units[col].split(' ')[0]}]")
        a_.grid(alpha=0.3)
    ax[-1].set_xlabel("t [s]")
    ax[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "tracking.png", dpi=110)
    plt.close(fig)

    keys = ["mav_e", "rms_e", "rms_tau"]
    fig, ax = plt.subplots(1, 3, figsize=(9, 3))
    for a_, k in zip(ax, keys):
        a_.bar(range(len(table)), table[k])
        a_.set_xticks(range(len(table)), [str(i)[-12:] for i in table.index], rotation=30)
        a_.set_title(f"{k} [{table.attrs['units'][k]}]", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "indexes.png", dpi=110)
    plt.close(fig)
    table.to_csv(out / "table2.csv")
    for name in ("tracking.png", "indexes.png", "table2.csv"):
        print(out / name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
