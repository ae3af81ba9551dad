"""A control character in a config (even in a comment) or a --set value is
a config error with its line and column, also over the socket (issue 21,
item 11): before, a yaml.reader.ReaderError traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import ROOT
from daemonhelp import Daemon, Notify, write_cfg

from furuta_rt import config


def test_a_control_character_in_a_comment_is_a_config_error(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("controller:\n  kind: fl  # \x1b[31m red\n")
    with pytest.raises(config.ConfigError) as e:
        config.load_config(p)
    assert "control character (U+001B)" in str(e.value) and "line 2" in str(e.value)


def test_a_control_character_in_a_set_value_is_exit_2():
    proc = subprocess.run(
        [sys.executable, "-m", "furuta_rt", "check", "--config", str(ROOT / "configs" / "paper" / "fl-fast.yaml"), "--set", "controller.kind=f\x07l"],
        capture_output=True, text=True, cwd=ROOT, timeout=60,
    )  # fmt: skip
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out
    assert "control character (U+0007)" in out and "Traceback" not in out


@pytest.mark.rt
def test_over_the_socket_the_reply_names_it(tmp_path):
    from furuta_rt.runtime import client

    d = Daemon(write_cfg(tmp_path), Notify(tmp_path))
    try:
        with pytest.raises(client.ClientError) as e:
            d.request("set", set=["controller.fl.kp=2\x07"])
        assert d.stop() == 0
    finally:
        d.kill()
    assert "control character (U+0007)" in str(e.value) and "ReaderError" not in str(e.value)
