"""`furuta-rt hw probe` on a serial-link config: the handshake's identity,
firmware and protocol versions, then the encoders (zero output, enable off).
With backend.link.emulated.enabled the emulated device is started for the
probe and stopped after it."""

from __future__ import annotations

from typing import Any, Callable, Dict

import click

from furuta_rt.core import CoreError
from furuta_rt.hw import link


def probe(
    cfg: Dict[str, Any], config_path: str, seconds: float, emit: Callable[[str], None]
) -> None:
    for f in link.findings(cfg):
        if f.level == "error":
            raise click.UsageError(f"config error: {f.as_error(config_path)}")
    try:
        link.probe(cfg, seconds, emit)
    except (CoreError, OSError, ValueError) as e:
        raise click.ClickException(str(e)) from None
