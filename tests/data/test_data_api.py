"""Runs as data (issue 26, item 1): furuta_rt.data lists the runs of a log
directory with their metadata, opens one as a pandas DataFrame (units and
metadata in attrs, flags and modes decoded, both time axes), compares runs
in one table; bad input is a clear error and the rest stays readable; the
examples make the paper's figures from it."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import ROOT
from runtime.test_exports import logged, two_engagements  # noqa: F401  (fixture)

from furuta_rt import data, recschema
from furuta_rt.cli import main
from furuta_rt.core import lib
from furuta_rt.engine import logs
from furuta_rt.runtime import exports

pd = pytest.importorskip("pandas")


def log_dir(_unused):
    import os

    return os.environ["LOGS_DIRECTORY"]


def test_runs_lists_each_run_with_its_metadata(logged):  # noqa: F811
    cfg, recs = logged
    d = log_dir(None)
    (info,) = data.runs(d)
    path = logs.list_runs(d)[0]
    assert info.name == path.name and info.controller == "fl"
    assert info.records == len(recs) and info.engagements == 2
    assert info.end_state == "TRIPPED" and info.trip_cause == "q2_limit"
    assert info.status == "complete" and info.error is None
    assert info.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert info.config["controller"]["kind"] == "fl"
    # the indexes per engagement are those of `log summary`
    r = CliRunner().invoke(main, ["log", "summary", "latest", "--json"])
    assert r.exit_code == 0, r.output
    assert [ix["mav_e"] for ix in info.indexes] == [x["mav_e"] for x in json.loads(r.output)]
    json.dumps(info.to_dict())  # plain data


def test_the_dataframe_decodes_flags_modes_and_carries_units(logged):  # noqa: F811
    _, recs = logged
    run = data.open_run("latest", log_dir(None))
    df = run.to_dataframe()
    assert len(df) == len(recs) and df.index.name == "tick"
    assert (df["tau"].to_numpy() == recs["tau"]).all()
    assert (df["t_run"].to_numpy() == recs["tick"] * 1e-3).all()
    assert (np.diff(df["t_run"]) > 0).all() and (np.diff(df["t"]) < 0).any()
    for name, const in data.FLAGS:
        assert (df[name].to_numpy() == ((recs["flags"] & getattr(lib, const)) != 0)).all()
    assert df["engaged"].sum() == 2 and df["tripped"].sum() == 1
    assert list(df["engagement"].unique()) == [1, 2]
    assert df["mode"].iloc[0] == "control" and df["mode"].iloc[-1] == "tripped"
    assert df["state_name"].iloc[-1] == "TRIPPED" and df["trip_cause_name"].iloc[-1] == "q2_limit"
    assert (df["e1"] == df["qd1"] - df["q1"]).all()
    u = df.attrs["units"]
    assert u["tau"] == "N*m" and u["q1"] == "rad" and u["wake_latency_us"] == "us"
    assert set(u) == set(df.columns) and all(u.values())  # a unit for every column
    # the units are the exports' (derived from the record schema), ASCII
    flag_cols = {n for n, _ in data.FLAGS}  # `clamped` here is the flag bit, a bool
    assert all(u[k] == exports.UNITS[k] for k in set(df.columns) & set(exports.UNITS) - flag_cols)
    assert u["clamped"] == "bool (FR_RECF_CLAMPED)"
    assert all(v.isascii() for v in u.values())
    # one boolean column per flag bit of the record schema
    assert [c for _, c in data.FLAGS] == [f"FR_RECF_{f.name}" for f in recschema.FLAGS]
    assert df.attrs["controller"] == "fl" and df.attrs["period_s"] == 1e-3
    assert df.attrs["trip_cause"] == "q2_limit" and df.attrs["sha256"] == run.sha256


def test_one_engagement_restarts_t_and_carries_its_indexes(logged):  # noqa: F811
    _, recs = logged
    run = data.open_run("latest", log_dir(None))
    sl = logs.engagements(recs)[1]
    df = run.to_dataframe(engagement=2)
    assert len(df) == sl.stop - sl.start and df["t"].iloc[0] == 0.0
    assert (df["engagement"] == 2).all()
    assert df.attrs["engagement"] == 2
    assert df.attrs["indexes"]["end"] == "tripped: q2_limit"
    assert len(run.to_dataframe(engagement=-1)) == len(df)
    with pytest.raises(data.DataError, match="no engagement 3: this run has 2"):
        run.to_dataframe(engagement=3)


def test_compare_puts_runs_in_one_table(logged, tmp_path):  # noqa: F811
    cfg, recs = logged
    d = log_dir(None)
    w = logs.LogWriter(f"{d}/run-20260202-000000-fl.frlog", logs.header(cfg))
    w.records(recs[: len(recs) // 2])  # the first engagement only, no stop event
    w.close()
    t = data.compare(["run-20260201", "run-20260202"], directory=d)
    assert list(t.index) == ["run-20260201-000000-fl", "run-20260202-000000-fl"]
    assert t["mav_e"].iloc[0] == pytest.approx(t["mav_e"].iloc[1])
    assert t["status"].iloc[1].startswith("incomplete")
    assert t.attrs["units"]["rms_tau"] == "N*m"
    with pytest.raises(data.DataError, match="no engagement 2: this run has 1"):
        data.compare(["run-20260202"], engagement=2, directory=d)


def test_bad_input_is_a_clear_error_and_the_rest_stays_readable(logged, tmp_path):  # noqa: F811
    d = log_dir(None)
    good = logs.list_runs(d)[0]
    (tmp_path / "junk.frlog").write_bytes(b"not a log")
    (tmp_path / "logs" / "run-20260203-000000-fl.frlog").write_bytes(b"GARBAGE" * 10)
    cut = tmp_path / "logs" / "run-20260204-000000-fl.frlog"
    cut.write_bytes(good.read_bytes()[:-100])
    infos = {i.name: i for i in data.runs(d)}
    assert len(infos) == 3
    bad = infos["run-20260203-000000-fl.frlog"]
    assert bad.error and "not a furuta-rt run log" in bad.error
    assert infos["run-20260204-000000-fl.frlog"].status.startswith("truncated at byte")
    assert infos[good.name].status == "complete"
    # a truncated run still opens, up to its last complete block
    assert len(data.open_run(cut).to_dataframe()) > 0
    with pytest.raises(data.DataError, match="not a furuta-rt run log"):
        data.open_run(tmp_path / "junk.frlog")
    with pytest.raises(data.DataError, match="not a log directory"):
        data.runs(tmp_path / "junk.frlog")
    with pytest.raises(data.DataError, match="no such log directory"):
        data.runs(tmp_path / "nowhere")
    with pytest.raises(data.DataError, match="no run 'nothing-like-it'"):
        data.open_run("nothing-like-it", d)
    # `log ls` goes through the same reader: the bad one named, the others listed
    r = CliRunner().invoke(main, ["log", "ls"])
    assert r.exit_code == 0, r.output
    assert "unreadable" in r.output and "complete, tripped: q2_limit" in r.output


def test_the_examples_make_the_paper_figures_from_the_api(logged, tmp_path):  # noqa: F811
    d = log_dir(None)
    out = tmp_path / "figs"
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "paper_figures.py"), "latest", "--dir", d,
         "--out", str(out)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    for name in ("tracking.png", "indexes.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = pd.read_csv(out / "table2.csv", index_col=0)
    assert table["controller"].iloc[0] == "fl" and np.isfinite(table["mav_e"].iloc[0])
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "timing.py"), "latest", "--dir", d],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    assert "wake_latency_us" in p.stdout and "timing from records" in p.stdout
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "paper_figures.py"), "nope", "--dir", d],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 2 and "no run 'nope'" in p.stderr
