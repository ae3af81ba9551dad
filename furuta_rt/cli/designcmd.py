"""``furuta-rt model linearize`` and ``furuta-rt design lqr``: click commands
only (the design is the lqr unit's, :mod:`furuta_rt.controllers.lqr`; the
linearisation :mod:`furuta_rt.controllers.linearize`).  Registered in
:mod:`furuta_rt.cli`: ``model`` as a group of its own, ``lqr`` under the
``design`` group of :mod:`furuta_rt.cli.design` (beside ``design pid``)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Dict, Optional, Sequence

import click
import numpy as np
import yaml

from furuta_rt import config as cfgmod
from furuta_rt import params
from furuta_rt.cli.common import (
    config_option,
    force_option,
    json_safe,
    load,
    output_path,
    set_option,
)
from furuta_rt.config.types import Config
from furuta_rt.controllers import linearize as lin
from furuta_rt.controllers import lqr
from furuta_rt.engine import experiment

FORMATS = ("json", "mat", "python-control")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
def model() -> None:
    """The controllers' model: its linearisation, exported."""


def _python_control_text(L: lin.Linearization) -> str:
    def arr(a: np.ndarray) -> str:
        return "np.array(" + repr(a.tolist()) + ")"

    return (
        '"""The linearisation of furuta-rt (`furuta-rt model linearize`), as\n'
        "python-control state-space objects: sys_c (continuous) and sys_d (ZOH at\n"
        f"period_s).  State (q1, q2, dq1, dq2) in rad, rad/s; input tau in N*m;\n"
        f"operating point {L.at}, friction {L.friction}.  Load with\n"
        'runpy.run_path(this_file)[\'sys_d\']."""\n\n'
        "import control\nimport numpy as np\n\n"
        f"A = {arr(L.A)}\nB = {arr(L.B)}\nAd = {arr(L.Ad)}\nBd = {arr(L.Bd)}\n"
        f"x0 = {arr(L.x0)}\nperiod_s = {L.period_s!r}\ntheta = {list(L.theta)!r}\n"
        "C = np.eye(4)\nD = np.zeros((4, 1))\n"
        "sys_c = control.ss(A, B, C, D)\n"
        "sys_d = control.ss(Ad, Bd, C, D, period_s)\n"
    )


def write_linearization(L: lin.Linearization, fmt: str, out: Path) -> None:
    if fmt == "json":
        out.write_text(json.dumps(L.as_dict(), indent=2) + "\n")
    elif fmt == "mat":
        try:
            import scipy.io
        except ImportError:
            raise click.UsageError(
                "--format mat needs scipy: pip install 'furuta-rt[design]'"
            ) from None
        d = L.as_dict()
        scipy.io.savemat(
            str(out),
            {
                "A": L.A,
                "B": L.B,
                "Ad": L.Ad,
                "Bd": L.Bd,
                "x0": L.x0,
                "period_s": L.period_s,
                "theta": np.array(L.theta),
                "at": L.at,
                "friction": L.friction,
                "units": json.dumps(d["units"]),
            },
        )
    else:
        out.write_text(_python_control_text(L))


@model.command("linearize")
@config_option
@set_option
@click.option(
    "--at",
    type=click.Choice(sorted(lin.OPERATING_POINTS)),
    default="upright",
    show_default=True,
    help="The equilibrium: pendulum upright (q2 = 0) or hanging (pi).",
)
@click.option(
    "--friction",
    type=click.Choice(list(lin.FRICTION)),
    default="viscous",
    show_default=True,
    help="The friction terms linearised.",
)
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="json", show_default=True)
@click.option(
    "--out", "out_path", required=True, type=click.Path(dir_okay=False), help="The file to write."
)
@force_option
def linearize(
    config_path: str,
    sets: Sequence[str],
    at: str,
    friction: str,
    fmt: str,
    out_path: str,
    force: bool,
) -> None:
    """Continuous A, B and their ZOH discretisation at loop.period_s.

    State (q1, q2, dq1, dq2) in rad and rad/s, input tau in N*m; A, B from
    the analytic Jacobian, checked against central differences of the C model."""
    cfg = load(config_path, sets, full=False)
    out = output_path(out_path, force, "--out")
    assert out is not None
    try:
        L = lin.linearize(
            params.theta(cfg),
            float(cfg.model.beta),
            float(cfg.loop.period_s),
            at,
            friction,
        )
    except ValueError as e:
        raise click.ClickException(str(e)) from None
    write_linearization(L, fmt, out)
    click.echo(f"wrote the linearisation at {at} ({fmt}) to {out}")


def _floats(text: str, opt: str) -> list:
    try:
        v = yaml.safe_load(text)
    except yaml.YAMLError:
        v = None
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v]
    if not isinstance(v, list) or not all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
    ):
        raise click.UsageError(f"{opt} {text!r}: give a list of numbers, e.g. [20, 60, 1, 1]")
    return [float(x) for x in v]


def expected_rms_torque(cfg: Config) -> Dict[str, Any]:
    """The configured experiment free-run on the nominal model (the plant's
    model set to the controllers' model): rms_tau, rms_e and the peak torque
    over experiment.window_s."""
    nominal = cfgmod.replace(
        cfg, {f"plant.model.{k}": None for k in cfg.plant.model.to_dict()}, "the nominal model"
    )
    r = experiment.free_run(nominal)
    s = experiment.summary(r)
    return {
        "rms_tau_nm": s["rms_tau"],
        "rms_e_rad": s["rms_e"],
        "peak_tau_nm": float(np.nanmax(np.abs(r.records["tau"]))),
        "state": s["state"],
        "window_s": list(cfg.experiment.window_s),
    }


def _pole_rows(d: lqr.Design) -> list:
    T = d.lin.period_s
    rows = []
    for z in sorted(d.poles, key=lambda z: (abs(z), z.imag)):
        s = np.log(complex(z)) / T
        rows.append({"z": [float(z.real), float(z.imag)], "s": [float(s.real), float(s.imag)]})
    return rows


@click.command("lqr")
@config_option
@set_option
@click.option(
    "--q",
    "q_text",
    default=None,
    help="Q: 4 diagonal values or 16, e.g. '[20, 60, 1, 1]' (default: controller.lqr.q).",
)
@click.option(
    "--r", "r_value", type=float, default=None, help="R, 1/(N*m)^2 (default: controller.lqr.r)."
)
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the gains as a config fragment (controller.kind: lqr and its section).",
)
@click.option(
    "--json",
    "json_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write K, the discrete poles, the margins and the expected RMS torque as JSON.",
)
@click.option(
    "--no-sim", is_flag=True, help="Skip the free-run that gives the expected RMS torque."
)
@force_option
def design_lqr(
    config_path: str,
    sets: Sequence[str],
    q_text: Optional[str],
    r_value: Optional[float],
    out_path: Optional[str],
    json_path: Optional[str],
    no_sim: bool,
    force: bool,
) -> None:
    """Discrete LQR from the model: K, poles, margins, RMS torque.

    The expected RMS torque is the configured experiment (the paper's
    trajectory in configs/paper/*) free-run with this K on the nominal model."""
    extra = ["controller.kind=lqr"]
    if q_text is not None:
        extra.append(f"controller.lqr.q={json.dumps(_floats(q_text, '--q'))}")
    if r_value is not None:
        extra.append(f"controller.lqr.r={r_value!r}")
    out = output_path(out_path, force, "--out")
    jout = output_path(json_path, force, "--json")
    cfg = load(config_path, [*sets, *extra])  # bad Q/R: a config error naming the key
    d = lqr.design_of(cfg.controller.lqr, lqr.model_of(cfg, params.theta(cfg)))
    mg = lqr.margins(d)
    res: Dict[str, Any] = {
        "K": d.K.reshape(-1).tolist(),
        "poles": [[float(z.real), float(z.imag)] for z in d.poles],
        "poles_detail": _pole_rows(d),
        "q": cfg.controller.lqr.q,
        "r": cfg.controller.lqr.r,
        "period_s": d.lin.period_s,
        "margins": mg,
        "feedforward": {
            "kind": cfg.controller.lqr.feedforward,
            "ff": list(d.ff),
            "xr": list(d.xr),
        },
    }
    if not no_sim:
        res["expected"] = expected_rms_torque(cfg)
    click.echo("K = [" + ", ".join(f"{k:.6g}" for k in res["K"]) + "]  (u = -K (x - x_ref) + u_ff)")
    click.echo("poles (discrete z, continuous equivalent s = ln z / T):")
    for p in res["poles_detail"]:
        click.echo(f"  z = {complex(*p['z']):.6f}   s = {complex(*p['s']):.3f}")
    pm = mg["phase_margin_deg"]
    click.echo(
        f"margins at the input: min |1 + L| = {mg['return_difference_min']:.4f} at "
        f"{mg['at_rad_s']:.3g} rad/s; gain within [{mg['disk_gain_margin'][0]:.3f}, "
        f"{mg['disk_gain_margin'][1]:.3f}], phase {mg['disk_phase_margin_deg']:.1f} deg (disk); "
        f"crossover phase margin {'n/a' if pm is None else f'{pm:.1f} deg'}"
    )
    if "expected" in res:
        e = res["expected"]
        click.echo(
            f"expected on the configured trajectory (nominal model, window {e['window_s']}): "
            f"rms tau {e['rms_tau_nm']:.4g} N*m, peak {e['peak_tau_nm']:.4g} N*m, "
            f"rms e1 {e['rms_e_rad']:.4g} rad ({e['state']})"
        )
    if out is not None:
        s = cfg.controller.lqr
        frag = {
            "controller": {
                "kind": "lqr",
                "lqr": {
                    "q": list(s.q),
                    "r": s.r,
                    "friction": s.friction,
                    "feedforward": s.feedforward,
                },
            }
        }
        head = (
            "# furuta-rt design lqr: K = ["
            + ", ".join(f"{k:.6g}" for k in res["K"])
            + "] (recomputed from q and r at configuration)\n# discrete poles |z| <= "
            + f"{max(math.hypot(*p) for p in res['poles']):.6f}\n"
        )
        out.write_text(head + yaml.safe_dump(frag, sort_keys=False))
        click.echo(f"wrote {out}")
    if jout is not None:
        jout.write_text(json.dumps(json_safe(res), indent=2) + "\n")
        click.echo(f"wrote {jout}")
