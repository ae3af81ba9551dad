"""What a controller kind is on the Python side (:class:`ControllerKind`),
the config keys it declares (:class:`Key`) and the model its fill sees
(:class:`Model`).  One module per kind in this package defines ``KIND``;
:mod:`furuta_rt.controllers` collects them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config, Reference

#: a cross-field problem of a kind's section: (level "error" | "warning", key
#: path, value, what is allowed); engine/checks makes a Finding of it
Issue = Tuple[str, str, Any, str]


@dataclass(frozen=True)
class Key:
    """One key of a controller's config section: a schema field as data
    (``kind`` and ``bounds`` as :class:`furuta_rt.config.schema.Field` takes
    them)."""

    kind: str
    default: Any
    doc: str
    bounds: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Model:
    """What a kind's fill sees of the plant: the controllers' model
    (``model.*``: theta1..theta9 of Table I, beta of the tanh friction), the
    loop period and the reference the loop tracks, so that gains computed
    from the model at configuration time (an LQR from Q and R, a
    discretisation, a feedforward that inverts the model along q_d1(t)) have
    their inputs.  ``reference`` is the validated ``reference`` section
    (shape, amplitude_rad, omega_rad_s, ...): a design that follows the
    trajectory needs its shape and frequency, which are not the kind's own
    keys; empty when the caller has none (a design then treats q_d1 as
    constant)."""

    theta: Tuple[float, ...]
    beta: float
    period_s: float
    reference: Optional[Reference] = None


def never(theta: Sequence[float], s: Any) -> Optional[float]:
    """singular for a law that is singular nowhere."""
    return None


def no_findings(cfg: Config, theta: Sequence[float]) -> List[Issue]:
    return []


@dataclass(frozen=True)
class ControllerKind:
    name: str  #: the value of controller.kind
    c_kind: int  #: FR_CTRL_* of csrc/furuta.h
    label: str  #: what the CLI prints, e.g. "tau_fl (eq. 11)"
    symbol: str  #: what tables and figures print, e.g. "τ_fl"
    keys: Mapping[str, Key]  #: the section controller.<name>
    #: writes the section into the C struct fr_ctrl_params (``ctrl.<name>``),
    #: seeing the model: (ctrl, section, model)
    fill: Callable[[Any, Any, Model], None]
    #: the |q2| (rad) where the law is singular, or None: (theta1..9, section)
    singular: Callable[[Sequence[float], Any], Optional[float]]
    singular_what: str  #: the reason, for a config error
    #: the tuning checks of `check`: (config, theta1..9) -> JSON-able dict with verdicts
    checks: Callable[[Config, Sequence[float]], Dict[str, Any]]
    #: the kind's cross-field problems, for engine/checks: (config, theta1..9)
    findings: Callable[[Config, Sequence[float]], List[Issue]] = no_findings
    #: how far inside its tuning condition a section is (> 0 inside), for the
    #: tuner's penalty; None: no such condition
    tuning_margin: Optional[Callable[[Any, Sequence[float]], Optional[float]]] = None
    #: the section's values a tuner imposes (no "run anyway" switches)
    strict: Mapping[str, Any] = field(default_factory=dict)
    #: one line on a tuned section (its tuning condition), or None
    note: Optional[Callable[[Any, Sequence[float]], Optional[str]]] = None
    runtime_settable: bool = True  #: controller.<name>.* may change while running

    @property
    def hanging(self) -> bool:
        """Runs with the pendulum hanging: the tick skips the upright q2 limit
        for it, and no upright catch applies (the C core's fr_ctrl_hanging)."""
        return bool(lib.fr_ctrl_hanging(self.c_kind))
