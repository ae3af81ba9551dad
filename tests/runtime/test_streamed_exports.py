"""Exports and `log ls` read a run block by block (issue 21, item 13): the
streamed csv, json and npz equal the whole-array ones, and their peak RSS
does not grow with the log (measured in a child, ru_maxrss).  The
1.2 M-record figure is tools/bench_export.py's."""

from __future__ import annotations

import io
import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT
from loggen import make_log

from furuta_rt.cli import main
from furuta_rt.engine import logs, logstream
from furuta_rt.runtime import exports, logexport


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    return make_log(tmp_path_factory.mktemp("logs") / "run.frlog", 25000)


def whole(path, engagement=None, t_from=None, t_to=None):
    run = logs.read_run(path)
    recs = run.records
    if engagement is not None:
        recs = logs.select_engagement(recs, engagement)
    recs = logs.select(recs, t_from, t_to)
    return recs, {"source": str(path), "header": run.header, "events": run.events}


@pytest.mark.parametrize("sel", [(None, None, None), (2, None, None), (-1, 1.0, 3.5), (None, 2, 4)])
def test_streamed_text_exports_equal_the_whole_ones(small, sel):
    recs, meta = whole(small, *sel)
    st = logstream.open_run(small, logs.LogError, logs.NAMES)
    s = logexport.Selection(st, *sel)
    a, b = io.StringIO(), io.StringIO()
    exports.to_csv(recs, a, meta)
    assert logexport.write_csv(s, b, meta) == len(recs)
    assert a.getvalue() == b.getvalue()
    a, b = io.StringIO(), io.StringIO()
    exports.to_json(recs, meta, a)
    logexport.write_json(s, b, meta)
    assert json.loads(a.getvalue()) == json.loads(b.getvalue())


def test_streamed_npz_equals_the_whole_one(small, tmp_path):
    recs, meta = whole(small, 1)
    logs.write_npz(tmp_path / "a.npz", recs, meta["header"]["config"], {"x": 1})
    st = logstream.open_run(small, logs.LogError, logs.NAMES)
    logexport.write_npz(
        logexport.Selection(st, 1, None, None),
        tmp_path / "b.npz",
        meta["header"]["config"],
        {"x": 1},
    )
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        assert np.array_equal(a[k], b[k]), k


def test_no_engagement_is_a_message(small):
    r = CliRunner().invoke(main, ["log", "dump", str(small), "--engagement", "5"])
    assert r.exit_code == 2 and "no engagement 5: this run has 2" in r.output


CHILD = """
import os, sys
from furuta_rt.cli import main
pid = os.fork()  # the measured export runs in a child of its own
if pid == 0:
    try:
        main(sys.argv[1:])
    except SystemExit as e:
        os._exit(e.code or 0)
    os._exit(0)
_, status, ru = os.wait4(pid, 0)
print(os.waitstatus_to_exitcode(status), ru.ru_maxrss)
"""


def peak_kb(args) -> int:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, *args], capture_output=True, text=True, cwd=ROOT, timeout=600
    )
    rc, kb = out.stdout.split()[-2:]
    assert rc == "0", out.stderr
    return int(kb)


@pytest.mark.parametrize("fmt", ["csv", "json", "npz", "ls"])
def test_peak_memory_does_not_grow_with_the_log(tmp_path, fmt, monkeypatch):
    """200 000 records (29 MB): the export's peak RSS over that of a
    1000-record log is under 12 MB (holding the records alone is 29 MB;
    the whole-array csv was about 9 times the file)."""
    sizes = {}
    for n in (1000, 200_000):
        d = tmp_path / str(n)
        d.mkdir()
        p = make_log(d / "run-20260101-000000-fl.frlog", n)
        if fmt == "ls":
            args = ["log", "ls"]
            monkeypatch.setenv("LOGS_DIRECTORY", str(d))
        else:
            args = ["log", "dump", str(p), "--format", fmt, "--out", str(d / f"out.{fmt}")]
        sizes[n] = peak_kb(args)
    grew_mb = (sizes[200_000] - sizes[1000]) / 1024
    assert grew_mb < 12, f"{fmt}: peak RSS {sizes} kB"
