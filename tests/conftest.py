"""Shared helpers: the C core through cffi, the numpy reference beside it."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))  # npref

# the suite runs in a seeded shuffled order (the seed is in the header)
from shuffle_order import (  # noqa: E402,F401
    pytest_addoption,
    pytest_collection_modifyitems,
    pytest_configure,
    pytest_report_header,
    pytest_terminal_summary,
)

CONFIGS = ROOT / "configs"


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20161)


def rel_close(a, b, rtol: float = 1e-12, atol_scale: float = 1e-12) -> bool:
    """|a - b| <= rtol * max(|a|, |b|, atol_scale)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.maximum(np.maximum(np.abs(a), np.abs(b)), atol_scale)
    return bool(np.all(np.abs(a - b) <= rtol * scale))


def cli_env() -> dict:
    env = dict(os.environ)
    env.setdefault("PYTHONPATH", "")
    return env


@pytest.fixture(autouse=True)
def isolated_dirs(tmp_path_factory, monkeypatch):
    """Every test gets its own runtime and log directory (as systemd would set
    them), so no test touches ~/.local/state or another test's socket."""
    base = tmp_path_factory.mktemp("dirs")
    monkeypatch.setenv("RUNTIME_DIRECTORY", str(base / "run"))
    monkeypatch.setenv("LOGS_DIRECTORY", str(base / "logs"))
    # the simulated Sensoray board's state file (not /dev/shm's shared one)
    monkeypatch.setenv("FURUTA_SIMBOARD_STATE", str(base / "simboard"))
    return base


# ---- the serial link's emulated device (tests/link) -----------------------
# here, not in a tests/link/conftest.py: the test modules import this one as
# `conftest`, and a second module of that name would shadow it


@pytest.fixture(scope="session")
def device_bin() -> str:
    """The firmware's host port, built by make when missing or stale."""
    from furuta_rt.hw import link

    return str(link.device_binary())


@pytest.fixture
def device(device_bin: str):
    """A factory of emulated devices behind pseudo-terminals, each stopped
    after the test."""
    from furuta_rt.hw import link

    made = []

    def make(*args: str) -> link.EmulatedDevice:
        d = link.EmulatedDevice(list(args))
        made.append(d)
        return d

    yield make
    for d in made:
        d.stop()
