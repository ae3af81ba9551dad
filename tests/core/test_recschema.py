"""The record is described once (furuta_rt/recschema.py): the C header, the
numpy dtype, a run log's header units, the exports' units and the table in
docs/design.md are all that one description."""

from __future__ import annotations

import re

import numpy as np
from conftest import ROOT

from furuta_rt import recschema
from furuta_rt.core import RECORD_DTYPE, STATE_NAMES, ffi, lib
from furuta_rt.engine import logs
from furuta_rt.runtime import exports


def test_the_c_record_is_the_schema_field_for_field():
    declared = [name for name, _ in ffi.typeof("fr_record").fields]
    assert declared == [f.name for f in recschema.FIELDS]
    assert list(RECORD_DTYPE.names) == declared
    for f in recschema.FIELDS:
        assert RECORD_DTYPE.fields[f.name][0] == np.dtype(f.dtype), f.name
        assert RECORD_DTYPE.fields[f.name][1] == ffi.offsetof("fr_record", f.name)
        assert ffi.sizeof(ffi.typeof("fr_record").fields[declared.index(f.name)][1].type) == (
            np.dtype(f.dtype).itemsize
        )
    assert RECORD_DTYPE.itemsize == ffi.sizeof("fr_record")


def test_every_flag_bit_and_state_of_the_header_is_described_once():
    c_flags = {n[8:]: getattr(lib, n) for n in dir(lib) if n.startswith("FR_RECF_")}
    assert c_flags == {f.name: f.bit for f in recschema.FLAGS}
    bits = [f.bit for f in recschema.FLAGS]
    assert len(set(bits)) == len(bits) and all(b & (b - 1) == 0 for b in bits)
    c_states = {n[9:]: getattr(lib, n) for n in dir(lib) if n.startswith("FR_STATE_")}
    assert c_states == {s.name: s.code for s in recschema.STATES}
    assert STATE_NAMES == {s.code: s.name for s in recschema.STATES}
    assert all(f.unit and f.meaning for f in recschema.FIELDS)


def test_a_log_header_carries_the_schema_units():
    from furuta_rt import config

    cfg = config.load_config(ROOT / "configs" / "paper" / "fl-fast.yaml", [])
    cols = logs.header(cfg)["columns"]
    assert {c["name"]: c["unit"] for c in cols} == recschema.units()


def test_the_exports_units_are_the_schema_units():
    for f in recschema.FIELDS:
        assert exports.UNITS[exports.RENAME.get(f.name, f.name)] == f.unit, f.name
    # every column an MCAP channel carries has a unit
    assert all(n in exports.UNITS for _, _, fs in exports.MCAP_GROUPS for n in fs)


def test_the_docs_table_is_the_schema():
    text = (ROOT / "docs" / "design.md").read_text()
    between = text.split("<!-- record-table:begin -->\n")[1].split("\n<!-- record-table:end -->")[0]
    assert between == recschema.doc_table()


def test_no_other_module_writes_a_record_unit_down():
    """The units of the record's fields are nowhere but in the schema."""
    for rel in ("furuta_rt/engine/logs.py", "furuta_rt/runtime/exports.py", "furuta_rt/core.py"):
        src = (ROOT / rel).read_text()
        assert not re.search(r'"(tau|tau_cmd|ddqd1|dq1_est)"\s*:\s*"', src), rel
