"""Exports for analysis tools: CSV with units and metadata, JSON, MCAP
(Foxglove, PlotJuggler), MATLAB .mat; and log dump --live --follow."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import CONFIGS, ROOT

from furuta_rt import config
from furuta_rt.cli import main
from furuta_rt.core import lib
from furuta_rt.engine import experiment, logs

#: DataFrame attributes a column name would shadow (df.flags is not the column)
PANDAS_ATTRS = {
    "flags",
    "index",
    "columns",
    "values",
    "shape",
    "size",
    "T",
    "dtypes",
    "axes",
    "ndim",
    "empty",
    "attrs",
    "style",
    "at",
    "iat",
    "loc",
    "iloc",
    "plot",
}


def two_engagements() -> tuple:
    """A run log of two engagements (t restarts), the second ending in a q2 trip."""
    cfg = config.load_config(
        CONFIGS / "paper" / "fl-slow.yaml",
        ["experiment.duration_s=1", "experiment.window_s=[0.5, 1]"],
    )
    a = experiment.free_run(cfg).records
    b = experiment.free_run(cfg).records.copy()
    b["tick"] += a["tick"][-1] + 101
    b["state"][-5:] = lib.FR_STATE_TRIPPED
    b["trip_cause"][-5:] = lib.FR_TRIP_Q2
    b["flags"][-5] |= lib.FR_RECF_TRIPPED
    b["tau"][-5:] = 0.0
    idle = np.zeros(100, dtype=a.dtype)
    idle["tick"] = a["tick"][-1] + 1 + np.arange(100)
    recs = np.concatenate([a, idle, b])
    assert len(logs.engagements(recs)) == 2
    return cfg, recs


@pytest.fixture
def logged(tmp_path, monkeypatch):
    d = tmp_path / "logs"
    monkeypatch.setenv("LOGS_DIRECTORY", str(d))
    cfg, recs = two_engagements()
    w = logs.LogWriter(d / "run-20260201-000000-fl.frlog", logs.header(cfg))
    w.event("start")
    w.event("engage", tick=int(recs["tick"][0]))
    w.records(recs)
    w.event("trip", cause="q2_limit", tick=int(recs["tick"][-5]))
    w.event("stop")
    w.close()
    return cfg, recs


def test_csv_has_units_metadata_decoded_names_and_a_monotonic_run_time(logged, tmp_path):
    cfg, recs = logged
    out = tmp_path / "r.csv"
    r = CliRunner().invoke(main, ["log", "dump", "latest", "--out", str(out)])
    assert r.exit_code == 0, r.output
    lines = out.read_text().splitlines()
    comments = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    assert any("start_time:" in c for c in comments)
    assert any("controller: fl" in c and "period_s: 0.001" in c for c in comments)
    assert any("event trip" in c and "q2_limit" in c for c in comments)
    units = next(c for c in comments if c.startswith("# units:"))
    assert "tau [N*m]" in units and "q1 [rad]" in units and "t_run [s" in units
    names = body[0].split(",")
    assert not set(names) & PANDAS_ATTRS
    assert {"rec_flags", "t_run", "state_name", "trip_cause_name"} <= set(names)
    assert len(body) == 1 + len(recs)
    rows = [dict(zip(names, ln.split(","))) for ln in body[1:]]
    t_run = np.array([float(x["t_run"]) for x in rows])
    t = np.array([float(x["t"]) for x in rows])
    assert (np.diff(t_run) > 0).all()  # monotonic over the whole run...
    assert (np.diff(t) < 0).any()  # ...while t restarts at the second engagement
    assert t_run[0] == pytest.approx(recs["tick"][0] * 1e-3)
    assert rows[-1]["state_name"] == "TRIPPED" and rows[-1]["trip_cause_name"] == "q2_limit"
    assert rows[0]["state_name"] == "ENGAGED" and rows[0]["trip_cause_name"] == "none"
    assert float(rows[7]["tau"]) == recs["tau"][7]  # repr: every digit kept


def test_json_carries_units_and_decoded_columns(logged):
    _, recs = logged
    r = CliRunner().invoke(main, ["log", "dump", "latest", "--format", "json"])
    j = json.loads(r.output)
    assert j["units"]["tau"] == "N*m" and "flags" not in j["columns"]
    assert j["columns"]["rec_flags"][0] & lib.FR_RECF_ENGAGED
    assert j["columns"]["trip_cause_name"][-1] == "q2_limit"
    assert np.allclose(j["columns"]["t_run"], recs["tick"] * 1e-3)


def test_mcap_reads_back_with_one_channel_per_signal_group(logged, tmp_path):
    from mcap.reader import make_reader

    _, recs = logged
    out = tmp_path / "r.mcap"
    r = CliRunner().invoke(main, ["log", "dump", "latest", "--format", "mcap", "--out", str(out)])
    assert r.exit_code == 0, r.output
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"/arm", "/pendulum", "/torque", "/loop", "/events"}
        for topic in ("/arm", "/pendulum", "/torque", "/loop"):
            ch = topics[topic]
            schema = summary.schemas[ch.schema_id]
            assert schema.encoding == "jsonschema" and ch.message_encoding == "json"
            props = json.loads(schema.data)["properties"]
            assert all(p["description"] for p in props.values())
            assert summary.statistics.channel_message_counts[ch.id] == len(recs)
        arm = json.loads(summary.schemas[topics["/arm"].schema_id].data)["properties"]
        assert arm["q1"]["description"] == "[rad]"
        torque = json.loads(summary.schemas[topics["/torque"].schema_id].data)["properties"]
        assert torque["tau"]["description"] == "[N*m]"
        q1, tau, names, times = [], [], [], []
        for _, channel, message in reader.iter_messages(topics=["/arm", "/torque", "/loop"]):
            m = json.loads(message.data)
            if channel.topic == "/arm":
                q1.append(m["q1"])
                times.append(message.log_time)
            elif channel.topic == "/torque":
                tau.append(m["tau"])
            else:
                names.append(m["trip_cause_name"])
        assert np.array_equal(q1, recs["q1"]) and np.array_equal(tau, recs["tau"])
        assert names[-1] == "q2_limit"
        assert (np.diff(times) > 0).all()  # message time: start + t_run, monotonic
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["units"]["tau"] == "N*m" and json.loads(meta["run"]["config"])


def test_mat_loads_in_scipy_with_the_npz_values(logged, tmp_path):
    import scipy.io

    mat, npz = tmp_path / "r.mat", tmp_path / "r.npz"
    for fmt, p in (("mat", mat), ("npz", npz)):
        r = CliRunner().invoke(main, ["log", "dump", "latest", "--format", fmt, "--out", str(p)])
        assert r.exit_code == 0, r.output
    m = scipy.io.loadmat(str(mat))
    with np.load(npz) as z:
        for name in z.files:
            if name == "meta":
                continue
            key = "rec_flags" if name == "flags" else name
            nan_ok = z[name].dtype.kind == "f"
            assert np.array_equal(m[key].ravel(), z[name], equal_nan=nan_ok), name
            assert m[key].dtype == z[name].dtype, name
    assert m["state_name"].ravel()[-1] == "TRIPPED"
    units = m["meta"]["units"][0, 0]
    assert units["tau"][0, 0][0] == "N*m"
    assert json.loads(m["meta"]["config_json"][0, 0][0])["controller"]["kind"] == "fl"


def test_binary_formats_need_an_output_file(logged):
    r = CliRunner().invoke(main, ["log", "dump", "latest", "--format", "mcap"])
    assert r.exit_code == 2 and "--out" in r.output


def test_follow_streams_rows_within_100_ms_of_their_tick(tmp_path):
    from scope.scopehelp import Daemon, write_cfg

    from furuta_rt.core import Ring
    from furuta_rt.runtime import dirs

    d = Daemon(write_cfg(tmp_path), tmp_path)
    try:
        d.cli("arm")
        d.wait_state("ENGAGED")
        f = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "furuta_rt",
                "log",
                "dump",
                "--live",
                "--follow",
                "--config",
                d.cfg,
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        cfg = config.load_config(d.cfg)
        ring = Ring.open(dirs.ring_name(cfg), consumer=False)
        header, lags, ticks = None, [], []
        assert f.stdout is not None
        # The 3 s window starts at the header: the command's start-up (a second or
        # more on a loaded VM) is not what this test measures.
        while header is None:
            line = f.stdout.readline()
            assert line, f"log dump --follow ended before its header: {f.stderr.read()}"
            if not line.startswith("#"):
                header = line.strip().split(",")
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            line = f.stdout.readline()
            now_tick = int(ring.peek_latest(1)["tick"][0])
            tick = int(line.split(",")[0])
            ticks.append(tick)
            lags.append((now_tick - tick) * 1e-3)
        f.send_signal(signal.SIGINT)
        # read on until it exits: a follower blocked writing into a full pipe
        # (this test stopped reading) could not reach its Ctrl-C handling
        _, err = f.communicate(timeout=30)
        assert f.returncode == 0, err
        assert header[:3] == ["tick", "t", "q1"] and "t_run" in header
        assert len(ticks) > 1000 and (np.diff(ticks) > 0).all()  # every tick, in order
        assert np.median(lags) < 0.1, np.percentile(lags, [50, 90, 99])
    finally:
        assert d.stop() == 0


def test_json_lines_one_object_per_record_nan_as_null():
    from furuta_rt.runtime import exports

    _, recs = two_engagements()
    recs = recs[:5].copy()
    recs["q1"][2] = np.nan  # as on hardware: no true position
    lines = list(exports.json_lines(recs, 1e-3))
    rows = [json.loads(ln) for ln in lines]  # strict JSON: no NaN token
    assert len(rows) == 5 and all(ln.endswith("\n") for ln in lines)
    assert rows[2]["q1"] is None and rows[1]["q1"] == recs["q1"][1]
    assert rows[0]["t_run"] == recs["tick"][0] * 1e-3 and rows[0]["state_name"] == "ENGAGED"
    assert "flags" not in rows[0] and rows[0]["rec_flags"] == int(recs["flags"][0])
