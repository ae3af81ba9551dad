"""``furuta-rt foxglove``: the running daemon's ring, live in Foxglove.

Registered in :mod:`furuta_rt.cli` with ``main.add_command(foxglove)``.
"""

from __future__ import annotations

import signal
from typing import Any

import click

from furuta_rt.cli.common import load

__all__ = ["foxglove"]


@click.command("foxglove")
@click.option(
    "--config",
    "config_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="The daemon's config (finds its log ring).",
)
@click.option(
    "--port",
    type=click.IntRange(0, 65535),
    default=8765,
    show_default=True,
    help="TCP port of the WebSocket server (0: any free port, printed at startup).",
)
@click.option(
    "--bind",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on.  The default is loopback (this machine only); "
    "give another (e.g. 0.0.0.0) only for a network you trust: the stream is "
    "read-only, but anyone who reaches it sees the run.",
)
def foxglove(config_path: str, port: int, bind: str) -> None:
    """Serve the running daemon's records live to Foxglove (read-only).

    The channels and schemas are the MCAP export's (/arm, /pendulum,
    /torque, /loop, /events), so docs/foxglove-layout.json works live and on
    `log dump --format mcap` files.  In Foxglove: Open connection, Foxglove
    WebSocket, ws://127.0.0.1:8765.  The ring is observed read-only in this
    process: the daemon, its log and its loop are untouched.  Stops on
    SIGINT or SIGTERM."""
    cfg = load(config_path, full=False)
    from furuta_rt.runtime import foxglove_live

    try:
        live = foxglove_live.LiveStream(
            cfg, host=bind, port=port, warn=lambda m: click.echo(m, err=True)
        )
    except foxglove_live.FoxgloveError as e:
        raise click.ClickException(str(e)) from None
    stopping = []

    def _stop(*_: Any) -> None:
        stopping.append(1)

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    click.echo(
        f"furuta-rt foxglove: ws://{bind}:{live.port} (Foxglove: Open connection, "
        f"Foxglove WebSocket), ring {live.ring_name}, read-only",
        err=False,
    )
    try:
        live.serve(stop=lambda: bool(stopping))
    finally:
        live.close()
    click.echo(
        f"furuta-rt foxglove: stopped; {live.sent} records published, "
        f"{live.lost} overwritten before they could be read"
    )
