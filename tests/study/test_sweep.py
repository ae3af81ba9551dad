"""Sweeps: the batch entry into the C core against the single free-run
(metrics.py, numpy), specs and their errors, the local pool and a Dask
LocalCluster giving the same table, seeded Monte Carlo over plant.model,
failed points and Ctrl-C."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import multiprocessing
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from click.testing import CliRunner
from conftest import CONFIGS, ROOT
from core.test_noalloc import build  # tests/core: the malloc-counting shim

from furuta_rt import config, core, params
from furuta_rt.cli import main
from furuta_rt.core import ffi, lib
from furuta_rt.engine import checks as validate
from furuta_rt.engine import experiment
from furuta_rt.hw import plant
from furuta_rt.study import sweep as sw
from furuta_rt.study import sweep_exec

FL_FAST = str(CONFIGS / "paper" / "fl-fast.yaml")
EXACT = ("mav_e", "rms_e", "rms_tau", "iae", "ise")
FITS = ("iae_fit", "ise_fit")
FIT_RTOL = 1e-9  # closed-form line in C against numpy.polyfit's lstsq: rounding only

GRID = """\
set:
  controller.fl.delta2: 10.0
axes:
  controller.fl.kp: [1.0, 2.0, 3.0]
  controller.fl.delta1: [4.0, 6.0, 8.0]
"""


#: a 1 s experiment, for CLI sweeps that only need some rows
SHORT = ["--set", "experiment.duration_s=1", "--set", "experiment.window_s=[0.5, 1]"]


def short(kind: str, *sets: str) -> dict:
    """A paper config cut to 4 s with the window [2, 4] s (test speed)."""
    return config.load_config(
        CONFIGS / "paper" / f"{kind}-fast.yaml",
        ["experiment.duration_s=4", "experiment.window_s=[2.0, 4.0]", *sets],
    )


def batch(cfgs, lanes=4):
    exps = ffi.new("fr_batch_exp[]", len(cfgs))
    for i, c in enumerate(cfgs):
        params.batch_exp(exps[i], c)
    out, _ = core.batch_run(exps, len(cfgs), lanes)
    return [out[i] for i in range(len(cfgs))]


def assert_same_indexes(r, ix: dict) -> None:
    for k in EXACT:
        a, b = getattr(r, k), ix[k]
        assert a == b or (math.isnan(a) and math.isnan(b)), (k, a, b)
    for k in FITS:
        for part in ("m", "b"):
            a, b = getattr(r, f"{k}_{part}"), ix[k][part]
            if math.isnan(b):
                assert math.isnan(a)
            else:
                assert abs(a - b) <= FIT_RTOL * max(abs(b), 1e-12), (k, part, a, b)


# ---- the C batch against the single run -------------------------------------------


def test_plant_lanes_step_like_fr_plant_step_bit_for_bit(rng):
    """The interleaved RK4 of batch.c is the plant of plant.c, bit for bit,
    also at speeds where the sin/cos series gives way to libm."""
    n = 5
    ref = [ffi.new("fr_plant *") for _ in range(n)]
    lanes = [ffi.new("fr_plant *") for _ in range(n)]
    for i in range(n):
        pp = ffi.new("fr_plant_params *")
        pp.model.theta = list(np.array(config.THETA_PAPER) * (1 + 0.1 * rng.standard_normal(9)))
        pp.model.beta = 100.0
        pp.substeps, pp.counts_per_rev, pp.tau_max_nm = 10, 0, 3.0
        pp.x0 = [0.1 * i, 0.05 * i - 0.1, 20.0 * i, -60.0 * i]
        assert lib.fr_plant_init(ref[i], pp) == 0 and lib.fr_plant_init(lanes[i], pp) == 0
    arr = ffi.new("fr_plant *[]", lanes)
    for k in range(300):
        tau = [4.0 * math.sin(0.05 * k + i) for i in range(n)]  # some beyond tau_max
        for i in range(n):
            lib.fr_plant_step(ref[i], tau[i], 1e-3)
        lib.fr_plant_step_lanes(arr, tau, n, 1e-3)
    for i in range(n):
        assert list(ref[i].x) == list(lanes[i].x)


@pytest.mark.parametrize(
    "kind, sets",
    [
        ("fl", ()),
        ("pid", ()),
        ("ot", ()),
        ("fl", ("plant.counts_per_rev=1000",)),
        ("fl", ("velocity.method=filtered", "reference.ramp_s=0.5", "plant.substeps=2")),
        ("fl", ("plant.model.theta1=0.07", "plant.model.beta=50")),
    ],
)
def test_batch_indexes_equal_free_run(kind, sets):
    """MAV, RMS, IAE, ISE bit for bit those of metrics.py over the records of
    the single free-run; the fit lines to rounding; every lane count."""
    cfg = short(kind, *sets)
    single = experiment.free_run(cfg)
    for lanes in (1, 3):
        for r in batch([cfg] * 3, lanes):
            assert r.status == 0
            assert_same_indexes(r, single.indexes)
            assert experiment.batch_end_state(r) == single.state
            assert core.trip_name(r.trip_cause) == single.trip_cause
            assert r.peak_tau_nm == np.abs(single.records["tau"]).max()
            assert r.ticks == len(single.records)


def test_batch_trip_and_window_before_it():
    """A run that trips: the same cause and tick as the single run, the end
    state TRIPPED, the indexes over the engaged samples before the trip (as
    experiment.judge); a window with fewer than two samples: NaN."""
    cfg = short(
        "fl",
        "plant.initial_state.q2_rad=0.04",
        "safety.q2_limit_rad=0.06",
        "arming.catch_q2_rad=0.05",
        "controller.fl.kp=40",
    )
    single = experiment.free_run(cfg)
    assert single.state == "TRIPPED"
    (r,) = batch([cfg])
    assert experiment.batch_end_state(r) == "TRIPPED"
    assert core.trip_name(r.trip_cause) == single.trip_cause
    tripped = np.flatnonzero(single.records["flags"] & lib.FR_RECF_TRIPPED)[0]
    assert r.trip_tick == single.records["tick"][tripped]
    assert_same_indexes(r, single.indexes)
    tiny = short("fl", "experiment.window_s=[3.9995, 4.0]")
    (r,) = batch([tiny])
    assert r.n_window == 1 and math.isnan(r.mav_e) and math.isnan(r.iae_fit_m)


def test_batch_mixed_experiments_in_one_call():
    """Lanes with different durations, periods and substeps in one call: each
    the same as alone."""
    cfgs = [
        short("fl"),
        short("pid", "experiment.duration_s=3", "experiment.window_s=[1, 3]"),
        short("ot", "plant.substeps=3"),
        short("fl", "loop.period_s=0.002"),
    ]
    for c, r in zip(cfgs, batch(cfgs, 4)):
        assert_same_indexes(r, experiment.free_run(c).indexes)


def test_run_batch_bad_point_is_a_row_not_a_lost_batch():
    good = short("fl")
    # past validation (no config.replace, which refuses it): the core refuses it
    bad = dataclasses.replace(good, plant=dataclasses.replace(good.plant, substeps=0))
    rows = dict(sweep_exec.run_batch([(0, good), (1, bad), (2, good)], lanes=2))
    assert rows[1]["error"] and "rejected" in rows[1]["error"]
    assert rows[0]["mav_e"] == rows[2]["mav_e"] == experiment.free_run(good).indexes["mav_e"]


# ---- plant.model ---------------------------------------------------------------------


def test_plant_model_defaults_to_model_and_only_the_plant_takes_it():
    cfg = config.load_config(FL_FAST)
    th, beta = plant.plant_theta(cfg)
    assert th == params.theta(cfg) and beta == cfg.model.beta
    cfg2 = config.load_config(FL_FAST, ["plant.model.theta5=0.6", "plant.model.beta=40"])
    th2, beta2 = plant.plant_theta(cfg2)
    assert th2[4] == 0.6 and beta2 == 40 and th2[:4] == th[:4]
    pp, lp = plant.plant_params(cfg2), params.loop_params(cfg2)  # kept alive while read
    assert list(pp.model.theta)[4] == 0.6
    assert list(lp.model.theta)[4] == cfg2.model.theta5
    # a different plant gives a different run; the controller is the same
    a = experiment.free_run(short("fl")).indexes["mav_e"]
    b = experiment.free_run(short("fl", "plant.model.theta5=0.6")).indexes["mav_e"]
    assert a != b


def test_singular_plant_model_is_a_config_error():
    cfg = config.load_config(FL_FAST, ["plant.model.theta3=0.03"])  # theta3^2 > theta1 theta4
    errs = [f for f in validate.findings(cfg) if f.level == "error"]
    assert any(f.path == "plant.model" and "singular" in f.allowed for f in errs)


# ---- specs ------------------------------------------------------------------------------


def spec(text: str) -> sw.Spec:
    return sw.parse_spec(yaml.safe_load(text), "spec.yaml")


def test_grid_points_and_their_configs():
    s = spec(GRID)
    pts = sw.points(s, config.load_config(FL_FAST))
    assert len(pts) == 9 and all(p.cfg is not None for p in pts)
    assert [(p.inputs["controller.fl.kp"], p.inputs["controller.fl.delta1"]) for p in pts[:4]] == [
        (1.0, 4.0),
        (1.0, 6.0),
        (1.0, 8.0),
        (2.0, 4.0),
    ]
    assert pts[4].cfg.controller.fl.to_dict() == {
        "kp": 2.0,
        "delta1": 6.0,
        "delta2": 10.0,
        "allow_untuned": False,
    }


def test_axis_forms_zip_and_random():
    s = spec("""
axes:
  controller.fl.kp: {linspace: [1, 2, 3]}
  plant.counts_per_rev: {range: [1000, 4001, 1000]}
zip:
  plant.initial_state.q1_rad: [0.0, 0.1]
  plant.initial_state.q2_rad: [0.0, 0.02]
samples: 2
random:
  plant.initial_state.dq1_rad_s: {uniform: [-0.1, 0.1]}
  plant.substeps: {choice: [2, 10]}
""")
    pts = sw.points(s, config.load_config(FL_FAST))
    assert s.grid_size == 3 * 4 * 2 and len(pts) == 48
    kps = sorted({p.inputs["controller.fl.kp"] for p in pts})
    assert kps == [1.0, 1.5, 2.0]
    assert sorted({p.inputs["plant.counts_per_rev"] for p in pts}) == [1000, 2000, 3000, 4000]
    assert {
        (p.inputs["plant.initial_state.q1_rad"], p.inputs["plant.initial_state.q2_rad"])
        for p in pts
    } == {(0.0, 0.0), (0.1, 0.02)}
    for p in pts:
        assert p.cfg.plant.initial_state.dq1_rad_s == p.inputs["plant.initial_state.dq1_rad_s"]
        assert p.cfg.plant.substeps in (2, 10)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("axes: {controller.fl.kpp: [1, 2]}", "did you mean 'kp'"),
        ("axes: {controller.fl.kp: []}", "at least one value"),
        ("axes: {controller.fl: [1]}", "not a section"),
        ("axes: {controller.fl.kp: [1, -2]}", "axes.controller.fl.kp[1]"),
        ("axis: {controller.fl.kp: [1]}", "did you mean 'axes'"),
        ("perturb: {plant.model.theta1: {relative: 0.1}}", "samples"),
        ("samples: 3\nperturb: {model.theta1: {relative: 0.1}}", "simulated rig's model"),
        ("samples: 3\nperturb: {plant.model.theta1: {relative: 1.5, dist: uniform}}", "< 1"),
        (
            "samples: 3\nperturb: {plant.model.theta1: {relative: 0.1, dist: cauchy}}",
            "normal or uniform",
        ),
        ("samples: 3\nrandom: {controller.fl.kp: {uniform: [2, 1]}}", "lo < hi"),
        ("zip: {controller.fl.kp: [1, 2], controller.fl.delta1: [4]}", "2 values"),
        ("set: {controller.fl.kp: 2}\naxes: {controller.fl.kp: [1]}", "already varied"),
    ],
)
def test_bad_specs_are_errors_that_name_the_key(text, fragment):
    with pytest.raises(sw.SpecError) as e:
        spec(text)
    assert fragment in str(e.value)


def read_rows(path: Path) -> list:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write(tmp_path: Path, text: str, name: str = "spec.yaml") -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_a_sweep_in_this_process_leaves_its_signal_handlers_alone(tmp_path):
    """`sweep` run in a caller's process (CliRunner here, a notebook) puts the
    caller's SIGINT and SIGTERM handlers back; only as its own process does
    the command leave them ignored as it exits (a child started after would
    inherit an ignored signal)."""
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            FL_FAST,
            *SHORT,
            "--spec",
            write(tmp_path, "axes: {controller.fl.kp: [1.0, 2.0]}"),
            "--out",
            str(tmp_path / "out"),
            "--no-plots",
        ],
    )
    assert r.exit_code == 0, r.output
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_cli_bad_spec_is_exit_2_before_any_work(tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            FL_FAST,
            "--spec",
            write(tmp_path, "axes: {controller.fl.kp: []}"),
            "--out",
            str(out),
        ],
    )
    assert r.exit_code == 2 and "axes.controller.fl.kp" in r.output and "empty axis" in r.output
    assert not out.exists()


def test_cli_perturbation_that_makes_m_singular(tmp_path):
    """Every point singular: an error before any work.  Some points: rows."""
    out = tmp_path / "out"
    all_bad = (
        "set: {plant.model.theta3: 0.03}\nsamples: 4\nseed: 1\n"
        "perturb: {plant.model.theta1: {relative: 0.01}}"
    )
    r = CliRunner().invoke(
        main, ["sweep", "--config", FL_FAST, "--spec", write(tmp_path, all_bad), "--out", str(out)]
    )
    assert r.exit_code == 2 and "singular" in r.output and not out.exists()
    some = "samples: 40\nseed: 3\nperturb: {plant.model.theta3: {relative: 0.9, dist: uniform}}"
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            FL_FAST,
            *SHORT,
            "--spec",
            write(tmp_path, some),
            "--out",
            str(out),
            "--workers",
            "1",
        ],
    )
    assert r.exit_code == 1, r.output
    rows = read_rows(out / "results.csv")
    bad = [x for x in rows if x["error"]]
    assert 0 < len(bad) < 40 and all("singular" in x["error"] for x in bad)
    ran = [x for x in rows if not x["error"]]
    assert all(x["mav_e"] != "nan" for x in ran if x["state"] == "COMPLETED")
    # one that trips before the window has no engaged sample in it: NaN, as `run` says
    early = [x for x in ran if x["state"] == "TRIPPED" and float(x["trip_t_s"]) < 0.5]
    assert early and all(x["mav_e"] == "nan" for x in early)


def test_cli_scheduler_that_does_not_answer(tmp_path):
    pytest.importorskip(
        "distributed", reason="the [cluster] extra (dask[distributed]) is not installed"
    )
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            FL_FAST,
            "--spec",
            write(tmp_path, GRID),
            "--out",
            str(tmp_path / "out"),
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            "--scheduler-timeout",
            "1",
        ],
    )
    assert r.exit_code == 2 and "no Dask scheduler answered" in r.output
    assert time.monotonic() - t0 < 30 and not (tmp_path / "out").exists()


# ---- the grid, locally and on Dask, against single runs -----------------------------------


def single_run_summary(tmp_path: Path, sets: list) -> dict:
    js = tmp_path / "s.json"
    r = CliRunner().invoke(
        main,
        [
            "run",
            "--config",
            FL_FAST,
            "--free-run",
            "--force",
            "--summary-json",
            str(js),
            *sum((["--set", s] for s in sets), []),
        ],
    )
    assert r.exit_code in (0, 3), r.output
    return json.loads(js.read_text())


def check_rows_equal_single_runs(tmp_path: Path, rows: list, keys: list, extra: list) -> None:
    """Each row is the summary of its single run (NaN there written as null)."""
    for row in rows:
        s = single_run_summary(tmp_path, extra + [f"{k}={row[k]}" for k in keys])
        for k in EXACT:
            a = float(row[k])
            assert a == s[k] or (s[k] is None and math.isnan(a)), (row["point"], k)
        for k in FITS:
            for part in ("m", "b"):
                a, b = float(row[f"{k}.{part}"]), s[k][part]
                if b is None:
                    assert math.isnan(a), (row["point"], k, part)
                else:
                    assert abs(a - b) <= FIT_RTOL * abs(b), (row["point"], k, part)
        assert row["state"] == s["state"] and row["trip_cause"] == s["trip_cause"]
        assert int(row["ticks"]) == s["ticks"]


@pytest.fixture(scope="module")
def dask_cluster():
    pytest.importorskip(
        "distributed", reason="the [cluster] extra (dask[distributed]) is not installed"
    )
    from distributed import LocalCluster

    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    )
    yield cluster
    cluster.close()


def run_grid_locally(tmp_path: Path) -> Path:
    local = tmp_path / "local"
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            FL_FAST,
            "--spec",
            write(tmp_path, GRID),
            "--out",
            str(local),
            "--workers",
            "2",
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    return local


def test_grid_rows_equal_single_runs(tmp_path):
    """A 3x3 gain grid on the local pool: each row is `run --free-run
    --summary-json` of its point."""
    local = run_grid_locally(tmp_path)
    rows = read_rows(local / "results.csv")
    assert len(rows) == 9 and not any(x["error"] for x in rows)
    check_rows_equal_single_runs(
        tmp_path, rows, ["controller.fl.kp", "controller.fl.delta1"], ["controller.fl.delta2=10"]
    )
    summary = (local / "summary.md").read_text()
    assert "9 of 9 done" in summary and "Lowest MAV{e}" in summary
    try:
        import matplotlib  # noqa: F401
    except ImportError:  # the plot extra is optional: no figures then
        assert not (local / "heatmap_mav_e.png").exists()
    else:
        assert (local / "heatmap_mav_e.png").stat().st_size > 1000


def test_grid_on_dask_identical_to_the_local_pool(tmp_path, dask_cluster):
    """The same grid on a Dask LocalCluster with 2 workers (small batches, so
    both workers take some): the same results.csv, byte for byte."""
    local = run_grid_locally(tmp_path)
    remote = tmp_path / "dask"
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            FL_FAST,
            "--spec",
            str(tmp_path / "spec.yaml"),
            "--out",
            str(remote),
            "--scheduler",
            dask_cluster.scheduler_address,
            "--batch-size",
            "2",
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    assert (local / "results.csv").read_bytes() == (remote / "results.csv").read_bytes()
    assert "Dask at tcp://" in (remote / "summary.md").read_text()


def test_parquet_holds_the_same_table(tmp_path):
    pq = pytest.importorskip(
        "pyarrow.parquet",
        reason="pyarrow (the [cluster] extra) is not installed: no results.parquet",
    )
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            FL_FAST,
            "--set",
            "experiment.duration_s=2",
            "--set",
            "experiment.window_s=[1, 2]",
            "--spec",
            write(tmp_path, GRID),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
            "--no-plots",
        ],
    )
    assert r.exit_code == 0, r.output
    table = pq.read_table(out / "results.parquet").to_pylist()
    rows = read_rows(out / "results.csv")
    assert len(table) == len(rows) == 9
    for t, c in zip(table, rows):
        assert t["mav_e"] == float(c["mav_e"]) and t["controller.fl.kp"] == float(
            c["controller.fl.kp"]
        )
        assert t["state"] == c["state"] and t["point"] == int(c["point"])


def test_grid_with_untuned_points_gives_error_rows(tmp_path):
    """The issue's grid on fl-fast: Δ1 = 8 breaks Δ2 > κ2 at Δ2 = 8, so those
    three points are rows with the config error, the other six run."""
    text = "axes:\n  controller.fl.kp: [1.0, 2.0, 3.0]\n  controller.fl.delta1: [4.0, 6.0, 8.0]\n"
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            FL_FAST,
            "--spec",
            write(tmp_path, text),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
    )
    assert r.exit_code == 1
    rows = read_rows(out / "results.csv")
    bad = [x for x in rows if x["error"]]
    assert [x["controller.fl.delta1"] for x in bad] == ["8.0"] * 3
    assert all("kappa2" in x["error"] for x in bad)
    assert all(float(x["mav_e"]) > 0 for x in rows if not x["error"])


# ---- Monte Carlo -----------------------------------------------------------------------------

MC = """\
samples: 24
seed: 1
perturb:
  plant.model.theta*: {relative: 0.1}
  plant.model.beta: {relative: 0.2, dist: uniform}
"""


def test_monte_carlo_reproducible_bit_for_bit_from_its_seed(tmp_path):
    spec_path = write(tmp_path, MC)
    common = ["sweep", "--config", FL_FAST, "--spec", spec_path, "--quiet", "--no-plots"]
    r1 = CliRunner().invoke(main, common + ["--out", str(tmp_path / "a"), "--workers", "2"])
    r2 = CliRunner().invoke(
        main,
        common
        + ["--out", str(tmp_path / "b"), "--workers", "1", "--batch-size", "5", "--lanes", "3"],
    )
    assert r1.exit_code in (0, 1) and r2.exit_code == r1.exit_code
    a, b = (
        (tmp_path / "a" / "results.csv").read_bytes(),
        (tmp_path / "b" / "results.csv").read_bytes(),
    )
    assert a == b
    rows = read_rows(tmp_path / "a" / "results.csv")
    th1 = np.array([float(x["plant.model.theta1"]) for x in rows])
    assert len(set(th1)) == 24 and abs(th1.mean() / config.THETA_PAPER[0] - 1) < 0.1
    beta = np.array([float(x["plant.model.beta"]) for x in rows])
    assert np.all(np.abs(beta / 100.0 - 1) <= 0.2)
    # another seed, other draws
    write(tmp_path, MC.replace("seed: 1", "seed: 2"), "spec2.yaml")
    r3 = CliRunner().invoke(
        main,
        common[:4]
        + [str(tmp_path / "spec2.yaml"), "--quiet", "--no-plots", "--out", str(tmp_path / "c")],
    )
    assert r3.exit_code in (0, 1)
    assert (
        read_rows(tmp_path / "c" / "results.csv")[0]["plant.model.theta1"]
        != rows[0]["plant.model.theta1"]
    )
    # a perturbed point is the single run with those plant.model values (the
    # controllers keep model): point 3, and the first that ran to its end
    completed = [x for x in rows if x["state"] == "COMPLETED"]
    assert completed
    keys = [f"plant.model.theta{i}" for i in range(1, 10)] + ["plant.model.beta"]
    check_rows_equal_single_runs(tmp_path, [rows[3], completed[0]], keys, [])


def test_samples_do_not_depend_on_the_grid():
    base = config.load_config(FL_FAST)
    alone = sw.points(spec(MC), base)
    gridded = sw.points(spec(MC + "axes: {controller.fl.kp: [1.0, 2.0]}\n"), base)
    assert (
        [p.inputs["plant.model.theta2"] for p in alone]
        == [p.inputs["plant.model.theta2"] for p in gridded[:24]]
        == [p.inputs["plant.model.theta2"] for p in gridded[24:]]
    )


# ---- progress and Ctrl-C -------------------------------------------------------------------


def test_progress_line_shows_done_rate_and_time_left():
    buf = io.StringIO()
    p = sweep_exec.Progress(100, stream=buf)
    p.settled(10, 10)
    time.sleep(0.05)
    p.update(30)
    line = p.line()
    assert "40/100 points" in line and "/s" in line and "left" in line and "10 errors" in line
    assert buf.getvalue().count("\n") >= 1  # not a terminal: a line per 10 %


def test_interrupt_keeps_what_finished():
    cfgs = [
        (i, short("pid", "experiment.duration_s=1", "experiment.window_s=[0.5, 1]"))
        for i in range(12)
    ]
    seen = []

    for workers in (1, 2):
        seen.clear()
        stop = sweep_exec.Stop()

        def stop_after_first(got, stop=stop):
            seen.append(len(got))
            if len(seen) == 2:
                stop.request()

        rows, interrupted = sweep_exec.execute(
            cfgs, workers=workers, size=3, lanes=2, on_rows=stop_after_first, stop=stop
        )
        assert interrupted and 6 <= len(rows)
        if workers == 1:  # in this process nothing runs after the interrupt
            assert len(rows) == 6
        assert all(r["mav_e"] > 0 for r in rows.values())


@pytest.mark.parametrize(
    "engine, sig, times",
    [
        ("pool", signal.SIGINT, 1),
        ("dask", signal.SIGINT, 1),
        ("pool", signal.SIGTERM, 1),
        ("pool", signal.SIGINT, 1000),
    ],
    ids=["pool", "dask", "pool-sigterm", "pool-ctrl-c-held"],
)
def test_sigint_stops_the_sweep_cleanly_and_writes_the_finished_rows(
    tmp_path, engine, sig, times, request
):
    """Ctrl-C (or a batch system's SIGTERM) on a real `furuta-rt sweep`
    process: exit 128 + the signal, the rows that finished in results.csv,
    no traceback and no hang; on the pool and on Dask, and with Ctrl-C held
    down (up to 1000 signals 0.5 ms apart, until it exits: a
    KeyboardInterrupt raised in the pool's locking left a future's lock held
    and the shutdown waiting for ever; a handler that took a lock, as
    threading.Event.set does, deadlocked when a second signal ran it inside
    the first)."""
    how = ["--workers", "2"]
    if engine == "dask":
        how = ["--scheduler", request.getfixturevalue("dask_cluster").scheduler_address]
    spec_path = write(
        tmp_path, "samples: 4000\nseed: 1\nperturb: {plant.model.theta*: {relative: 0.05}}\n"
    )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "sweep",
            "--config",
            FL_FAST,
            "--spec",
            spec_path,
            "--out",
            str(out),
            *how,
            "--batch-size",
            "8",
            "--no-plots",
        ],
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        start_new_session=True,  # its own process group, as a batch job's
    )
    deadline = time.monotonic() + 60
    buf = ""
    while time.monotonic() < deadline:  # wait for the first progress line (10 %)
        line = proc.stderr.readline()
        buf += line
        if "points," in line:
            break
    for k in range(times):
        if proc.poll() is not None:
            break
        if sig == signal.SIGTERM:  # a batch system signals the whole job
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        time.sleep(0.0005)
    _, err = proc.communicate(timeout=60)
    err = buf + err
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err and "interrupted" in err
    rows = read_rows(out / "results.csv")
    assert 0 < len(rows) < 4000
    assert all(x["error"] == "" for x in rows)
    assert all(float(x["mav_e"]) > 0 for x in rows if x["state"] == "COMPLETED")
    assert "interrupted" in (out / "summary.md").read_text()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_workers_die_with_a_killed_sweep(tmp_path):
    """SIGKILL of a `sweep` process (or the OOM killer): its pool workers,
    which ignore SIGINT and SIGTERM, go with it instead of waiting on the
    pool's queue for ever (as orphans of such a run once did for an hour)."""
    spec_path = write(
        tmp_path, "samples: 4000\nseed: 1\nperturb: {plant.model.theta1: {relative: 0.05}}\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "furuta_rt", "sweep", "--config", FL_FAST, "--spec", spec_path]
        + ["--out", str(tmp_path / "out"), "--workers", "2", "--batch-size", "8", "--no-plots"],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        cwd=ROOT,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and "points," not in proc.stderr.readline():
        pass
    kids = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
    assert len(kids) >= 2, kids
    proc.kill()
    proc.wait(10)
    end = time.monotonic() + 10
    alive = kids
    while alive and time.monotonic() < end:
        alive = [k for k in kids if Path(f"/proc/{k}").exists() and _not_zombie(k)]
        time.sleep(0.05)
    assert alive == [], alive


def _not_zombie(pid: str) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except (OSError, IndexError):
        return False


def test_batch_allocates_per_experiment_not_per_tick(tmp_path):
    """The malloc-counting shim of test_noalloc around fr_batch_run: as many
    allocations for 20 000 ticks as for 1 000 (the loop and plant of each
    experiment, made before its first tick)."""
    shim, _ = build(tmp_path)
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    probe = tmp_path / "alloc_probe_batch"
    csrc = ROOT / "csrc"
    subprocess.run(
        [
            cc,
            "-std=c11",
            "-O2",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-D_GNU_SOURCE",
            f"-I{csrc}",
            str(ROOT / "tests" / "c" / "alloc_probe_batch.c"),
            *sorted(str(p) for p in csrc.glob("*.c")),
            "-lm",
            "-lpthread",
            "-ldl",
            "-lrt",
            "-o",
            str(probe),
        ],
        check=True,
    )
    proc = subprocess.run(
        [str(probe)],
        env={**os.environ, "LD_PRELOAD": str(shim)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["armed"] == 1
    assert out["allocs_1000"] == out["allocs_20000"] == 12  # a loop and a plant each


def _dies_on_point_5(items, lanes=4, base=None):
    if any(i == 5 for i, _ in items):
        os._exit(1)  # a worker killed (a crash, the OOM killer)
    return _real_run_batch(items, lanes, base)


_real_run_batch = sweep_exec.run_batch


def test_a_worker_that_dies_loses_only_its_batch(monkeypatch):
    """The pool breaks when a worker dies: the unfinished batches run again,
    each in a process of its own; only the batch that kills its process
    again comes back as error rows."""
    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("needs the fork start method (the patched batch function is inherited)")
    monkeypatch.setattr(sweep_exec, "run_batch", _dies_on_point_5)
    cfg = short("pid", "experiment.duration_s=1", "experiment.window_s=[0.5, 1]")
    rows, interrupted = sweep_exec.execute([(i, cfg) for i in range(12)], workers=2, size=2)
    assert not interrupted and sorted(rows) == list(range(12))
    lost = sorted(i for i, r in rows.items() if r["error"])
    assert lost == [4, 5] and "died" in rows[5]["error"]
    assert all(rows[i]["mav_e"] == rows[0]["mav_e"] for i in rows if i not in (4, 5))


def test_dask_workers_are_checked_before_any_work(dask_cluster):
    """A worker with another furuta-rt is an error up front, not a table of
    failed rows."""
    from distributed import Client

    with Client(dask_cluster.scheduler_address) as client:
        assert sweep_exec.check_workers(client) == 2
        with pytest.raises(sweep_exec.ExecError, match="install the same version"):
            sweep_exec.check_workers(client, expected="0.0-other")


def test_list_valued_keys_as_axes(tmp_path):
    """An axis over a list-valued key (tau_pid's gains): its values in the
    table as written, the figures made, each row its own run."""
    text = (
        "set: {experiment.duration_s: 2, experiment.window_s: [1, 2]}\n"
        "axes:\n  controller.pid.k_pd: [[1.62, 8.1, 0.89, 1.18], [2.0, 9.0, 1.0, 1.3]]\n"
        "  controller.pid.k_i: [[0.17, 1.75], [0.3, 2.0]]\n"
    )
    out = tmp_path / "out"
    r = CliRunner().invoke(
        main,
        [
            "sweep",
            "--config",
            str(CONFIGS / "paper" / "pid-fast.yaml"),
            "--spec",
            write(tmp_path, text),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
        ],
    )
    assert r.exit_code == 0, r.output
    rows = read_rows(out / "results.csv")
    assert rows[3]["controller.pid.k_pd"] == "[2.0, 9.0, 1.0, 1.3]"
    assert len({x["mav_e"] for x in rows}) == 4
    cfg = config.load_config(
        CONFIGS / "paper" / "pid-fast.yaml",
        [
            "experiment.duration_s=2",
            "experiment.window_s=[1, 2]",
            "controller.pid.k_pd=[2.0, 9.0, 1.0, 1.3]",
            "controller.pid.k_i=[0.3, 2.0]",
        ],
    )
    assert float(rows[3]["mav_e"]) == experiment.free_run(cfg).indexes["mav_e"]
