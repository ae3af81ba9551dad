"""The reference table of every config key (docs/configs.md): its type,
default, allowed range and meaning, generated from SCHEMA so that the
documented ranges are the ones enforced (a test compares the two)."""

from __future__ import annotations

from typing import Any, List

from furuta_rt.config.schema import SCHEMA, Field, Schema


def _fmt(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _range(f: Field) -> str:
    if f.kind == "bool":
        return "true, false"
    if f.choices:
        return ", ".join(f.choices) + (", null" if f.nullable else "")
    if f.kind in ("str", "path", "strs"):
        return "text" + (", null" if f.nullable else "")
    lo = f"> {f.gt:g}" if f.gt is not None else (f">= {f.ge:g}" if f.ge is not None else "")
    hi = f"< {f.lt:g}" if f.lt is not None else (f"<= {f.le:g}" if f.le is not None else "")
    r = " and ".join(x for x in (lo, hi) if x) or "any finite"
    if f.kind in ("floats", "ints"):
        r = f"{f.length or 'n'} × ({r})"
    return r + (", null" if f.nullable else "")


def rows(schema: Schema = SCHEMA, path: str = "") -> List[str]:
    out: List[str] = []
    for k, node in schema.items():
        sub = f"{path}.{k}" if path else k
        if isinstance(node, dict):
            out.extend(rows(node, sub))
        else:
            doc = node.doc.replace("|", "\\|")
            out.append(
                f"| `{sub}` | {node.kind} | `{_fmt(node.default)}` | {_range(node)} | {doc} |"
            )
    return out


def key_table() -> str:
    """The markdown table of docs/configs.md, "Every key"."""
    return "\n".join(
        ["| key | type | default | allowed | meaning |", "|---|---|---|---|---|", *rows()]
    )
