"""Run logs.  For now: a run's records and config as one .npz file."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, Union

import numpy as np

UNITS = {
    "tick": "1", "t": "s", "q1": "rad", "q2": "rad", "q1_m": "rad", "q2_m": "rad",
    "dq1_est": "rad/s", "dq2_est": "rad/s", "qd1": "rad", "dqd1": "rad/s",
    "ddqd1": "rad/s²", "tau": "N·m", "tau_cmd": "N·m", "y": "rad/s",
    "wake_latency_ns": "ns", "compute_ns": "ns", "state": "1", "trip_cause": "1",
    "flags": "1", "overruns": "1",
}


def write_npz(path: Union[str, Path], records: np.ndarray, cfg: Dict[str, Any]) -> None:
    """One array per column, plus the config and units as JSON."""
    cols = {name: np.ascontiguousarray(records[name]) for name in records.dtype.names}
    meta = {"config": cfg, "units": {k: UNITS.get(k, "") for k in cols}}
    np.savez(path, **cols, meta=np.array(json.dumps(meta)))


def read_npz(path: Union[str, Path]) -> Dict[str, Any]:
    with np.load(path) as z:
        out: Dict[str, Any] = {k: z[k] for k in z.files if k != "meta"}
        out["meta"] = json.loads(str(z["meta"]))
    return out
