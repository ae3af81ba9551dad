"""The documents agree with the program where a newcomer found they did
not: operator.md's trip-cause table, commissioning.md's README reference,
scope.md's states and export columns, the multisine's number of tones."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
from conftest import CONFIGS, ROOT

from furuta_rt import config
from furuta_rt.cli.commission import excitation_text
from furuta_rt.core import STATE_NAMES, lib, records, trip_name
from furuta_rt.engine import logs
from furuta_rt.hw import link as link_unit
from furuta_rt.runtime import exports
from furuta_rt.runtime.supervisor import State
from furuta_rt.study import identify as idm

DOCS = ROOT / "docs"


def _table_after(text: str, heading: str) -> list:
    body = text.split(heading, 1)[1]
    rows = []
    for ln in body.splitlines()[1:]:
        if ln.startswith("|"):
            rows.append(ln)
        elif rows:
            break
    return rows[2:]  # past the header and its rule


def _named(name_of: Any) -> list:
    """The names of codes 1, 2, ... up to the first the C core calls unknown."""
    out = []
    for i in range(1, 100):
        if name_of(i) == "unknown":
            return out
        out.append(name_of(i))
    raise AssertionError("no end of the codes")


def test_operator_trip_cause_table_is_the_trip_causes():
    rows = _table_after((DOCS / "operator.md").read_text(), "### Hard limits and trip causes")
    named = set()
    for r in rows:
        named |= set(re.findall(r"`([a-z0-9_]+)`", r.split("|")[1]))
    causes = set(_named(trip_name))
    # a "backend" trip of the serial link is named by its fault (hw/link.py)
    causes |= {f"link_{n}" for n in _named(link_unit.fault_name)}
    assert named == causes, (named - causes, causes - named)


def test_commissioning_points_at_sections_that_exist():
    text = (DOCS / "commissioning.md").read_text()
    readme = (ROOT / "README.md").read_text()
    for title in re.findall(r'README \("([^"]+)"\)', text):
        assert re.search(rf"^#+ {re.escape(title)}\s*$", readme, re.M), title
    for link in re.findall(r"\]\(([a-z0-9_-]+\.md)", text):
        assert (DOCS / link).exists(), link


def test_scope_states_are_the_exports_and_the_daemons():
    text = (DOCS / "scope.md").read_text()
    (row,) = [ln for ln in text.splitlines() if ln.startswith("| `state_name`")]
    assert set(re.findall(r"\b[A-Z]{4,}\b", row)) == set(STATE_NAMES.values())
    assert set(re.findall(r"\b[A-Z]{4,}\b", exports.UNITS["state_name"])) == set(
        STATE_NAMES.values()
    )
    (line,) = [ln for ln in text.split("\n\n") if "the daemon's state (" in ln]
    daemon = re.search(r"the daemon's state \(([^;]*);", line).group(1)
    assert set(re.findall(r"[A-Z]{4,}", daemon)) <= {s.value for s in State}
    assert "RUNNING" not in text


def test_npz_has_the_records_columns_as_scope_md_says(tmp_path):
    r = records(3)
    r["state"] = lib.FR_STATE_ENGAGED
    logs.write_npz(tmp_path / "r.npz", r, config.validate({}))
    z = logs.read_npz(tmp_path / "r.npz")
    assert "flags" in z and not {"t_run", "state_name", "rec_flags"} & set(z)
    assert "Every export but npz has" in (DOCS / "scope.md").read_text()


def test_the_multisine_has_the_tones_the_docs_say():
    cfg = config.load_config(CONFIGS / "paper" / "fl-fast.yaml")
    x = idm.excitation_config(cfg, 0)
    n = cfg.identify.tones
    assert f"a {n}-tone multisine" in excitation_text(x) and "reversal sweep" in excitation_text(x)
    assert f"`identify.tones` = {n} tones" in (DOCS / "commissioning.md").read_text()
    # the reference carries the sweep as one more sine
    assert len(np.atleast_1d(x.reference.multisine.amplitudes_rad)) == n + 1
