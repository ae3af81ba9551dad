"""cffi lifetimes: an item ``out[i]`` of an ``ffi.new`` array does not keep
the array alive.  What the package hands out must outlive its owner, and the
suite runs in a shuffled order (tests/shuffle_order.py) so a test cannot lean
on freed memory that another order leaves intact."""

from __future__ import annotations

import gc
import subprocess
import sys

from conftest import CONFIGS, ROOT, cli_env
from shuffle_order import seed_of, shuffled

from furuta_rt import config, core, params
from furuta_rt.core import ffi

FIELDS = ("status", "state", "trip_cause", "ticks", "mav_e", "rms_e", "rms_tau", "iae", "ise")


def _cfgs() -> list:
    """Three different 1 s experiments (so each result has its own figures)."""
    return [
        config.load_config(
            CONFIGS / "paper" / f"{kind}-fast.yaml",
            ["experiment.duration_s=1", "experiment.window_s=[0.5, 1.0]"],
        )
        for kind in ("fl", "pid", "ot")
    ]


def _figures(r) -> tuple:
    return tuple(getattr(r, f) for f in FIELDS)


def _churn(nbytes: int) -> list:
    """Free and allocate blocks of the array's size, filled with 0xA5: the
    allocator hands the freed block of a dropped array to one of them."""
    keep = []
    for _ in range(64):
        b = ffi.new("unsigned char[]", nbytes)
        ffi.memmove(b, b"\xa5" * nbytes, nbytes)
        keep.append(b)
        junk = ffi.new("fr_batch_result[]", nbytes // ffi.sizeof("fr_batch_result"))
        ffi.memmove(junk, b"\xa5" * nbytes, nbytes)
        keep.append(junk)
    return keep


def test_batch_results_outlive_the_call_and_its_array():
    """The sweep test's old helper kept ``out[i]`` after returning: the items
    read freed memory once anything allocated (a mixed batch's MAV{e} read
    0.0).  Items taken from batch_run's results stay right after the results
    and everything else of the call are dropped and the memory is reused."""
    cfgs = _cfgs()
    exps = ffi.new("fr_batch_exp[]", len(cfgs))
    for i, c in enumerate(cfgs):
        params.batch_exp(exps[i], c)
    res, _ = core.batch_run(exps, len(cfgs), 2)
    items = [res[i] for i in range(len(cfgs))]
    want = [_figures(r) for r in items]
    assert len({w[4] for w in want}) == 3  # three different MAV{e}
    del res, exps
    gc.collect()
    keep = _churn(len(cfgs) * ffi.sizeof("fr_batch_result"))
    assert [_figures(r) for r in items] == want
    del keep


def test_batch_results_index_like_a_sequence():
    cfgs = _cfgs()[:2]
    exps = ffi.new("fr_batch_exp[]", 2)
    for i, c in enumerate(cfgs):
        params.batch_exp(exps[i], c)
    res, _ = core.batch_run(exps, 2, 1)
    assert len(res) == 2
    assert _figures(res[-1]) == _figures(res[1])
    assert [_figures(r) for r in res[0:2]] == [_figures(r) for r in res]
    try:
        res[2]
    except IndexError as e:
        assert "2 of 2" in str(e)
    else:
        raise AssertionError("res[2] of 2 results did not raise")


# ---- the shuffled order -------------------------------------------------------


def test_shuffle_is_a_seeded_permutation_keeping_modules_and_classes_together():
    items = [(m, c, t) for m in "abcd" for c in ("", "K", "L") for t in range(5)]

    def mod(i):
        return i[0]

    def grp(i):
        return i[1]

    one = shuffled(items, 7, mod, grp)
    assert sorted(one) == sorted(items)
    assert one == shuffled(items, 7, mod, grp)  # a seed repeats its order
    assert one != items and one != shuffled(items, 8, mod, grp)
    # each module, and each class inside it, is one contiguous run
    runs = [
        k
        for j, k in enumerate((i[0], i[1]) for i in one)
        if j == 0 or k != (one[j - 1][0], one[j - 1][1])
    ]
    assert len(runs) == len(set(runs))
    mods = [k for j, k in enumerate(i[0] for i in one) if j == 0 or k != one[j - 1][0]]
    assert len(mods) == len(set(mods))


def test_shuffle_seed_from_option_then_environment():
    assert seed_of("12", "99") == 12
    assert seed_of(None, "99") == 99
    assert seed_of("off", "99") is None
    assert isinstance(seed_of(None, None), int)


def test_the_suite_command_shuffles_and_prints_its_seed():
    """The README's command (`python -m pytest -q`, what .ci/run runs) takes
    the shuffle from the pytest config: no option needed, the seed is shown."""
    target = "tests/core/test_cffi_lifetimes.py"

    def order(seed: str) -> tuple:
        p = subprocess.run(
            [
                sys.executable,
                "-m",
                "pytest",
                "--collect-only",
                "-q",
                target,
                "--shuffle-seed",
                seed,
            ],
            cwd=ROOT,
            env=cli_env(),
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert p.returncode == 0, p.stdout + p.stderr
        return tuple(ln for ln in p.stdout.splitlines() if "::" in ln)

    assert order("1") == order("1")
    assert len({order(s) for s in ("1", "2", "3", "4")}) > 1
    p = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", target],
        cwd=ROOT,
        env={**cli_env(), "FURUTA_TEST_SEED": "4242"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "test order: shuffled, seed 4242 (repeat it with --shuffle-seed 4242)" in p.stdout
    p = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", f"{target}::test_shuffle_seed_from_option_then_environment"],
        cwd=ROOT, env={**cli_env(), "FURUTA_TEST_SEED": "77"}, capture_output=True, text=True,
        timeout=120,
    )  # fmt: skip
    assert p.returncode == 0 and "test order: shuffled, seed 77" in p.stdout, p.stdout
