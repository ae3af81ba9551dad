"""Outputs created safely and checked before the work (issue 21, items 4, 9
and 10; issue 20's sweep overwrite): no link followed in a directory of
another user, such directories refused, nothing overwritten without
--force, a dangling link refused, the name really written checked."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt import outfiles
from furuta_rt.cli import main

FL_FAST = str(CONFIGS / "paper" / "fl-fast.yaml")
SPEC = "axes:\n  controller.fl.kp: [1.0, 2.0]\n"
SHORT = ["--set", "experiment.duration_s=1", "--set", "experiment.window_s=[0.5, 1]"]


def sweep(tmp_path: Path, out: Path, *extra: str):
    spec = tmp_path / "spec.yaml"
    spec.write_text(SPEC)
    args = ["sweep", "--config", FL_FAST, *SHORT, "--spec", str(spec), "--out", str(out)]
    return CliRunner().invoke(main, [*args, "--workers", "1", "--quiet", "--no-plots", *extra])


def test_sweep_refuses_an_out_directory_that_is_not_empty(tmp_path):
    out = tmp_path / "out"
    r = sweep(tmp_path, out)
    assert r.exit_code == 0, r.output
    before = (out / "results.csv").read_text()
    (out / "results.csv").write_text("mine\n")
    r = sweep(tmp_path, out)
    assert r.exit_code == 2 and "not empty" in r.output and "--force" in r.output
    assert (out / "results.csv").read_text() == "mine\n"
    r = sweep(tmp_path, out, "--force")
    assert r.exit_code == 0 and (out / "results.csv").read_text() == before


def test_a_link_planted_in_the_out_directory_is_replaced_not_followed(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("secret\n")
    victim.chmod(0o600)
    out = tmp_path / "out"
    out.mkdir()
    (out / "results.csv").symlink_to(victim)
    (out / "summary.md").symlink_to(tmp_path / "dangling")
    r = sweep(tmp_path, out, "--force")
    assert r.exit_code == 0, r.output
    assert victim.read_text() == "secret\n"
    assert not (out / "results.csv").is_symlink() and "point" in (out / "results.csv").read_text()
    assert not (out / "summary.md").is_symlink() and not (tmp_path / "dangling").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no staging left


@pytest.mark.root
def test_sweep_into_another_users_directory_is_refused(tmp_path):
    """The issue's reproduction: root's sweep overwrote a root-owned 0600
    file through `results.csv -> victim` in a directory another user made."""
    if os.geteuid() != 0:
        pytest.skip("needs root to make a directory of another user")
    victim = tmp_path / "victim"
    victim.write_text("secret\n")
    victim.chmod(0o600)
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "results.csv").symlink_to(victim)
    os.lchown(out / "results.csv", 65534, 65534)
    os.chown(out, 65534, 65534)
    r = sweep(tmp_path, out, "--force")
    assert r.exit_code == 2 and "belongs to nobody" in r.output and "another user" in r.output
    assert victim.read_text() == "secret\n"
    # a link of another user on the way to a directory of one's own
    mine = tmp_path / "mine"
    mine.mkdir()
    link = tmp_path / "via"
    link.symlink_to(mine)
    os.lchown(link, 65534, 65534)
    r = sweep(tmp_path, link / "out")
    assert r.exit_code == 2 and "symbolic link of nobody" in r.output
    assert not (mine / "out").exists()


def test_sweep_out_that_cannot_be_made_is_found_before_the_work(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = sweep(tmp_path, blocker / "out")
    assert r.exit_code == 2 and "--out" in r.output
    assert "points in" not in r.output  # no work done


def test_check_file_refuses_a_dangling_link_and_checks_the_real_name(tmp_path):
    link = tmp_path / "x.csv"
    link.symlink_to(tmp_path / "nowhere")
    with pytest.raises(outfiles.OutputError, match="dangling symbolic link"):
        outfiles.check_file(link, False, "--out")
    (tmp_path / "r.mcap").write_text("old")
    with pytest.raises(outfiles.OutputError, match="r.mcap: the file exists"):
        outfiles.check_file(tmp_path / "r", False, "--out", suffix=".mcap")
    assert outfiles.check_file(tmp_path / "r", True, "--out", suffix=".mcap").name == "r.mcap"
    with pytest.raises(outfiles.OutputError, match="does not exist"):
        outfiles.check_file(tmp_path / "no" / "x.json", False, "--json")


def test_atomic_write_replaces_a_link(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("keep")
    link = tmp_path / "out.txt"
    link.symlink_to(victim)
    outfiles.write_text(link, "new")
    assert victim.read_text() == "keep" and link.read_text() == "new" and not link.is_symlink()


# ---- item 10: every command's outputs ---------------------------------------------------


@pytest.fixture
def a_run_log():
    from furuta_rt import config
    from furuta_rt.engine import experiment, logs

    cfg = config.load_config(FL_FAST, SHORT[1::2])
    res = experiment.free_run(cfg)
    w = logs.create_run(os.environ["LOGS_DIRECTORY"], cfg, logs.header(cfg))
    w.records(res.records)
    w.event("stop")
    w.close()
    return w.path


def invoke(*args: str):
    return CliRunner().invoke(main, list(args))


@pytest.mark.parametrize("fmt", ["mcap", "mat"])
def test_log_dump_checks_the_name_it_writes(a_run_log, tmp_path, fmt):
    (tmp_path / f"r.{fmt}").write_text("precious")
    r = invoke("log", "dump", "latest", "--format", fmt, "--out", str(tmp_path / "r"))
    assert r.exit_code == 2 and f"r.{fmt}: the file exists" in r.output
    assert (tmp_path / f"r.{fmt}").read_text() == "precious" and not (tmp_path / "r").exists()
    pytest.importorskip("scipy" if fmt == "mat" else "mcap")
    r = invoke("log", "dump", "latest", "--format", fmt, "--out", str(tmp_path / "new"))
    assert r.exit_code == 0, r.output
    assert (tmp_path / f"new.{fmt}").stat().st_size > 0 and not (tmp_path / "new").exists()


def test_log_dump_refuses_a_dangling_link_and_never_follows_one(a_run_log, tmp_path):
    link = tmp_path / "x.csv"
    link.symlink_to(tmp_path / "elsewhere.csv")
    r = invoke("log", "dump", "latest", "--out", str(link))
    assert r.exit_code == 2 and "dangling symbolic link" in r.output
    r = invoke("log", "dump", "latest", "--out", str(link), "--force")
    assert r.exit_code == 0, r.output
    assert not link.is_symlink() and not (tmp_path / "elsewhere.csv").exists()


def test_log_plot_and_compare_do_not_overwrite_without_force(a_run_log, tmp_path):
    pytest.importorskip("matplotlib")
    png = tmp_path / "p.png"
    png.write_text("precious")
    for cmd in (["plot", "latest"], ["compare", "latest", "latest"]):
        r = invoke("log", *cmd, "--out", str(png))
        assert r.exit_code == 2 and "--force" in r.output, (cmd, r.output)
        assert png.read_text() == "precious"
    r = invoke("log", "plot", "latest", "--out", str(png), "--force")
    assert r.exit_code == 0 and png.read_bytes()[:4] == b"\x89PNG"


def test_identify_checks_json_and_out_before_the_fit(tmp_path):
    """Before: a traceback after the fit (on hardware, after 40 s of
    excitation) for --json /nonexistent/x.json; --out overwritten silently."""
    base = ["identify", "--config", FL_FAST]
    r = invoke(*base, "--json", "/nonexistent/x.json")
    assert r.exit_code == 2 and "does not exist" in r.output
    assert "excitation run" not in r.output  # refused before any run
    keep = tmp_path / "model.yaml"
    keep.write_text("precious")
    r = invoke(*base, "--out", str(keep))
    assert r.exit_code == 2 and "--force" in r.output and keep.read_text() == "precious"
