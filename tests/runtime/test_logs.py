"""Run log files: what they hold, how a crash leaves them, and how a
damaged one is reported."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner

from furuta_rt import config
from furuta_rt.cli import main
from furuta_rt.core import records
from furuta_rt.engine import logs


def make_log(path, n_blocks=4, per_block=50):
    cfg = config.defaults()
    w = logs.LogWriter(path, logs.header(cfg))
    w.event("start")
    all_recs = []
    for b in range(n_blocks):
        r = records(per_block)
        r["tick"] = np.arange(b * per_block, (b + 1) * per_block)
        r["t"] = r["tick"] * 1e-3
        r["tau"] = np.sin(r["t"])
        w.records(r)
        all_recs.append(r)
    w.event("stop")
    w.close()
    return np.concatenate(all_recs)


def test_round_trip(tmp_path):
    p = tmp_path / "run.frlog"
    recs = make_log(p)
    run = logs.read_run(p)
    assert np.array_equal(run.records, recs)
    assert [e["event"] for e in run.events] == ["start", "stop"]
    assert run.complete and run.truncated_at is None
    assert run.header["format_version"] == logs.FORMAT_VERSION
    units = {c["name"]: c["unit"] for c in run.header["columns"]}
    assert units["tau"] == "N*m" and units["t"] == "s" and units["q2"] == "rad"


def test_a_file_cut_anywhere_reads_up_to_its_last_complete_block(tmp_path):
    p = tmp_path / "run.frlog"
    make_log(p)
    data = p.read_bytes()
    blocks = list(logs.iter_blocks_for_test(p))
    rec_blocks = [b for b in blocks if b[1] == logs.KIND_RECORDS]
    last_off = rec_blocks[-1][0]
    for cut in range(last_off + 1, last_off + 60, 7):
        q = tmp_path / f"cut{cut}.frlog"
        q.write_bytes(data[:cut])
        run = logs.read_run(q)
        assert run.truncated_at == last_off
        assert len(run.records) == 150 and not run.complete


def test_a_damaged_block_is_an_error_with_its_offset(tmp_path):
    p = tmp_path / "run.frlog"
    make_log(p)
    off, kind, n = [b for b in logs.iter_blocks_for_test(p) if b[1] == logs.KIND_RECORDS][1]
    data = bytearray(p.read_bytes())
    data[off + 16 + 5] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(logs.LogError, match=f"offset {off}.*checksum"):
        logs.read_run(p)


def test_not_a_log(tmp_path):
    p = tmp_path / "x.frlog"
    p.write_bytes(b"hello world")
    with pytest.raises(logs.LogError, match="offset 0"):
        logs.read_run(p)


@pytest.fixture
def logdir(tmp_path, monkeypatch):
    d = tmp_path / "logs"
    d.mkdir()
    monkeypatch.setenv("LOGS_DIRECTORY", str(d))
    return d


def test_dump_formats_and_time_window(logdir, tmp_path):
    make_log(logdir / "run-20260101-000000-fl.frlog")
    r = CliRunner().invoke(main, ["log", "dump", "latest", "--from", "0.05", "--to", "0.0599"])
    assert r.exit_code == 0, r.output
    lines = [ln for ln in r.output.splitlines() if not ln.startswith("#")]  # metadata, units
    assert lines[0].split(",")[:3] == ["tick", "t", "q1"] and len(lines) == 1 + 10
    r = CliRunner().invoke(main, ["log", "dump", "20260101", "--format", "json"])
    j = json.loads(r.output)
    assert len(j["columns"]["t"]) == 200 and [e["event"] for e in j["events"]] == ["start", "stop"]
    out = tmp_path / "d.npz"
    r = CliRunner().invoke(main, ["log", "dump", "latest", "--format", "npz", "--out", str(out)])
    assert r.exit_code == 0
    assert len(np.load(out)["tau"]) == 200
    r = CliRunner().invoke(main, ["log", "ls"])
    header, row = r.output.splitlines()[:2]  # `log ls`: a header row, then one row per run
    assert row.startswith("run-20260101-000000-fl.frlog") and row.split()[3] == "200"
    assert header.split()[3] == "RECORDS"


def test_dump_of_a_damaged_file_is_a_clear_error(logdir):
    p = logdir / "run-20260101-000000-fl.frlog"
    make_log(p)
    off = [b for b in logs.iter_blocks_for_test(p) if b[1] == logs.KIND_RECORDS][0][0]
    data = bytearray(p.read_bytes())
    data[off] ^= 0xFF  # the block magic
    p.write_bytes(bytes(data))
    r = CliRunner().invoke(main, ["log", "dump", "latest"])
    assert r.exit_code == 1
    assert f"corrupt block at offset {off}" in r.output and "Traceback" not in r.output


def test_dump_of_a_cut_file_warns_with_the_offset(logdir):
    p = logdir / "run-20260101-000000-fl.frlog"
    make_log(p)
    data = p.read_bytes()
    p.write_bytes(data[:-30])
    r = CliRunner().invoke(main, ["log", "dump", "latest"])
    assert r.exit_code == 0
    assert "incomplete block at byte offset" in r.output


def test_unknown_run_says_how_to_list(logdir):
    r = CliRunner().invoke(main, ["log", "dump", "nosuchrun"])
    assert r.exit_code == 1 and "furuta-rt log ls" in r.output


def test_runs_started_in_the_same_second_get_their_own_files(tmp_path):
    cfg = config.defaults()
    ws = [logs.create_run(tmp_path, cfg, logs.header(cfg)) for _ in range(3)]
    for w in ws:
        w.close()
    names = [w.path.name for w in ws]
    assert len(set(names)) == 3
    # within one second: the base name, then -2, -3 (unless the clock ticked over)
    if names[0][:19] == names[2][:19]:
        assert names[1].endswith("-fl-2.frlog") and names[2].endswith("-fl-3.frlog")
    assert all(logs.read_run(w.path).header["format_version"] == logs.FORMAT_VERSION for w in ws)


def test_dump_one_engagement_and_every_format_to_a_file(logdir, tmp_path):
    """A daemon run that engaged twice: t restarts at 0, ticks before each
    engagement have t = 0, and --engagement picks one."""
    cfg = config.defaults()
    w = logs.LogWriter(logdir / "run-20260102-000000-fl.frlog", logs.header(cfg))
    r = records(300)
    r["tick"] = np.arange(300)
    r["t"] = 0.0
    r["t"][50:150] = np.arange(100) * 1e-3  # engaged at tick 50, tripped at 150
    r["t"][200:300] = np.arange(100) * 1e-3  # again at tick 200
    r["flags"][[50, 200]] = 4
    w.event("engage", tick=50)
    w.records(r[:150])
    w.event("trip", tick=150)
    w.event("engage", tick=200)
    w.records(r[150:])
    w.close()
    runner = CliRunner()
    res = runner.invoke(main, ["log", "dump", "latest", "--to", "0.0099"])
    assert "engaged 2 times" in res.output
    res = runner.invoke(main, ["log", "dump", "latest", "--engagement", "2", "--to", "0.0099"])
    assert res.exit_code == 0 and "warning" not in res.output
    ticks = [
        int(x.split(",")[0])
        for x in [ln for ln in res.output.splitlines() if not ln.startswith("#")][1:]
    ]
    assert ticks == list(range(200, 210))
    res = runner.invoke(main, ["log", "dump", "latest", "--engagement", "1"])
    ticks = [
        int(x.split(",")[0])
        for x in [ln for ln in res.output.splitlines() if not ln.startswith("#")][1:]
    ]
    assert ticks == list(range(50, 200))  # the trip and the idle ticks after it belong to it
    res = runner.invoke(main, ["log", "dump", "latest", "--engagement", "3"])
    assert res.exit_code == 2 and "has 2" in res.output
    for fmt in ("csv", "json"):
        out = tmp_path / f"d.{fmt}"
        res = runner.invoke(
            main,
            ["log", "dump", "latest", "--engagement", "-1", "--format", fmt, "--out", str(out)],
        )
        assert res.exit_code == 0 and "100 records" in res.output
        text = out.read_text()
        if fmt == "csv":
            assert len([ln for ln in text.splitlines() if not ln.startswith("#")]) == 101
        else:
            assert json.loads(text)["columns"]["tick"][0] == 200


def test_dump_warns_when_records_of_an_engagement_were_dropped(logdir):
    cfg = config.defaults()
    w = logs.LogWriter(logdir / "run-20260103-000000-fl.frlog", logs.header(cfg))
    r = records(100)
    r["tick"] = np.arange(100)
    r["flags"][60] = 4
    w.event("engage", tick=None)  # its record was dropped by the ring
    w.event("engage", tick=60)
    w.records(r)
    w.close()
    res = CliRunner().invoke(main, ["log", "dump", "latest", "--engagement", "1"])
    assert res.exit_code == 0 and "events show 2 engagements but its records 1" in res.output
