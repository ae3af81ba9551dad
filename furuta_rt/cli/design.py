"""``furuta-rt design pid`` and ``furuta-rt report``: click commands only.

Registered in :mod:`furuta_rt.cli` with ``main.add_command(design)`` and
``main.add_command(report)``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, List, Optional, Sequence, Tuple

import click
import yaml

from furuta_rt import config as cfgmod
from furuta_rt import params
from furuta_rt.cli import logstudy
from furuta_rt.cli.common import LAYERED, LAYERED_HELP, output_dir, runtime_errors
from furuta_rt.config import layers
from furuta_rt.controllers import analysis
from furuta_rt.study import report as reportmod
from furuta_rt.study.report import swingup as swingup_report

__all__ = ["design", "report", "parse_poles", "PolesCommand"]


def _is_number(token: str) -> bool:
    try:
        complex(token)
    except ValueError:
        return False
    return True


def spread_poles(args: Sequence[str], opt: str = "--poles") -> List[str]:
    """``--poles -7 -5 -5+5j`` -> ``--poles=-7 --poles=-5 --poles=-5+5j``.

    Every token after ``--poles`` that Python's complex() reads is one pole,
    up to the first that it does not; so negative poles are not taken for
    options.  ``--poles=V`` is left as it is.
    """
    out: List[str] = []
    i = 0
    while i < len(args):
        tok = args[i]
        if tok == opt:
            j = i + 1
            while j < len(args) and _is_number(args[j]):
                out.append(f"{opt}={args[j]}")
                j += 1
            if j == i + 1:
                raise click.UsageError(
                    f"{opt} needs one or more poles, e.g. {opt} -7 -5 -5+5j -5-5j"
                )
            i = j
            continue
        if tok == "--":
            out.extend(args[i:])
            break
        out.append(tok)
        i += 1
    return out


class PolesCommand(click.Command):
    """A command whose ``--poles`` takes any number of values, negative ones included."""

    def parse_args(self, ctx: click.Context, args: List[str]) -> List[str]:
        try:
            spread = spread_poles(list(args))
        except click.UsageError as e:
            e.ctx = ctx
            raise
        return super().parse_args(ctx, spread)


def parse_poles(values: Sequence[str]) -> List[complex]:
    """Poles read with complex(); complex ones must come in conjugate pairs (else a usage error)."""

    poles: List[complex] = []
    for v in values:
        try:
            poles.append(complex(v.replace(" ", "")))
        except ValueError:
            raise click.BadParameter(
                f"{v!r} is not a number (write complex poles as -5+5j)", param_hint="--poles"
            ) from None
        if not (math.isfinite(poles[-1].real) and math.isfinite(poles[-1].imag)):
            raise click.BadParameter(f"{v!r} is not a finite pole", param_hint="--poles")
    try:
        analysis.check_conjugate_pairs(poles)
    except ValueError as e:
        raise click.BadParameter(str(e), param_hint="--poles") from None
    if len(poles) != 4:
        raise click.BadParameter(
            f"the error state x = [e1, e2, de1, de2] has 4 states: give 4 poles, got {len(poles)}",
            param_hint="--poles",
        )
    return poles


def _load_model(config_path: Optional[str], write_path: Optional[str]) -> Tuple[cfgmod.Config, str]:
    """The config whose model the gains are placed for: --config, else the --write file, else Table I."""
    path = config_path or (write_path if write_path and Path(write_path).exists() else None)
    try:
        if path:
            return layers.load(path), path
        return cfgmod.validate({}), "defaults (Table I)"
    except cfgmod.ConfigError as e:
        raise click.UsageError(f"config error: {e}") from None


def write_k_pd(path: str, k_pd: Sequence[float]) -> None:
    """Set controller.pid.k_pd in a YAML config, keeping the rest of its content.

    PyYAML does not keep comments or formatting: the file is rewritten from
    its parsed content (key order kept).  A missing file is created.  The
    result is validated before it is written.
    """
    p = Path(path)
    raw: Any = {}
    if p.exists():
        try:  # read as every config is (YAML 1.2, bounded), so 1e-3 stays a number
            raw = cfgmod.parse_document(cfgmod.read_text(p), str(p)) or {}
        except cfgmod.ConfigError as e:
            raise click.UsageError(f"--write {path}: {e}") from None
    if not isinstance(raw, dict):
        raise click.UsageError(f"--write {path}: the file is not a YAML mapping")
    ctrl = raw.setdefault("controller", {})
    if not isinstance(ctrl, dict):
        raise click.UsageError(f"--write {path}: 'controller' is not a mapping")
    pid = ctrl.setdefault("pid", {})
    if not isinstance(pid, dict):
        raise click.UsageError(f"--write {path}: 'controller.pid' is not a mapping")
    pid["k_pd"] = [float(f"{k:.6g}") for k in k_pd]
    try:
        cfgmod.validate(raw, source=str(p))
    except cfgmod.ConfigError as e:
        raise click.UsageError(f"config error after setting k_pd: {e}") from None
    p.write_text(yaml.safe_dump(raw, sort_keys=False, allow_unicode=True, default_flow_style=False))


def _fmt_pole(re_: float, im: float) -> str:
    if abs(im) < 1e-9 * max(1.0, abs(re_)):
        return f"{re_:.4g}"
    return f"{re_:.4g}{'+' if im > 0 else '-'}{abs(im):.4g}j"


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def design() -> None:
    """Controller design from the model: PID gains by pole placement.

    The gains of eqs. (49)-(51)."""


@design.command("pid", cls=PolesCommand)
@click.option(
    "--poles",
    "poles",
    multiple=True,
    required=True,
    metavar="P...",
    help="Closed-loop poles of (50), e.g. --poles -7 -5 -5+5j -5-5j (the paper's); "
    "complex ones in conjugate pairs, read with Python's complex().",
)
@click.option(
    "--friction",
    type=click.Choice(["none", "viscous", "full"]),
    default="viscous",
    show_default=True,
    help="Friction in the linearisation of (6) at x = 0: none; viscous θ6, θ7 (the "
    "paper's gains come closest with this); full: plus the Coulomb terms "
    "linearised, θ8 β, θ9 β.",
)
@click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False, exists=True),
    help="Take θ1..θ9 and β from this config (default: the --write file if it exists, "
    "else Table I)." + LAYERED_HELP,
    **LAYERED,
)
@click.option(
    "--json", "as_json", is_flag=True, help='Print {"K_PD": [kp1, kp2, kd1, kd2], ...} as JSON.'
)
@click.option(
    "--write",
    "write_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Put K_PD into this YAML config under controller.pid.k_pd (6 significant digits).  "
    "The rest of the file's content is kept, but PyYAML drops its comments and "
    "formatting.",
)
def pid(
    poles: Sequence[str],
    friction: str,
    config_path: Optional[str],
    as_json: bool,
    write_path: Optional[str],
) -> None:
    """PD gains K_PD of (49) placing the closed-loop poles.

    K_PD of tau = -K_PD x (49) such that eig(A_lin - B K_PD) = POLES (50)-(51)."""
    pl = parse_poles(poles)
    cfg, source = _load_model(config_path, write_path)
    th = params.theta(cfg)
    beta = float(cfg.model.beta)
    try:
        K = analysis.place_pid(pl, th, beta, friction)
    except ValueError as e:
        raise click.UsageError(str(e)) from None
    eig = analysis.closed_loop_eigenvalues(th, K, beta, friction)
    k = [float(v) for v in K]
    if write_path:
        write_k_pd(write_path, k)
    if as_json:
        click.echo(
            json.dumps(
                {"K_PD": k, "friction": friction, "poles": analysis.eig_pairs(eig), "model": source}
            )
        )
    else:
        click.echo(f"K_PD = [kp1, kp2, kd1, kd2] = [{', '.join(f'{v:.6g}' for v in k)}]")
        click.echo(
            f"  model: {source}; friction '{friction}': {analysis.LIN_FRICTION_TERMS[friction]}"
        )
        click.echo(
            "  poles of A_lin - B K_PD: "
            + ", ".join(_fmt_pole(a, b) for a, b in analysis.eig_pairs(eig))
        )
    if write_path:
        click.echo(f"wrote controller.pid.k_pd to {write_path}", err=as_json)


@click.command("report")
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="Directory for table2/table3 (.md, .json), analysis.json, fig4..fig9.png, report.md.",
)
@click.option(
    "--duration",
    "duration_s",
    type=click.FloatRange(min=0, min_open=True),
    default=None,
    help="Run length, s (default: the paper's 15 s).  Shorter runs keep each window's "
    "length but end it at the duration, so their numbers are not the paper's.",
)
@click.option(
    "--config",
    "config_paths",
    multiple=True,
    type=click.Path(dir_okay=False),
    help="Your own experiment (repeatable): run it free on the simulated rig and put "
    "it in the tables and figures instead of the paper's six.",
)
@click.option(
    "--from-logs",
    "log_runs",
    multiple=True,
    metavar="RUN",
    help="Your own run log (repeatable; a name from `log ls`, `latest` or a path): "
    "its engagements go into the tables and figures.",
)
@click.option(
    "--log-config",
    "log_config",
    type=click.Path(dir_okay=False),
    default=None,
    help="With --from-logs: the config whose log directory to look in.",
)
@click.option(
    "--swing-up",
    "swing_up",
    is_flag=True,
    help="Also one swing-up-and-track run from hanging: swingup.png, swingup.json.",
)
@click.option(
    "--force",
    is_flag=True,
    help="Write into an --out directory that holds files (those of the same names are replaced).",
)
def report(
    out_dir: str,
    duration_s: Optional[float],
    config_paths: Sequence[str] = (),
    log_runs: Sequence[str] = (),
    log_config: Optional[str] = None,
    swing_up: bool = False,
    force: bool = False,
) -> None:
    """Write the paper's tables and figures: its six runs, or yours.

    Runs the paper's six experiments on the simulated rig and writes the
    report (or, with --config / --from-logs, the paper's tables and figures
    for your own experiments)."""
    if config_paths or log_runs:
        output_dir(out_dir, force, "--out")  # before any run is read
        if duration_s is not None:
            raise click.UsageError(
                "--duration shortens the paper's six runs; for your own, set "
                "experiment.duration_s and window_s in their configs"
            )
        logstudy.report_own(out_dir, config_paths, log_runs, log_config)
        return
    output_dir(out_dir, force, "--out")  # before the six runs
    with runtime_errors("report --out"):
        paths = reportmod.write_report(out_dir, duration_s=duration_s)
    if swing_up and reportmod._have_matplotlib():
        fig = swingup_report.write_figure(out_dir)
        paths.update({k: v for k, v in fig.items() if k != "summary"})
    for path in paths.values():
        click.echo(str(path))
    if not any(n.endswith(".png") for n in paths):
        click.echo(
            "figures skipped: matplotlib is not installed (pip install 'furuta-rt[plot]')", err=True
        )
