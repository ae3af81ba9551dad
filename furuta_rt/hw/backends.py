"""The backend registry: one unit per ``backend.kind``.

A backend is a unit: its C side behind the I/O interface (``csrc/backend.h``,
``csrc/backend_<kind>.c``) and one module here whose ``KIND``
(:class:`BackendKind`) says everything the Python side knows about it: how it
opens, its encoders' resolution (the Kalman gains are designed for it),
whether it runs on virtual time (free-run and stepped clocks), its safety
facts (does it drive a real amplifier, must a stalled supervisor trip it),
its own config findings, and its commissioning tools.  Nothing outside a
unit branches on the kind: callers ask :func:`get`.

The units are found by their ``KIND`` among the modules of this package
(:func:`registry`, on first use: a unit imports this module for
:class:`BackendKind`).  docs/design.md, "Adding a backend", has the
checklist, and the pattern for a backend whose I/O is asynchronous.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Optional, Protocol

from furuta_rt.config.findings import Finding
from furuta_rt.config.types import Config
from furuta_rt.core import Backend

if TYPE_CHECKING:
    from furuta_rt.hw.calport import Port


def _never(cfg: Config) -> bool:
    return False


def _no_findings(cfg: Config, purpose: str) -> List[Finding]:
    return []


def _no_overrides(cfg: Config) -> Dict[str, Any]:
    return {}


def _no_problem(cfg: Config) -> Optional[str]:
    return None


def _no_lag(cfg: Config) -> int:
    return 0


def _no_plant(cfg: Config) -> int:
    return 0


class SimRig(Protocol):
    """The `furuta-rt sim` verbs, carried out by a simulated rig (the values
    checked already by runtime/simcmd.py).  A verb the rig cannot do raises
    ValueError saying why; a rig whose state lives in a file may raise OSError."""

    def place(self, x: List[float]) -> None:
        """Put it in the state [q1, q2, dq1, dq2] (rad, rad/s)."""

    def push(self, tau_arm_nm: float, tau_pend_nm: float, seconds: float) -> None:
        """An external torque on each joint for ``seconds``."""

    def hold(self, q1: Optional[float], q2: Optional[float]) -> None:
        """A hand holds the arm at q1 and/or the pendulum at q2 (None: free)."""

    def release(self) -> None:
        """Let go of both joints."""

    def stall(self, seconds: float) -> None:
        """The RT thread's next read blocks this long (a stuck driver)."""

    def end_push(self) -> None:
        """A push's ``seconds`` have passed: end it, if the rig does not time
        its pushes itself (the supervisor calls this)."""

    def held_push(self, tau_arm_nm: float, tau_pend_nm: float) -> None:
        """An external torque on each joint from the next tick on, held until
        the next call: exact in ticks on virtual time (plant.push of a free
        run).  ValueError if the rig times its pushes in seconds only."""


def _no_sim_rig(cfg: Config, be: Optional[Backend]) -> Optional[SimRig]:
    return None


@dataclass(frozen=True)
class BackendKind:
    name: str  #: the value of backend.kind
    #: what the CLI calls the I/O of a config, e.g. "simulated rig"
    label: Callable[[Config], str]
    #: open it: (config, starting, calibrated) -> Backend.  ``starting``: for
    #: run/daemon (a simulation may be re-created); ``calibrated=False``
    #: (safe-off, probe): rig values not set yet get stand-ins that do not
    #: change the zero-torque code
    open: Callable[[Config, bool, bool], Backend]
    #: Δ per joint [arm, pendulum] (rad) of its encoders; 0 for exact ones
    resolution_rad: Callable[[Config], List[float]]
    #: its time is simulated, so the free-run and stepped clocks may drive it
    virtual_time: Callable[[Config], bool]
    #: safety fact: it drives a real amplifier (not a simulation)
    drives_hardware: Callable[[Config], bool]
    #: safety fact: a stalled supervisor must trip its loop (safety.heartbeat_timeout_s > 0)
    needs_heartbeat: bool
    #: the many-experiment batch (csrc/batch.c: the C plant, no board) reproduces it
    batchable: bool
    #: its I/O is real work the tick waits on, so the loop times its read +
    #: write (the I/O round trip histogram of the loop's timing,
    #: furuta_rt.runtime.timing); the C side says the same with FR_BK_TIMED_IO
    #: in its ops (csrc/backend.h), and tests/hw/test_backend_units.py holds
    #: the two equal; the serial link's is the round trip it measures itself
    #: (FR_BK_OWN_RTT: command sent -> answer received)
    timed_io: bool = False
    #: its own config findings: (config, purpose of config/budget.py)
    findings: Callable[[Config, str], List[Finding]] = _no_findings
    #: the dotted overrides that make it start with the pendulum hanging
    #: (identification), and why it cannot, if it cannot
    hanging_start: Callable[[Config], Dict[str, Any]] = _no_overrides
    hanging_start_problem: Callable[[Config], Optional[str]] = _no_problem
    #: ticks by which a record's positions precede its tick (sampled with the
    #: previous tick's write)
    read_lag_ticks: Callable[[Config], int] = _no_lag
    #: `hw probe`: (config, seconds, emit) -> summary; None if it has none
    probe: Optional[Callable[[Config, float, Callable[[str], None]], Dict[str, Any]]] = None
    #: the errors that keep `hw probe` from starting (rig values it can do without excepted)
    probe_errors: Callable[[Config], List[Finding]] = lambda cfg: []
    #: `hw calibrate` (hw/calport.py): how the guided procedure (hw/calibrate.py) reads its
    #: encoders outside the loop, applies a short torque pulse and zeroes it,
    #: and where the values go in the snippet; None if it has none
    calibrate: Optional[Port] = None
    #: the simulated rig behind it that takes the `sim` verbs: (config, the
    #: open backend or None when no daemon runs) -> rig, or None if it has none
    #: (a real board; the C plant when no daemon holds it)
    sim_rig: Callable[[Config, Optional[Backend]], Optional[SimRig]] = _no_sim_rig
    #: RK4 steps per tick of a simulated plant integrated inside the loop's own
    #: tick (config/budget.py's plant-step and free-run bounds); 0: none
    plant_substeps: Callable[[Config], int] = _no_plant
    #: it simulates the controllers' own model: the dotted overrides that run a
    #: config on that model exactly (identification's prediction run,
    #: :func:`model_run`), or None for a kind that cannot
    model_run: Optional[Callable[[Config], Dict[str, Any]]] = None


_REGISTRY: Dict[str, BackendKind] = {}


def registry() -> Dict[str, BackendKind]:
    """Every backend kind, by its config name (found on first use)."""
    if not _REGISTRY:
        for m in pkgutil.iter_modules(_package_path()):
            mod = importlib.import_module(f"furuta_rt.hw.{m.name}")
            kind = getattr(mod, "KIND", None)
            if isinstance(kind, BackendKind):
                _REGISTRY[kind.name] = kind
    return _REGISTRY


def _package_path() -> List[str]:
    import furuta_rt.hw as pkg

    return list(pkg.__path__)


def get(name: str) -> BackendKind:
    return registry()[name]


def of(cfg: Config) -> BackendKind:
    """The configured backend's kind."""
    return get(cfg.backend.kind)


def open_backend(cfg: Config, starting: bool = False, calibrated: bool = True) -> Backend:
    """The configured backend (see :attr:`BackendKind.open`)."""
    return of(cfg).open(cfg, starting, calibrated)


def virtual_time_ok(cfg: Config) -> bool:
    """Free-run and stepped clocks need a backend whose time is simulated."""
    return of(cfg).virtual_time(cfg)


def resolution_rad(cfg: Config) -> List[float]:
    """Δ per joint [arm, pendulum] (rad) of the configured backend's encoders."""
    return of(cfg).resolution_rad(cfg)


def findings(cfg: Config, purpose: str = "check") -> List[Finding]:
    """The configured backend's own findings."""
    return of(cfg).findings(cfg, purpose)


def plant_substeps(cfg: Config) -> int:
    """RK4 steps per tick the configured backend's simulated plant takes in
    the tick (see :attr:`BackendKind.plant_substeps`)."""
    return of(cfg).plant_substeps(cfg)


def model_run(cfg: Config) -> Dict[str, Any]:
    """The dotted overrides (``backend.kind`` among them) that run ``cfg`` on
    the controllers' own model, exactly, whatever its backend: asked of the
    kind that simulates the model (:attr:`BackendKind.model_run`)."""
    for kind in registry().values():
        if kind.model_run is not None:
            return {"backend.kind": kind.name, **kind.model_run(cfg)}
    raise LookupError("no backend kind simulates the model")  # pragma: no cover


def sim_rig(cfg: Config, be: Optional[Backend] = None) -> Optional[SimRig]:
    """The configured backend's simulated rig (see :attr:`BackendKind.sim_rig`)."""
    return of(cfg).sim_rig(cfg, be)
