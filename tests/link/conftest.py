"""Fixtures of the serial-link tests: the emulated device (the firmware's
host port, built by make) behind a pseudo-terminal."""

from __future__ import annotations

from typing import Callable, Iterator, List

import pytest

from furuta_rt.hw import link


@pytest.fixture(scope="session")
def device_bin() -> str:
    return str(link.device_binary())


@pytest.fixture
def device(device_bin: str) -> Iterator[Callable[..., link.EmulatedDevice]]:
    made: List[link.EmulatedDevice] = []

    def make(*args: str) -> link.EmulatedDevice:
        d = link.EmulatedDevice(list(args))
        made.append(d)
        return d

    yield make
    for d in made:
        d.stop()
