"""The controller registry: one unit per `controller.kind`.

A controller is a unit: its C law in ``csrc/ctrl_<kind>.c`` behind an
operations table (``csrc/controller.h``), and one module here,
``controllers/<kind>.py``, whose ``KIND`` (:class:`~furuta_rt.controllers.base.ControllerKind`)
says everything the Python side knows about it: its C constant, its config
keys (the section ``controller.<kind>``, plain data that
:mod:`furuta_rt.config.schema` turns into schema fields), its fill (which sees
the model), which keys may change while the loop runs, the |q2| where it is
singular, its tuning checks and findings, and its labels.  The modules are
found here by their ``KIND``: adding a controller adds a module and edits no
list (docs/design.md, "Adding a controller").

:mod:`furuta_rt.controllers.analysis` holds the mathematics the kinds share.
This package imports no config code (the schema imports it).
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import TYPE_CHECKING, Any, Dict

from furuta_rt.controllers.base import ControllerKind, Key, Model
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config

__all__ = ["REGISTRY", "PAPER_KINDS", "ControllerKind", "Key", "Model", "get", "fill"]


def _discover() -> Dict[str, ControllerKind]:
    kinds = []
    for m in pkgutil.iter_modules(__path__):
        mod = importlib.import_module(f"{__name__}.{m.name}")
        kind = getattr(mod, "KIND", None)
        if isinstance(kind, ControllerKind):
            kinds.append(kind)
    # the upright controllers in the order of their C constants, "none" last
    kinds.sort(key=lambda k: (k.c_kind == lib.FR_CTRL_NONE, k.c_kind))
    return {k.name: k for k in kinds}


#: every controller kind, by its config name
REGISTRY: Dict[str, ControllerKind] = _discover()
#: the paper's three controllers, in the order of its tables
PAPER_KINDS = ("pid", "ot", "fl")


def get(name: str) -> ControllerKind:
    return REGISTRY[name]


def fill(ctrl: Any, cfg: Config, model: Model) -> None:
    """Write controller.kind and every controller's section into fr_ctrl_params
    (all of them, so that a runtime change of kind finds its gains set)."""
    c = cfg.controller
    ctrl.kind = REGISTRY[c.kind].c_kind
    for k in REGISTRY.values():
        if k.keys:
            k.fill(ctrl, getattr(c, k.name), model)  # the section controller.<name>


def runtime_prefixes() -> tuple:
    """The controller keys that may change while the loop runs."""
    return tuple(
        f"controller.{k.name}." for k in REGISTRY.values() if k.keys and k.runtime_settable
    )
