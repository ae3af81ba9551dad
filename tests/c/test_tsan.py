"""ThreadSanitizer over the lock-free code: tests/c/tsan_harness.c, built with
-fsanitize=thread together with the real sources of csrc/, runs the log ring
(producer and drain, producer and observer), the seqlock over the published
stats and last record, the asynchronous backend's mailbox, the serial link's
receive queue and statistics (tests/c/tsan_link.c, on a pseudo-terminal),
and the loop on its real-time thread, each in its own
process, and must end with exit 0 and no ThreadSanitizer report.

Skipped, with the reason, where the C compiler cannot build a TSan program
or the kernel cannot run one (TSan's fixed shadow layout fails on kernels
with a large vm.mmap_rnd_bits; then the harness runs under `setarch -R`,
without address-space randomisation, if that works)."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
CSRC = ROOT / "csrc"
HARNESS = HERE / "tsan_harness.c"
LINK = HERE / "tsan_link.c"  # the "link" scenario
SCENARIOS = ["ring_spsc", "ring_observe", "seqlock", "rt_loop", "aio", "link"]
TSAN_OPTIONS = "halt_on_error=1 exitcode=66"
TSAN_FLAGS = ["-fsanitize=thread", "-O1", "-g"]

# two threads and an atomic: what TSan needs to start and to run a thread
PROBE = r"""
#include <pthread.h>
#include <stdatomic.h>
static _Atomic int x;
static void *f(void *a) { (void)a; atomic_store(&x, 1); return 0; }
int main(void)
{
    pthread_t t;
    if (pthread_create(&t, 0, f, 0) != 0)
        return 2;
    pthread_join(t, 0);
    return atomic_load(&x) == 1 ? 0 : 3;
}
"""


def _tsan_env(scenario: str = "") -> dict:
    # the link's threads also meet through the line's fd, which TSan would
    # take as an order (io_sync=1) and so hide a missing release in the queue
    extra = " io_sync=0" if scenario == "link" else ""
    return {**os.environ, "TSAN_OPTIONS": TSAN_OPTIONS + extra}


def _tail(text: str, n: int = 3) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    return " | ".join(lines[-n:]) if lines else "(no output)"


@pytest.fixture(scope="module")
def tsan(tmp_path_factory) -> tuple[str, list[str]]:
    """(the compiler, the command prefix that runs a TSan program here)."""
    cc = shutil.which(os.environ.get("CC", "cc"))
    if not cc:
        pytest.skip("no C compiler (cc)")
    tmp = tmp_path_factory.mktemp("tsan")
    exe = tmp / "probe"
    build = subprocess.run(
        [cc, "-std=c11", *TSAN_FLAGS, "-x", "c", "-", "-lpthread", "-o", str(exe)],
        input=PROBE,
        capture_output=True,
        text=True,
        timeout=120,
    )
    if build.returncode != 0:
        pytest.skip(f"{cc} cannot build with -fsanitize=thread: {_tail(build.stderr)}")
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60, env=_tsan_env())
    if run.returncode == 0:
        return cc, []
    why = f"a TSan program fails here (exit {run.returncode}: {_tail(run.stderr)})"
    setarch = shutil.which("setarch")
    if not setarch:
        pytest.skip(f"{why}; no setarch to retry without ASLR")
    prefix = [setarch, os.uname().machine, "-R"]
    retry = subprocess.run(
        [*prefix, str(exe)], capture_output=True, text=True, timeout=60, env=_tsan_env()
    )
    if retry.returncode != 0:
        pytest.skip(
            f"{why}; under setarch -R too (exit {retry.returncode}: "
            f"{_tail(retry.stderr)}); see vm.mmap_rnd_bits"
        )
    return cc, prefix


@pytest.fixture(scope="module")
def harness(tsan, tmp_path_factory) -> Path:
    cc, _ = tsan
    exe = tmp_path_factory.mktemp("tsan_harness") / "tsan_harness"
    sources = sorted(str(p) for p in CSRC.glob("*.c"))
    build = subprocess.run(
        [
            cc,
            "-std=c11",
            *TSAN_FLAGS,
            "-Wall",
            "-Wextra",
            "-D_GNU_SOURCE",
            f"-I{CSRC}",
            str(HARNESS),
            str(LINK),
            *sources,
            "-lm",
            "-lpthread",
            "-ldl",
            "-lrt",
            "-o",
            str(exe),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert build.returncode == 0, build.stderr
    return exe


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_lock_free_code_under_thread_sanitizer(tsan, harness, scenario):
    _, prefix = tsan
    proc = subprocess.run(
        [*prefix, str(harness), scenario],
        capture_output=True,
        text=True,
        timeout=600,
        env=_tsan_env(scenario),
    )
    assert "WARNING: ThreadSanitizer" not in proc.stderr, proc.stderr[-8000:]
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "tsan_harness: ok" in proc.stderr
