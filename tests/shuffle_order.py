"""Run the suite in a seeded shuffled order, so it shows it does not depend
on order (a test leaning on another's leftovers, or on freed memory that
happens to be intact: see tests/core/test_cffi_lifetimes.py).

Our own small hook rather than pytest-randomly: the modules are shuffled,
and inside each module its groups (a class, or the module's free tests),
and inside each group its tests, so module- and class-scoped fixtures are
still set up once.  The seed is printed in the header and again at the end
(``-q`` prints no header); ``--shuffle-seed N``
repeats an order, ``--shuffle-seed off`` keeps the file order.  Without the
option the seed is ``FURUTA_TEST_SEED`` when set, else a fresh one.
"""

from __future__ import annotations

import os
import random
from typing import Any, Dict, List, Optional, Sequence, Tuple, TypeVar

import pytest

T = TypeVar("T")
_KEY = pytest.StashKey[Optional[int]]()


def pytest_addoption(parser: Any) -> None:
    parser.addoption(
        "--shuffle-seed",
        default=None,
        help="seed of the shuffled test order (an integer), or 'off' for the file order",
    )


def seed_of(value: Optional[str], env: Optional[str]) -> Optional[int]:
    """The seed from the option, else the environment, else a fresh one;
    None for 'off'."""
    text = value if value is not None else env
    if text is None or text == "":
        return random.SystemRandom().randrange(1, 10**6)
    if text.strip().lower() == "off":
        return None
    try:
        return int(text)
    except ValueError:
        raise pytest.UsageError(
            f"--shuffle-seed / FURUTA_TEST_SEED: {text!r} is not an integer or 'off'"
        ) from None


def pytest_configure(config: Any) -> None:
    config.stash[_KEY] = seed_of(
        config.getoption("--shuffle-seed"), os.environ.get("FURUTA_TEST_SEED")
    )


def pytest_report_header(config: Any) -> str:
    seed = config.stash.get(_KEY, None)
    if seed is None:
        return "test order: file order (--shuffle-seed off)"
    return f"test order: shuffled, seed {seed} (repeat it with --shuffle-seed {seed})"


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: Any) -> None:
    """The seed again at the end: `pytest -q` (the README's command) prints
    no header, and a failure's order is what one wants to repeat."""
    terminalreporter.write_line(pytest_report_header(config))


def _groups(items: Sequence[T], key: Any) -> List[List[T]]:
    """Items in runs of equal key, first appearance first."""
    out: Dict[Any, List[T]] = {}
    for it in items:
        out.setdefault(key(it), []).append(it)
    return list(out.values())


def shuffled(items: Sequence[T], seed: int, module: Any, group: Any) -> List[T]:
    """The order for ``seed``: modules shuffled, their groups shuffled inside
    each module, the tests shuffled inside each group."""
    rnd = random.Random(seed)
    mods = _groups(items, module)
    rnd.shuffle(mods)
    order: List[T] = []
    for m in mods:
        groups = _groups(m, group)
        rnd.shuffle(groups)
        for g in groups:
            rnd.shuffle(g)
            order.extend(g)
    return order


def _module(item: Any) -> Tuple[str, ...]:
    return (str(getattr(item, "fspath", item.nodeid.split("::")[0])),)


def _group(item: Any) -> Any:
    cls = getattr(item, "cls", None)
    return None if cls is None else cls.__qualname__


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: Any, items: List[Any]) -> None:
    seed = config.stash.get(_KEY, None)
    if seed is not None:
        items[:] = shuffled(items, seed, _module, _group)
