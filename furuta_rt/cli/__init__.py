"""The ``furuta-rt`` command line: click commands only (parse, call, print),
one module per command group; nothing below this package prints for the user.
"""

from __future__ import annotations

import click

from furuta_rt.cli import (
    check,
    commission,
    common,
    configcmd,
    control,
    design,
    designcmd,
    foxglove,
    isolatecmd,
    logs,
    run,
    scope,
    sweep,
    velocity,
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="furuta-rt")
def main() -> None:
    """furuta-rt: real-time arm trajectory tracking for a Furuta pendulum."""


for _cmd in (
    run.run,
    run.daemon,
    control.status,
    *control.SIMPLE,
    control.set_cmd,
    control.get_cmd,
    control.sim,
    configcmd.config_group,
    check.check,
    check.safe_off,
    check.hw,
    logs.log,
    design.design,
    design.report,
    commission.identify,
    velocity.velocity,
    scope.scope,
    foxglove.foxglove,
    sweep.sweep,
    sweep.tune,
    designcmd.model,
):
    main.add_command(_cmd)
check.hw.add_command(commission.calibrate)
check.hw.add_command(isolatecmd.isolate)
design.design.add_command(designcmd.design_lqr)


def entry() -> None:
    """The console script and `python -m furuta_rt`: the command as a process."""
    common.AS_COMMAND = True
    main()


if __name__ == "__main__":  # pragma: no cover
    entry()
