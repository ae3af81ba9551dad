"""The paper's side of the report: its configurations, its Tables II and III
as printed, and running its six experiments (and their variants) on the
simulated rig."""

from __future__ import annotations

from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import furuta_rt
from furuta_rt import config, controllers
from furuta_rt.engine import experiment


def _paper_dir() -> Path:
    """The paper configs: shipped in the package (setup.py copies configs/
    into it), or the source tree's configs/ in an editable install."""
    here = Path(furuta_rt.__file__).resolve().parent
    for d in (here / "configs" / "paper", here.parent / "configs" / "paper"):
        if (d / "fl-fast.yaml").is_file():
            return d
    return here / "configs" / "paper"  # the error then names the path it looked at


PAPER_DIR = _paper_dir()
#: the controllers in the order of Tables II and III.
CONTROLLERS = controllers.PAPER_KINDS
NAMES = {k: controllers.get(k).symbol for k in CONTROLLERS}
FILE_OF_OMEGA = {1.0: "slow", 2.5: "fast"}
INDEX2 = (("mav_e", "MAV{e} [rad]"), ("rms_e", "RMS{e} [rad]"), ("rms_tau", "RMS{τ} [N·m]"))
INDEX3 = (
    ("iae", "IAE(t2)"),
    ("iae_m", "m"),
    ("iae_b", "b"),
    ("ise", "ISE(t2)"),
    ("ise_m", "m"),
    ("ise_b", "b"),
)
#: agreement with the paper's value is called "close" within this relative difference.
CLOSE_REL = 0.25

#: Table II of the paper: the measured indexes.
PAPER_TABLE2: Dict[float, Dict[str, Dict[str, float]]] = {
    1.0: {
        "pid": {"mav_e": 0.1341, "rms_e": 0.1405, "rms_tau": 0.1360},
        "ot": {"mav_e": 0.0864, "rms_e": 0.0772, "rms_tau": 0.1123},
        "fl": {"mav_e": 0.0656, "rms_e": 0.0567, "rms_tau": 0.1151},
    },
    2.5: {
        "pid": {"mav_e": 0.6863, "rms_e": 0.5858, "rms_tau": 0.5163},
        "ot": {"mav_e": 0.3784, "rms_e": 0.3116, "rms_tau": 0.3891},
        "fl": {"mav_e": 0.3626, "rms_e": 0.3034, "rms_tau": 0.3857},
    },
}
#: Table II of the paper: the printed improvements over tau_pid, %.
PAPER_TABLE2_PCT: Dict[float, Dict[str, Dict[str, float]]] = {
    1.0: {
        "ot": {"mav_e": 35.55, "rms_e": 45.05, "rms_tau": 17.44},
        "fl": {"mav_e": 51.06, "rms_e": 59.65, "rms_tau": 15.40},
    },
    2.5: {
        "ot": {"mav_e": 44.86, "rms_e": 46.80, "rms_tau": 24.64},
        "fl": {"mav_e": 47.16, "rms_e": 48.21, "rms_tau": 25.29},
    },
}
#: Table III of the paper (rows pid, ot, fl; docs/conventions.md); the fl IAE(t2) at ω = 2.5 is lost.
PAPER_TABLE3: Dict[float, Dict[str, Dict[str, Optional[float]]]] = {
    1.0: {
        "pid": dict(zip([k for k, _ in INDEX3], [0.8428, 0.1361, -1.2436, 0.1240, 0.0200, -0.1881]))
    },
    2.5: {
        "pid": dict(zip([k for k, _ in INDEX3], [3.4493, 0.6861, -6.9144, 1.7250, 0.3433, -3.4832]))
    },
}
PAPER_TABLE3[1.0]["ot"] = dict(
    zip([k for k, _ in INDEX3], [0.5432, 0.0790, -0.7140, 0.0374, 0.0051, -0.0476])
)
PAPER_TABLE3[1.0]["fl"] = dict(
    zip([k for k, _ in INDEX3], [0.4124, 0.0671, -0.6073, 0.0202, 0.0033, -0.0308])
)
PAPER_TABLE3[2.5]["ot"] = dict(
    zip([k for k, _ in INDEX3], [1.9017, 0.3835, -3.8598, 0.4881, 0.0990, -0.9992])
)
PAPER_TABLE3[2.5]["fl"] = dict(
    zip([k for k, _ in INDEX3], [None, 0.3683, -3.6749, 0.4626, 0.0945, -0.9411])
)

Runs = Dict[float, Dict[str, experiment.RunResult]]
Cfgs = Dict[float, Dict[str, config.Config]]
#: the variants run besides the paper configuration, as config overrides.
VARIANTS: Dict[str, Tuple[str, ...]] = {
    "exact_encoders": ("plant.counts_per_rev=0",),
    "filtered_velocity": ("velocity.method=filtered",),
    "kalman_velocity": ("velocity.method=kalman",),  # docs/velocity.md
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


def paper_config(
    ctrl: str, omega: float, duration_s: Optional[float] = None, overrides: Sequence[str] = ()
) -> config.Config:
    """configs/paper/{ctrl}-{slow|fast}.yaml with overrides, and the duration (window shrunk to fit)."""
    key = _omega_key(omega)
    cfg = config.load_config(PAPER_DIR / f"{ctrl}-{FILE_OF_OMEGA[key]}.yaml", overrides)
    if duration_s is not None:
        window = shrink_window(cfg.experiment.window_s, duration_s)
        cfg = config.replace(
            cfg,
            {"experiment.duration_s": float(duration_s), "experiment.window_s": window},
            "the report's duration",
        )
    return cfg


def _omega_key(omega: float) -> float:
    for k in FILE_OF_OMEGA:
        if abs(float(omega) - k) < 1e-9:
            return k
    raise ValueError(f"the paper's experiments have ω = 1 or 2.5 rad/s, got {omega!r}")


def run_all(
    omegas: Iterable[float] = (1.0, 2.5),
    duration_s: Optional[float] = None,
    overrides: Sequence[str] = (),
) -> Tuple[Runs, Cfgs]:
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
