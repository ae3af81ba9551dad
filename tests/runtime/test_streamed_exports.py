"""Exports and `log ls` read a run block by block (issue 21, item 13): the
streamed csv, json, npz, mat and mcap equal the whole-array ones, and their
peak RSS does not grow with the log (measured in a child, ru_maxrss).  The
1.2 M-record figures are tools/bench_export.py's."""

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
from furuta_rt.engine import logs, logstream, metrics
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


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """6000 records, the first 1500 without a true q1 (as a hardware run
    throughout): e1 uses the true q1 for the whole run, NaN where it is missing."""
    return make_log(tmp_path_factory.mktemp("logs") / "tiny.frlog", 6000, q1_nan_below=1500)


@pytest.fixture(scope="module")
def hardware(tmp_path_factory):
    return make_log(tmp_path_factory.mktemp("logs") / "hw.frlog", 4000, q1_nan_below=4000)


def old_mat(path, recs, meta):
    """The .mat as it was written from the whole array (scipy.io.savemat of
    every variable at once), the reference for the streamed one."""
    import scipy.io

    cols = exports.columns(recs, exports.period_of(meta))
    out = {}
    for n, c in cols.items():
        out[n] = (np.array(c.tolist(), dtype=object) if c.dtype == object else c).reshape(-1, 1)
    out["e1"] = metrics.errors(recs)[0].reshape(-1, 1)
    out["e1_measured"] = (recs["qd1"] - recs["q1_m"]).reshape(-1, 1)
    hdr = meta["header"]
    out["meta"] = {
        "units": {n: exports.UNITS.get(n, "") for n in list(cols) + ["e1", "e1_measured"]},
        "config_json": json.dumps(hdr["config"], default=logs.json_default),
        "header_json": json.dumps(
            {k: v for k, v in hdr.items() if k != "config"}, default=logs.json_default
        ),
        "events_json": json.dumps(meta["events"], default=logs.json_default),
        "source": meta["source"],
        "period_s": exports.period_of(meta),
    }
    scipy.io.savemat(str(path), out, format="5", do_compression=True, oned_as="column")


def same_mat(a, b):
    import scipy.io

    ma, mb = scipy.io.loadmat(str(a)), scipy.io.loadmat(str(b))
    names = sorted(k for k in ma if not k.startswith("__"))
    assert names == sorted(k for k in mb if not k.startswith("__"))
    for k in names:
        if k == "meta":
            continue
        assert ma[k].dtype == mb[k].dtype and ma[k].shape == mb[k].shape, k
        if ma[k].dtype == object:
            assert [str(x[0]) for x in ma[k].ravel()] == [str(x[0]) for x in mb[k].ravel()], k
        else:
            assert np.array_equal(ma[k], mb[k], equal_nan=ma[k].dtype.kind == "f"), k
    sa = scipy.io.loadmat(str(a), simplify_cells=True)["meta"]
    assert sa == scipy.io.loadmat(str(b), simplify_cells=True)["meta"]
    assert sa["units"]["tau"] == "N*m" and sa["period_s"] == 1e-3
    return ma


SELECTIONS = [(None, None, None), (2, None, None), (-1, 1.0, 3.5), (None, 2, 4)]


@pytest.mark.parametrize("sel", SELECTIONS)
def test_streamed_mat_equals_the_whole_one(tiny, tmp_path, sel):
    recs, meta = whole(tiny, *sel)
    old_mat(tmp_path / "a.mat", recs, meta)
    st = logstream.open_run(tiny, logs.LogError, logs.NAMES)
    assert logexport.write_mat(logexport.Selection(st, *sel), tmp_path / "b.mat", meta) == len(recs)
    m = same_mat(tmp_path / "a.mat", tmp_path / "b.mat")
    assert len(m["tick"]) == len(recs)


def test_streamed_mat_and_mcap_of_a_hardware_run_use_the_measured_q1(hardware, tmp_path):
    recs, meta = whole(hardware)
    old_mat(tmp_path / "a.mat", recs, meta)
    st = logstream.open_run(hardware, logs.LogError, logs.NAMES)
    logexport.write_mat(logexport.Selection(st, None, None, None), tmp_path / "b.mat", meta)
    m = same_mat(tmp_path / "a.mat", tmp_path / "b.mat")
    assert np.array_equal(m["e1"].ravel(), recs["qd1"] - recs["q1_m"])
    logexport.write_mcap(logexport.Selection(st, None, None, None), tmp_path / "b.mcap", meta)
    arm = mcap_messages(tmp_path / "b.mcap")["/arm"]
    assert [json.loads(d)["e1"] for _, _, _, d in arm] == (recs["qd1"] - recs["q1_m"]).tolist()


def mcap_messages(path):
    from mcap.reader import make_reader

    out = {}
    with open(path, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(ch.topic, []).append((m.log_time, m.publish_time, m.sequence, m.data))
    return out


def mcap_summary(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        chans = {
            c.topic: (c.message_encoding, c.metadata, s.schemas[c.schema_id].data)
            if c.schema_id
            else (c.message_encoding, c.metadata, None)
            for c in s.channels.values()
        }
        counts = {s.channels[k].topic: v for k, v in s.statistics.channel_message_counts.items()}
        return chans, counts, {m.name: m.metadata for m in r.iter_metadata()}


@pytest.mark.parametrize("sel", SELECTIONS)
def test_streamed_mcap_equals_the_whole_one(tiny, tmp_path, sel):
    """The messages of each channel, their times and sequence numbers, the
    schemas and metadata: as the values of the whole array say."""
    recs, meta = whole(tiny, *sel)
    st = logstream.open_run(tiny, logs.LogError, logs.NAMES)
    got = tmp_path / "b.mcap"
    assert logexport.write_mcap(logexport.Selection(st, *sel), got, meta) == len(recs)
    exports.write_mcap(tmp_path / "a.mcap", recs, meta)
    assert mcap_summary(got) == mcap_summary(tmp_path / "a.mcap")
    msgs = mcap_messages(got)
    assert msgs == mcap_messages(tmp_path / "a.mcap")
    # and what the whole array's values say, independently of the writer
    vals = exports.mcap_values(recs, 1e-3)
    t0 = exports._start_ns(meta)
    times = (t0 + np.round(recs["tick"] * 1e-3 * 1e9)).astype(np.int64).tolist()
    chans, counts, _ = mcap_summary(got)
    for topic, title, fields in exports.MCAP_GROUPS:
        assert counts[topic] == len(recs)
        assert chans[topic][2] == exports.mcap_schema(title, fields, vals)
        lists = {f: vals[f].tolist() for f in fields}
        want = [
            (t, t, i, {f: exports._json_safe(lists[f][i]) for f in fields})
            for i, t in enumerate(times)
        ]
        assert [(a, b, c, json.loads(d)) for a, b, c, d in msgs.get(topic, [])] == want
    assert [json.loads(d)["event"] for *_, d in msgs["/events"]] == ["engage", "stop"]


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


@pytest.mark.parametrize("fmt", ["csv", "json", "npz", "mat", "mcap", "ls"])
def test_peak_memory_does_not_grow_with_the_log(tmp_path, fmt, monkeypatch):
    """200 000 records (29 MB): the export's peak RSS over that of a
    1000-record log is under 12 MB (holding the records alone is 29 MB;
    the whole-array csv was about 9 times the file, mat and mcap gathered
    the selected records, 29 MB, then their columns)."""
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


@pytest.mark.parametrize("fmt", ["mat", "mcap"])
def test_a_memory_error_is_a_message(small, tmp_path, monkeypatch, fmt):
    def no_memory(*a, **k):
        raise MemoryError

    monkeypatch.setattr(logexport, f"write_{fmt}", no_memory)
    out = tmp_path / f"o.{fmt}"
    r = CliRunner().invoke(main, ["log", "dump", str(small), "--format", fmt, "--out", str(out)])
    assert r.exit_code == 1 and "not enough memory to export" in r.output, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit)
    assert not out.exists() and not list(tmp_path.iterdir())
