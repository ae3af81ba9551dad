"""What a run of a config will cost, estimated before it starts: the memory
its records take and the work a free-run does, each with a bound.

``furuta-rt run`` keeps every record of the experiment in memory (to judge
it) and a free-run allocates them all at once; the log ring is shared
memory, locked while the loop runs.  So ``check`` and ``run`` refuse, with
a message naming the keys, a config whose records would pass
:data:`MAX_RECORD_BYTES` or whose ring would pass :data:`MAX_RING_BYTES`,
a simulated plant that would ask more than :data:`MAX_STEPS_PER_S` RK4
steps per second of real time, and a free-run past :data:`MAX_FREE_RUN_WORK`
(docs/configs.md, "What check estimates").
"""

from __future__ import annotations

from typing import Any, Dict, List, Tuple

from furuta_rt import recschema
from furuta_rt.config.findings import Finding
from furuta_rt.config.types import Config

#: bytes of one record, from the record schema laid out as C lays out fr_record
#: (furuta_rt.core.RECORD_DTYPE; tests/config holds them equal), so that a new
#: record field changes it without an edit here
RECORD_BYTES = recschema.record_bytes()
#: the records a `run` keeps (a free-run allocates them at once), bytes
MAX_RECORD_BYTES = 512 * 2**20
#: the log ring (POSIX shared memory, locked while the loop runs), bytes
MAX_RING_BYTES = 256 * 2**20
#: RK4 substeps of the simulated plant per second of real time (each about
#: 0.14-0.23 us on the 2-core VM of docs/configs.md: 1e6 per second is at most a
#: quarter of a core)
MAX_STEPS_PER_S = 1_000_000
#: a free-run's work: plant substeps plus one per tick for the rest of it
#: (at most about 0.23 us each there: 5e7 is some 12 s)
MAX_FREE_RUN_WORK = 50_000_000
#: what a unit of work takes at most on that VM, s (docs/configs.md)
WORK_UNIT_S = 0.23e-6
#: what a config is checked for: `check`, a real-time `run`, `run
#: --free-run`, the `daemon` (keeps no records, never free-runs), a `set`
PURPOSES: Tuple[str, ...] = ("check", "run", "free_run", "daemon", "set")


def estimate(cfg: Config, substeps: int) -> Dict[str, Any]:
    """The figures ``check --json`` shows as ``estimate``; ``substeps``: the
    RK4 steps per tick of a plant simulated in the tick, as the backend unit
    says (hw/backends.py ``plant_substeps``: config sits below hw)."""
    period = cfg.loop.period_s
    ticks = int(round(cfg.experiment.duration_s / period)) + 1
    work = ticks * (substeps + 1)
    return {
        "ticks": ticks,
        "record_bytes": ticks * RECORD_BYTES,
        "ring_bytes": cfg.loop.ring_capacity * RECORD_BYTES,
        "plant_steps_per_s": substeps / period,
        "free_run_work": work,
        "free_run_s": work * WORK_UNIT_S,
        "bounds": {
            "record_bytes": MAX_RECORD_BYTES,
            "ring_bytes": MAX_RING_BYTES,
            "plant_steps_per_s": MAX_STEPS_PER_S,
            "free_run_work": MAX_FREE_RUN_WORK,
        },
    }


def _mib(n: float) -> str:
    return f"{n / 2**20:.0f} MiB"


def findings(cfg: Config, purpose: str, substeps: int) -> List[Finding]:
    """Errors for what a run could not afford (see :data:`PURPOSES`): the
    records count for `check` and `run`; a free-run's work is an error for
    `run --free-run` or a config paced free-run, a warning in `check`
    (``substeps``: as :func:`estimate`)."""
    assert purpose in PURPOSES, purpose
    e = estimate(cfg, substeps)
    paced_free = cfg.loop.pacing == "free_run"
    if purpose == "run" and paced_free:
        purpose = "free_run"
    out: List[Finding] = []
    dur, period = cfg.experiment.duration_s, cfg.loop.period_s
    if e["record_bytes"] > MAX_RECORD_BYTES and purpose in ("check", "run", "free_run"):
        most = (MAX_RECORD_BYTES // RECORD_BYTES - 1) * period
        out.append(
            Finding(
                "error",
                "experiment.duration_s",
                dur,
                f"<= {most:.0f} s at loop.period_s = {period:g}: a run keeps "
                f"{RECORD_BYTES} bytes per tick in memory, {_mib(e['record_bytes'])} "
                f"here, at most {_mib(MAX_RECORD_BYTES)}",
            )
        )
    if e["ring_bytes"] > MAX_RING_BYTES:
        out.append(
            Finding(
                "error",
                "loop.ring_capacity",
                cfg.loop.ring_capacity,
                f"<= {MAX_RING_BYTES // RECORD_BYTES} records: the ring is locked "
                f"shared memory, {_mib(e['ring_bytes'])} here, at most "
                f"{_mib(MAX_RING_BYTES)}",
            )
        )
    if e["plant_steps_per_s"] > MAX_STEPS_PER_S:
        out.append(
            Finding(
                "error",
                "plant.substeps",
                cfg.plant.substeps,
                f"<= {int(MAX_STEPS_PER_S * period)} at loop.period_s = {period:g}: "
                f"at most {MAX_STEPS_PER_S:.0e} RK4 steps of the simulated plant "
                "per second",
            )
        )
    if e["free_run_work"] > MAX_FREE_RUN_WORK and purpose in ("check", "free_run"):
        level = "error" if purpose == "free_run" or paced_free else "warning"
        out.append(
            Finding(
                level,
                "experiment.duration_s",
                dur,
                f"a free-run of at most {MAX_FREE_RUN_WORK:.0e} steps (ticks x "
                f"(plant.substeps + 1)); this one is {e['free_run_work']:.2e}, some "
                f"{e['free_run_s']:.0f} s: shorten it or run it in real time",
            )
        )
    return out
