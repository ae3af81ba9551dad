"""``furuta-rt scope``: the live, read-only web scope of a running daemon.

Registered in :mod:`furuta_rt.cli` with ``main.add_command(scope)``.
"""

from __future__ import annotations

import click

from furuta_rt.cli.common import LAYERED, LAYERED_HELP, load

__all__ = ["scope"]


@click.command("scope")
@click.option(
    "--config",
    "config_path",
    required=True,
    type=click.Path(dir_okay=False),
    help="The daemon's config (finds its log ring and control socket)." + LAYERED_HELP,
    **LAYERED,
)
@click.option(
    "--port",
    type=click.IntRange(0, 65535),
    default=8050,
    show_default=True,
    help="TCP port of the page (0: any free port, printed at startup).",
)
@click.option(
    "--bind",
    default="127.0.0.1",
    show_default=True,
    help="Address to listen on.  The default is loopback (this machine only); "
    "give another address (e.g. 0.0.0.0) only for a network you trust: the "
    "page is read-only, but anyone who reaches it sees the run.",
)
@click.option(
    "--rate",
    "rate_hz",
    type=click.FloatRange(1.0, 120.0),
    default=30.0,
    show_default=True,
    help="Display frames per second.",
)
@click.option(
    "--window",
    "window_s",
    type=click.FloatRange(1.0, 120.0),
    default=10.0,
    show_default=True,
    help="Seconds of history on the plots.",
)
def scope(config_path: str, port: int, bind: str, rate_hz: float, window_s: float) -> None:
    """Serve a live, read-only web scope of the running daemon.

    Scrolling plots of q1 and q_d1, q2, e1, τ, the velocity estimates, the
    loop's state, overruns and latency.

    It observes the daemon's log ring read-only, in its own process: it
    cannot arm, disarm or set anything, and a slow browser loses frames,
    never the loop."""

    cfg = load(config_path, full=False)
    try:
        from furuta_rt.scope import server
    except ImportError as e:
        raise click.ClickException(
            f"the scope needs the [scope] extra ({e.name} is missing): "
            "pip install 'furuta-rt[scope]'"
        ) from None
    try:
        server.serve(cfg, port, bind, rate_hz, window_s, lambda m: click.echo(m, err=False))
    except OSError as e:
        raise click.ClickException(f"cannot listen on {bind}:{port}: {e.strerror or e}") from None
