"""Configs mean what they say: YAML 1.2 numbers, bounded documents (an alias
bomb, deep nesting, a huge file), unreadable files as messages, errors that
say where a value came from, physical bounds, the reference inside the
limits, and the estimate `check` makes of a run's memory and work."""

from __future__ import annotations

import time

import pytest
from click.testing import CliRunner
from conftest import CONFIGS

from furuta_rt import config, core
from furuta_rt.cli import main
from furuta_rt.config import budget, yamlio
from furuta_rt.engine import checks
from furuta_rt.hw import backends
from furuta_rt.runtime import changes
from furuta_rt.runtime.errors import SupervisorError

FL_FAST = str(CONFIGS / "paper" / "fl-fast.yaml")


def alias_bomb(levels: int = 8) -> str:
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(levels):
        prev, name = chr(97 + i), chr(98 + i)
        lines.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    "text, value",
    [
        ("loop: {period_s: 1e-3}", 0.001),
        ("loop: {period_s: 1.0e-3}", 0.001),
        ("loop: {period_s: .001}", 0.001),
    ],
)
def test_exponents_are_numbers(text, value):
    assert config.load_config_text(text).loop.period_s == value


def test_set_takes_exponents_and_integral_floats_for_integers():
    cfg = config.load_config_text(
        "{}",
        [
            "loop.period_s=1e-3",
            "experiment.duration_s=1e2",
            "experiment.window_s=[1, 1e2]",
            "plant.counts_per_rev=1e3",
            "loop.ring_capacity=0x1000",
        ],
    )
    assert cfg.loop.period_s == 0.001 and cfg.experiment.duration_s == 100.0
    assert cfg.plant.counts_per_rev == 1000 and isinstance(cfg.plant.counts_per_rev, int)
    assert cfg.loop.ring_capacity == 4096


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("experiment: {duration_s: 1:30}", "base 60"),
        ("plant: {counts_per_rev: 010}", "leading zero"),
        ("plant: {counts_per_rev: 4_000}", "not a number in YAML 1.2"),
    ],
)
def test_yaml11_readings_are_never_silent(text, fragment):
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text(text)
    assert fragment in str(ei.value) and "line 1" in str(ei.value)


def test_octal_written_as_such_and_yes_is_not_a_boolean():
    assert config.load_config_text("plant: {counts_per_rev: 0o10}").plant.counts_per_rev == 8
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text("loop: {require_realtime: yes}")
    assert ei.value.path == "loop.require_realtime" and "YAML 1.2" in str(ei.value)


def test_an_alias_bomb_is_refused_at_once_in_a_file_and_a_set():
    bomb = alias_bomb()
    assert len(bomb) < 400
    t0 = time.monotonic()
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text(bomb)
    assert "alias" in str(ei.value)
    value = "{" + bomb.replace("\n", ", ") + "}"
    with pytest.raises(config.ConfigError):
        config.load_config_text("{}", ["controller.pid.k_pd=" + value])
    with pytest.raises(config.ConfigError):  # the daemon's `set` path
        changes.prepare(config.defaults(), ["controller.pid.k_pd=" + value], engaged=True)
    assert time.monotonic() - t0 < 5  # generous: a bound, not a benchmark


def test_deep_nesting_and_a_huge_file_are_refused(tmp_path):
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text("a: " + "[" * 5000 + "]" * 5000)
    assert "nested deeper" in str(ei.value)
    big = tmp_path / "big.yaml"
    big.write_text("experiment: {window_s: [" + "1, " * 3_000_000 + "1]}\n")
    with pytest.raises(config.ConfigError) as ei:
        config.load_config(big)
    assert "larger than" in str(ei.value)


@pytest.mark.parametrize(
    "data, fragment",
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00", "binary"),
        ("loop: {}\n".encode("utf-16"), "UTF-16"),
        (b"loop: {period_s: 0.001}\n# \xe9t\xe9\n", "not UTF-8"),
    ],
)
def test_unreadable_files_are_messages_with_exit_2(tmp_path, data, fragment):
    p = tmp_path / "c.yaml"
    p.write_bytes(data)
    with pytest.raises(config.ConfigError) as ei:
        config.load_config(p)
    assert fragment in str(ei.value)
    for cmd in (["check"], ["run", "--free-run"]):
        res = CliRunner().invoke(main, [*cmd, "--config", str(p)])
        assert res.exit_code == 2 and fragment in res.output, res.output
        assert not isinstance(res.exception, UnicodeError)


def test_a_syntax_error_gives_the_parsers_description_and_position():
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text("loop: {period_s: 0.001\nsafety: {}\n", source="c.yaml")
    msg = str(ei.value)
    assert msg.startswith("c.yaml: line") and "expected ',' or '}'" in msg


def test_errors_of_set_values_say_they_came_from_set():
    res = CliRunner().invoke(
        main, ["run", "--free-run", "--config", FL_FAST, "--set", "controller.fl.kp=abc"]
    )
    assert res.exit_code == 2
    assert "controller.fl.kp from --set" in res.output and "fl-fast.yaml" not in res.output
    res = CliRunner().invoke(main, ["check", "--config", FL_FAST, "--set", "controller.fl.kp=abc"])
    assert res.exit_code == 2 and "controller.fl.kp from --set" in res.output


def test_a_missing_file_hint_does_not_mention_set(tmp_path):
    res = CliRunner().invoke(main, ["run", "--config", str(tmp_path / "nope.yaml")])
    assert res.exit_code == 2
    assert "No such file" in res.output and "--set" not in res.output


def test_messages_show_values_bounded():
    e = config.ConfigError("x", list(range(100000)), "small")
    assert len(str(e)) < 200
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text("{}", ["controller." + "x" * 60000 + "=1"])
    assert len(str(ei.value)) < 1000
    assert len(yamlio.brief("a" * 10**6)) <= yamlio.BRIEF_CHARS


@pytest.mark.parametrize(
    "key, value",
    [
        ("controller.fl.kp", "1e300"),
        ("controller.fl.delta1", "1.0e+300"),
        ("safety.tau_max_nm", "1e300"),
        ("reference.amplitude_rad", "1e300"),
        ("controller.pid.k_pd", "[1e300, 1, 1, 1]"),
        ("model.theta1", "1e300"),
        ("plant.tau_max_nm", "1e300"),
        ("reference.offset_rad", "-1e300"),
    ],
)
def test_values_have_physical_bounds_in_files_and_set(key, value):
    with pytest.raises(config.ConfigError) as ei:
        config.load_config_text("{}", [f"{key}={value}"])
    assert ei.value.path == key and ("<=" in str(ei.value) or ">=" in str(ei.value))
    with pytest.raises((config.ConfigError, SupervisorError)):
        changes.prepare(config.load_config(FL_FAST), [f"{key}={value}"], engaged=True)


@pytest.mark.parametrize(
    "sets, path",
    [
        (["reference.amplitude_rad=100"], "reference.amplitude_rad"),
        (["reference.offset_rad=50"], "reference.offset_rad"),
        (["reference.amplitude_rad=5", "reference.offset_rad=1.5"], "reference.amplitude_rad"),
        (["reference.omega_rad_s=60"], "reference.omega_rad_s"),
        (["velocity.method=filtered", "velocity.cutoff_hz=600"], "velocity.cutoff_hz"),
    ],
)
def test_the_reference_must_fit_inside_the_limits(sets, path):
    cfg = config.load_config(FL_FAST, sets)
    errs = [f for f in checks.findings(cfg) if f.level == "error"]
    assert path in [f.path for f in errs]
    with pytest.raises(checks.ConfigErrors):  # and a runtime `set` is checked the same way
        changes.prepare(config.load_config(FL_FAST), sets, engaged=True)


def test_the_runtime_set_of_huge_torque_and_amplitude_is_refused():
    with pytest.raises(config.ConfigError):
        changes.prepare(
            config.load_config(FL_FAST),
            ["safety.tau_max_nm=1e300", "reference.amplitude_rad=1e300"],
            engaged=True,
        )


def test_the_record_size_of_the_estimate_is_the_cores():
    assert budget.RECORD_BYTES == core.records(0).dtype.itemsize


@pytest.mark.parametrize(
    "sets, path, level",
    [
        (
            ["experiment.duration_s=86400", "experiment.window_s=[1, 2]"],
            "experiment.duration_s",
            "error",
        ),
        (["loop.ring_capacity=16777216"], "loop.ring_capacity", "error"),
        (["plant.substeps=5000"], "plant.substeps", "error"),
        (
            ["experiment.duration_s=3000", "experiment.window_s=[1, 2]", "plant.substeps=100"],
            "experiment.duration_s",
            "warning",
        ),
    ],
)
def test_check_estimates_memory_and_work(sets, path, level):
    cfg = config.load_config(FL_FAST, sets)
    n = backends.plant_substeps(cfg)  # the sim backend's: plant.substeps
    found = [f for f in budget.findings(cfg, "check", n) if f.path == path]
    assert found and found[0].level == level
    if path == "experiment.duration_s":  # a daemon keeps no records and never free-runs
        assert not [f for f in budget.findings(cfg, "daemon", n) if f.path == path]
        assert [f.level for f in budget.findings(cfg, "free_run", n) if f.path == path][
            -1
        ] == "error"


def test_the_plant_step_bound_is_for_a_plant_in_the_tick():
    """The backend unit says how many plant steps its tick takes: none for a
    board (the simulated board's plant is not the loop's), so its
    plant.substeps is not bounded."""
    rig = config.load_config(CONFIGS / "rig" / "s626-simulated.yaml", ["plant.substeps=5000"])
    sim = config.load_config(FL_FAST, ["plant.substeps=5000"])
    assert backends.plant_substeps(sim) == 5000 and backends.plant_substeps(rig) == 0
    assert not [f for f in checks.findings(rig) if f.path == "plant.substeps"]
    assert [f for f in checks.findings(sim) if f.path == "plant.substeps"]


def test_check_json_has_the_estimate_and_a_free_run_past_it_is_refused():
    res = CliRunner().invoke(main, ["check", "--json", "--config", FL_FAST])
    import json

    est = json.loads(res.output)["estimate"]
    assert est["ticks"] == 15001 and est["record_bytes"] == 15001 * budget.RECORD_BYTES
    t0 = time.monotonic()
    res = CliRunner().invoke(
        main,
        [
            "run",
            "--free-run",
            "--config",
            FL_FAST,
            "--set",
            "experiment.duration_s=3000",
            "--set",
            "plant.substeps=100",
        ],
    )
    assert res.exit_code == 2 and "experiment.duration_s" in res.output
    assert time.monotonic() - t0 < 10
    res = CliRunner().invoke(
        main, ["run", "--free-run", "--config", FL_FAST, "--set", "experiment.duration_s=86400"]
    )
    assert res.exit_code == 2 and "MiB" in res.output


def test_the_documented_key_table_is_the_schemas():
    from conftest import ROOT

    from furuta_rt.config.reference import key_table

    text = (ROOT / "docs" / "configs.md").read_text()
    between = text.split("<!-- key-table:begin -->\n")[1].split("\n<!-- key-table:end -->")[0]
    assert between == key_table(), "regenerate the table: furuta_rt.config.reference.key_table()"


@pytest.mark.parametrize("sets", [["model.theta4=0.0185"], ["model.theta4=10", "model.theta3=10"]])
def test_check_of_a_singular_model_is_an_error_not_a_traceback(sets):
    res = CliRunner().invoke(
        main, ["check", "--config", FL_FAST, *[a for s in sets for a in ("--set", s)]]
    )
    assert res.exit_code == 2 and "model.theta4" in res.output, res.output
    assert (
        "not computed" in res.output
        and res.exception is None
        or isinstance(res.exception, SystemExit)
    )


def test_check_warns_when_the_rigs_device_is_missing_here(tmp_path):
    cfg = config.load_config(
        CONFIGS / "rig" / "s626-simulated.yaml",
        ["backend.s626.library=libcomedi.so.0", f"backend.s626.device={tmp_path / 'comedi0'}"],
    )
    warned = [f for f in checks.findings(cfg) if f.path == "backend.s626.device"]
    assert warned and warned[0].level == "warning" and "modprobe s626" in warned[0].allowed
    assert not [f for f in checks.findings(cfg, "run") if f.path == "backend.s626.device"]


def test_a_derived_config_is_a_replace_that_validates_again():
    base = config.load_config_text("controller: {kind: fl}\n")
    d = config.replace(base, {"controller.fl.kp": 3.0, "plant.counts_per_rev": 0})
    assert d.controller.fl.kp == 3.0 and d.plant.counts_per_rev == 0
    assert base.controller.fl.kp == 2.0  # the original is untouched
    with pytest.raises(config.ConfigError) as ei:
        config.replace(base, {"controller.fl.kp": -1.0}, "a test")
    assert ei.value.path == "controller.fl.kp" and "a test" in str(ei.value)
    with pytest.raises(config.ConfigError) as ei:
        config.replace(base, {"controller.fl.kpp": 1.0})
    assert ei.value.path == "controller.fl.kpp" and "did you mean" in str(ei.value)
