"""Helpers of the scope, export and log-study tests: the daemon of
tests/daemonhelp.py, and the scope in a subprocess."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import List, Optional

import daemonhelp
from conftest import ROOT
from daemonhelp import BASE, Notify, cli, latest_log, write_cfg  # noqa: F401


class Daemon(daemonhelp.Daemon):
    """daemonhelp's daemon with its own NOTIFY_SOCKET in tmp_path."""

    def __init__(self, cfg_path: Path, tmp_path: Path) -> None:
        super().__init__(cfg_path, Notify(tmp_path))


def start_scope(cfg_path: str, extra: Optional[List[str]] = None) -> tuple:
    """The scope process on a free port; returns (process, url, startup line)."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "furuta_rt",
            "scope",
            "--config",
            cfg_path,
            "--port",
            "0",
            *(extra or []),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if "http://" not in line:
        proc.kill()
        raise AssertionError(f"scope did not start: {line!r} {proc.communicate()[1]}")
    url = line.split("http://", 1)[1].split()[0]
    return proc, "http://" + url.rstrip("/"), line
