"""A runtime change (``furuta-rt set``) checked outside the RT thread: which
keys may change while the loop runs, the whole new config validated as a
file would be.  The supervisor stages the result; the RT thread takes it at
one tick boundary as one set.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Sequence, Tuple

from furuta_rt import config, controllers
from furuta_rt.config.types import Config
from furuta_rt.engine import checks
from furuta_rt.runtime.errors import SupervisorError

#: keys that may change while the loop runs (gains, reference, limits)
RUNTIME_PREFIXES = (*controllers.runtime_prefixes(), "reference.", "velocity.", "safety.")
#: keys that may change only while control is not engaged
IDLE_PREFIXES = ("controller.kind",)


def prepare(
    cfg: Config, assignments: Sequence[str], *, engaged: bool
) -> Tuple[Config, Dict[str, Any], Dict[str, Any]]:
    """(the new config, {key: new value}, {key: old value}); SupervisorError
    or ConfigError (naming the key) when the change is not allowed now."""
    values: Dict[str, Any] = {}  # each assignment's key and value (read as YAML)
    changed: Dict[str, Any] = {}
    for a in assignments:
        key = config.apply_override(values, a, source="set")  # ConfigError names the path
        if key.startswith(IDLE_PREFIXES):
            if engaged:
                raise SupervisorError(
                    f"{key} can change only while control is not engaged (disarm first)"
                )
        elif not key.startswith(RUNTIME_PREFIXES):
            raise SupervisorError(
                f"{key} cannot change while the loop runs; allowed: "
                + ", ".join(p + "*" for p in RUNTIME_PREFIXES)
            )
        changed[key] = None
    new = config.replace(cfg, {k: config.get_path(values, k) for k in changed}, source="set")
    checks.require_valid(new, purpose="set")
    if new.loop.period_s != cfg.loop.period_s:  # pragma: no cover
        raise SupervisorError("loop.period_s cannot change")
    changed = {k: config.get_path(new, k) for k in changed}
    old = {k: config.get_path(cfg, k) for k in changed}
    return new, changed, old


def pending_message(staged: Optional[Dict[str, Any]]) -> str:
    """Why a new change is refused while the last one is not applied: what
    it was, and what it waits for (only a reference change waits for a
    running blend; any other is taken at the loop's next tick)."""
    keys = list((staged or {}).get("changes", {}))
    what = ", ".join(keys[:4]) + (", ..." if len(keys) > 4 else "") if keys else "the last change"
    if any(k.startswith("reference.") for k in keys):
        why = "a change of the reference waits for the running blend to end"
    else:
        why = "the loop takes it at its next tick; if this persists the loop is not ticking"
    return f"the previous change ({what}) is not applied yet ({why}); retry"
