"""No allocation on the RT path: a malloc-counting shim preloaded into a C
test process that runs the loop for 20 000 free-run ticks and >= 10 000
ticks on the real-time thread, with the controller alone and with the
swing-up (its law, the catch, the controller, the let-down); the upright
loops engage through the hand-lifted catch's wait in the tick."""

from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest
from conftest import HERE, ROOT

from furuta_rt.core import lib

CSRC = ROOT / "csrc"


def build(tmp_path):
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc")
    if not cc:
        pytest.skip("no C compiler")
    shim = tmp_path / "malloc_count.so"
    probe = tmp_path / "alloc_probe"
    flags = ["-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-D_GNU_SOURCE"]
    subprocess.run(
        [
            cc,
            *flags,
            "-shared",
            "-fPIC",
            str(HERE / "c" / "malloc_count.c"),
            "-ldl",
            "-o",
            str(shim),
        ],
        check=True,
    )
    sources = sorted(str(p) for p in CSRC.glob("*.c"))
    subprocess.run(
        [
            cc,
            *flags,
            f"-I{CSRC}",
            str(HERE / "c" / "alloc_probe.c"),
            *sources,
            "-lm",
            "-lpthread",
            "-ldl",
            "-lrt",
            "-o",
            str(probe),
        ],
        check=True,
    )
    return shim, probe


@pytest.mark.parametrize("velocity", ["difference", "kalman"])
def test_tick_allocates_nothing(tmp_path, velocity):
    shim, probe = build(tmp_path)
    proc = subprocess.run(
        [str(probe), velocity],
        env={**os.environ, "LD_PRELOAD": str(shim)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["control_allocs"] >= 1  # the shim works
    assert out["freerun_ticks"] == 20000 and out["freerun_allocs"] == 0
    assert out["catch_window_ticks"] == 200  # it engaged through the tick's catch
    assert out["armpd_allocs"] == 0  # the arm PD on a multisine, pendulum hanging
    assert out["rt_ticks"] >= 10000 and out["rt_allocs"] == 0
    assert out["kalman"] == (velocity == "kalman")
    # the swing-up path: the law, the catch, the controller, the let-down
    want = lib.FR_RECF_SWINGUP | lib.FR_RECF_CAUGHT | lib.FR_RECF_LETDOWN | lib.FR_RECF_RESTED
    assert out["swing_up_flags"] & want == want, out["swing_up_flags"]
    assert out["swing_up_freerun_allocs"] == 0
    assert out["swing_up_rt_ticks"] >= 10000 and out["swing_up_rt_allocs"] == 0
