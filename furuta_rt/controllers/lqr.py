"""The ``lqr`` controller kind: the discrete LQR of the linearisation at upright, K of u = -K (x - x_ref)
+ u_ff, from the discrete algebraic Riccati equation

    P = Ad' P Ad - Ad' P Bd (R + Bd' P Bd)^-1 Bd' P Ad + Q,
    K = (R + Bd' P Bd)^-1 Bd' P Ad,

solved by the structure-preserving doubling algorithm (`controllers.riccati`; Chu, Fan, Lin and
Wang, "Structure-preserving algorithms for periodic discrete-time algebraic
Riccati equations", Int. J. Control 77, 2004; quadratic convergence, no
inverse of Ad needed), in numpy, so that configuring the law needs no scipy.
The tests hold its closed-loop eigenvalues against python-control's dlqr.

Q: 4 diagonal values or 16 (a 4x4, row-major), in the state order (q1, q2,
dq1, dq2): 1/rad^2 and s^2/rad^2; R in 1/(N*m)^2.

The reference's feedforward (``feedforward``):

* ``arm``: the torque that drives the arm along q_d1 with the pendulum
  upright, the first row of eq. (1) at q2 = dq2 = ddq2 = 0: u_ff = theta1
  ddq_d1 + theta6 dq_d1 + theta8 tanh(beta dq_d1), x_ref = (q_d1, 0, dq_d1,
  0).  That reference is not a motion of the plant (the arm cannot
  accelerate with the pendulum held upright), so the feedback fights it.
* ``sine``: the motion of the linearised plant whose arm follows the sine
  q_d1 = offset + A sin(w t) exactly (stable inversion at w =
  reference.omega_rad_s): the pendulum's second row, theta3 ddq1 + theta4
  ddq2 = theta5 q2 (theta7 neglected), gives the periodic lean q2_ref =
  a ddq_d1 with a = theta3 / (theta4 w^2 + theta5), so dq2_ref = -a w^2
  dq_d1, and the first row u_ff = (theta1 - theta3 a w^2) ddq_d1 + theta6
  dq_d1 + theta8 tanh(beta dq_d1).  Exact for the paper's trajectories;
  for a constant reference it is the same as ``arm`` (both vanish at rest).
* ``none``: u = -K (x_ref - x) with x_ref = (q_d1, 0, dq_d1, 0).

The design runs in :func:`fill`, at configuration and again at every runtime
`set` (the house rebuilds the parameters), never in the tick; the law is
csrc/ctrl_lqr.c.  With ``velocity.method: kalman`` the loop is an LQG.  The
`check` output and the config errors (Q, R, the model's stabilisability) are
:func:`checks` and :func:`findings`; the margins of `design lqr` are
:func:`margins`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Dict, List, Sequence, Tuple, Union

import numpy as np

from furuta_rt.controllers import linearize as lin
from furuta_rt.controllers import riccati
from furuta_rt.controllers.base import ControllerKind, Issue, Key, Model, never
from furuta_rt.core import lib

if TYPE_CHECKING:
    from furuta_rt.config.types import Config, ControllerLqr, ControllerMpc

Array = np.ndarray

FEEDFORWARD = {
    "sine": "the linearised plant's motion that follows the sine reference exactly (stable "
    "inversion at reference.omega_rad_s)",
    "arm": "theta1 ddq_d1 + theta6 dq_d1 + theta8 tanh(beta dq_d1): the arm's inverse dynamics "
    "with the pendulum upright",
    "none": "no feedforward: u = -K (x - x_ref), x_ref = (q_d1, 0, dq_d1, 0)",
}


class DesignError(ValueError):
    """A design that cannot be made; ``path`` names the config key to fix."""

    def __init__(self, path: str, value: Any, allowed: str) -> None:
        self.path, self.value, self.allowed = path, value, allowed
        super().__init__(f"{path}: got {value!r}; allowed: {allowed}")


def weight_matrix(values: Sequence[float], path: str) -> Array:
    """Q from its config form: 4 diagonal values or 16 (4x4 row-major);
    DesignError unless finite, symmetric and positive semi-definite."""
    v = np.asarray([float(x) for x in values], dtype=float)
    if v.size == 4:
        Q = np.diag(v)
    elif v.size == 16:
        Q = v.reshape(4, 4)
    else:
        raise DesignError(
            path,
            list(values),
            "4 diagonal values or 16 (a 4x4 matrix, row-major) in the state order "
            "(q1, q2, dq1, dq2)",
        )
    if not np.all(np.isfinite(Q)):
        raise DesignError(path, list(values), "finite numbers")
    if not np.allclose(Q, Q.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(Q).max()))):
        raise DesignError(path, list(values), "a symmetric matrix (Q = Q^T)")
    ev = np.linalg.eigvalsh(Q)
    if ev.min() < -1e-12 * max(1.0, float(np.abs(ev).max())):
        raise DesignError(
            path,
            list(values),
            f"a positive semi-definite matrix (its smallest eigenvalue is {ev.min():.4g})",
        )
    return Q


def dare(A: Array, B: Array, Q: Array, R: Array) -> Array:
    """The stabilising solution P of the DARE (`controllers.riccati`);
    ValueError if there is none (not stabilisable or not detectable)."""
    P = riccati.doubling(A, B @ np.linalg.solve(R, B.T), Q)
    if P is None:
        raise ValueError(
            "the Riccati equation has no stabilising solution (doubling did not converge)"
        )
    return P


def gain(Ad: Array, Bd: Array, P: Array, R: Array) -> Array:
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


@dataclass(frozen=True)
class Design:
    K: Array  # 1x4, N*m/rad and N*m*s/rad
    P: Array  # 4x4, the Riccati solution (the MPC's terminal cost)
    Q: Array
    R: Array  # 1x1
    poles: Array  # eig(Ad - Bd K), discrete
    lin: lin.Linearization
    ff: Tuple[float, float, float]  # u_ff = ff0 ddq_d1 + ff1 dq_d1 + ff2 tanh(beta dq_d1)
    xr: Tuple[float, float]  # q2_ref = xr0 ddq_d1, dq2_ref = xr1 dq_d1


def unstable_uncontrollable(Ad: Array, Bd: Array) -> List[complex]:
    """The eigenvalues of Ad with |z| >= 1 the input cannot move (PBH test)."""
    out: List[complex] = []
    n = Ad.shape[0]
    for z in np.linalg.eigvals(Ad):
        if abs(z) >= 1.0 - 1e-12:
            M = np.hstack([Ad - z * np.eye(n), Bd])
            sv = np.linalg.svd(M, compute_uv=False)
            if sv[-1] <= 1e-9 * sv[0]:
                out.append(complex(z))
    return out


def undetectable(Ad: Array, Q: Array) -> List[complex]:
    """The eigenvalues of Ad with |z| >= 1 the cost Q does not see (PBH test):
    the Riccati equation has no stabilising solution then."""
    out: List[complex] = []
    w, V = np.linalg.eig(Ad)
    for z, v in zip(w, V.T):
        if abs(z) >= 1.0 - 1e-12:
            if np.linalg.norm(Q @ v) <= 1e-12 * max(1.0, float(np.abs(Q).max())):
                out.append(complex(z))
    return out


Feedforward = Tuple[Tuple[float, float, float], Tuple[float, float]]


def feedforward(theta: Sequence[float], kind: str, omega_rad_s: float = 0.0) -> Feedforward:
    """((ff0, ff1, ff2), (xr0, xr1)) of fr_lqr_gains for ``kind``."""
    th = [float(t) for t in theta]
    if kind == "arm":
        return (th[0], th[5], th[7]), (0.0, 0.0)
    if kind == "sine":
        w2 = float(omega_rad_s) ** 2
        a = th[2] / (th[3] * w2 + th[4])
        return (th[0] - th[2] * a * w2, th[5], th[7]), (a, -a * w2)
    if kind == "none":
        return (0.0, 0.0, 0.0), (0.0, 0.0)
    raise ValueError(f"feedforward must be one of {sorted(FEEDFORWARD)}, got {kind!r}")


def design(
    linz: lin.Linearization,
    q: Sequence[float],
    r: float,
    feedforward_kind: str = "sine",
    path: str = "controller.lqr",
    omega_rad_s: float = 0.0,
) -> Design:
    """K and P for Q = ``q`` and R = ``r``; DesignError naming ``path``.q/.r or
    the model when it cannot be made."""
    Q = weight_matrix(q, f"{path}.q")
    if not (np.isfinite(r) and r > 0):
        raise DesignError(f"{path}.r", r, "a finite number > 0 (the torque's weight, 1/(N*m)^2)")
    R = np.array([[float(r)]])
    if not (np.all(np.isfinite(linz.Ad)) and np.all(np.isfinite(linz.Bd))):
        # an unstable pole so fast that exp(p T) overflows: nothing to design
        # on (numpy's eig would refuse the matrix; whether the ZOH overflows
        # to inf or not at all depends on the BLAS, so the check is ours)
        pole = ""
        try:
            pole = f" (a pole at {float(np.max(np.linalg.eigvals(linz.A).real)):.3g} 1/s)"
        except (np.linalg.LinAlgError, ValueError):
            pass  # A itself is not finite, or eig gives up: the message goes without it
        raise DesignError(
            "model",
            list(linz.theta),
            "a model whose linearisation at upright is stabilisable and finite: its "
            f"zero-order hold at {linz.period_s:g} s overflows{pole}",
        )
    bad = unstable_uncontrollable(linz.Ad, linz.Bd)
    if bad:
        raise DesignError(
            "model",
            list(linz.theta),
            "a model whose linearisation at upright is stabilisable: the eigenvalue(s) "
            + ", ".join(f"{abs(z):.6g}" for z in bad)
            + " of Ad cannot be moved by the torque",
        )
    blind = undetectable(linz.Ad, Q)
    if blind:
        raise DesignError(
            f"{path}.q",
            list(q),
            "weights that see every unstable mode (the pendulum's angle): Q v = 0 for the "
            "unstable eigenvector(s) of Ad, so no stabilising K minimises the cost",
        )
    P = dare(linz.Ad, linz.Bd, Q, R)
    K = gain(linz.Ad, linz.Bd, P, R)
    poles = np.linalg.eigvals(linz.Ad - linz.Bd @ K)
    if not np.all(np.abs(poles) < 1.0):
        raise DesignError(f"{path}.q", list(q), "weights whose LQR stabilises the model")
    ff, xr = feedforward(linz.theta, feedforward_kind, omega_rad_s)
    return Design(K, P, Q, R, poles, linz, ff, xr)


def design_of(
    s: Union[ControllerLqr, ControllerMpc], model: Model, path: str = "controller.lqr"
) -> Design:
    """The design of a validated section (lqr's, or mpc's: the same keys) on
    the model at its period; the sine feedforward follows the model's
    reference."""
    linz = lin.linearize(model.theta, model.beta, model.period_s, "upright", s.friction)
    ref = model.reference
    omega = float(ref.omega_rad_s) if ref is not None and ref.shape == "sine" else 0.0
    return design(linz, s.q, s.r, s.feedforward, path, omega)


def model_of(cfg: Config, th: Sequence[float]) -> Model:
    """The Model of a validated config, for the checks and findings (which
    see the config and theta1..9, where fill sees the Model)."""
    return Model(
        tuple(float(t) for t in th),
        float(cfg.model.beta),
        float(cfg.loop.period_s),
        cfg.reference,
    )


def fill_gains(g: Any, d: Design) -> None:
    """Write K and the feedforward into fr_lqr_gains."""
    g.K = [float(v) for v in d.K.reshape(-1)]
    g.ff = list(d.ff)
    g.xr = list(d.xr)


# ---- the margins `design lqr` prints -----------------------------------------


def loop_gain(d: Design, n: int = 4000) -> Dict[str, np.ndarray]:
    """L(z) = K (zI - Ad)^-1 Bd, the loop broken at the plant input, on the
    unit circle up to Nyquist."""
    T = d.lin.period_s
    w = np.logspace(-2, math.log10(math.pi / T), n)  # rad/s up to Nyquist
    z = np.exp(1j * w * T)
    Ad, Bd, K = d.lin.Ad, d.lin.Bd, d.K
    L = np.array([(K @ np.linalg.solve(zz * np.eye(4) - Ad, Bd))[0, 0] for zz in z])
    return {"w": w, "L": L}


def margins(d: Design) -> Dict[str, Any]:
    """The smallest return difference min |1 + L| (the disk margin: every
    gain in [1/(1 + m), 1/(1 - m)] and every phase within 2 asin(m/2) keeps
    the loop stable) and the classic gain-crossover phase margin."""
    lg = loop_gain(d)
    w, L = lg["w"], lg["L"]
    rd = np.abs(1.0 + L)
    i = int(np.argmin(rd))
    m = float(rd[i])
    out: Dict[str, Any] = {
        "return_difference_min": m,
        "at_rad_s": float(w[i]),
        "disk_gain_margin": [1.0 / (1.0 + m), (1.0 / (1.0 - m)) if m < 1 else math.inf],
        "disk_phase_margin_deg": math.degrees(2 * math.asin(min(1.0, m / 2))),
    }
    mag = np.abs(L)
    cross = np.where((mag[:-1] - 1.0) * (mag[1:] - 1.0) < 0)[0]
    pms = [180.0 + math.degrees(float(np.angle(L[k]))) for k in cross]
    pms = [(p + 180.0) % 360.0 - 180.0 for p in pms]
    out["phase_margin_deg"] = min((abs(p) for p in pms), default=None)
    out["crossover_rad_s"] = [float(w[k]) for k in cross]
    return out


# ---- the kind ------------------------------------------------------------------

#: the keys lqr and mpc share (mpc.py adds its own)
KEYS: Dict[str, Key] = {
    "q": Key(
        "floats",
        [20.0, 60.0, 1.0, 1.0],
        "the state weight Q: 4 diagonal values or 16 (a 4x4, row-major) in the order "
        "(q1, q2, dq1, dq2), 1/rad² and s²/rad²; symmetric positive semi-definite",
        {"ge": -1e9, "le": 1e9},
    ),
    "r": Key("float", 1.0, "the torque weight R, 1/(N·m)²", {"gt": 0, "le": 1e9}),
    "friction": Key(
        "str",
        "viscous",
        "the friction terms of the linearisation designed on",
        {"choices": tuple(lin.FRICTION)},
    ),
    "feedforward": Key(
        "str",
        "sine",
        "the reference's feedforward: sine (the linear plant's exact motion along the sine "
        "reference), arm (the arm's inverse dynamics, pendulum upright) or none",
        {"choices": tuple(FEEDFORWARD)},
    ),
}


def fill(ctrl: Any, s: ControllerLqr, model: Model) -> None:
    """K from the Riccati equation, only when lqr is the configured kind
    (controllers.fill sets ctrl.kind first): a design costs milliseconds and
    may be refused, and a section not in use is the schema's to check alone.
    A runtime change of kind rebuilds the parameters, so it is designed then."""
    if ctrl.kind != lib.FR_CTRL_LQR:
        return
    fill_gains(ctrl.lqr, design_of(s, model))


def _section(cfg: Config, name: str) -> Union[ControllerLqr, ControllerMpc]:
    """``controller.<name>`` of a design kind (lqr, or mpc: the same design keys)."""
    return cfg.controller.mpc if name == "mpc" else cfg.controller.lqr


def design_checks(cfg: Config, th: Sequence[float], name: str) -> Dict[str, Any]:
    """K and the discrete poles of controller.<name> (lqr or mpc), for `check`."""
    try:
        d = design_of(_section(cfg, name), model_of(cfg, th), f"controller.{name}")
    except ValueError as e:
        return {"verdicts": [f"not designed: {e}"]}
    return {
        "K": d.K.reshape(-1).tolist(),
        "poles": [[float(z.real), float(z.imag)] for z in d.poles],
        "max_abs_pole": float(np.abs(d.poles).max()),
        "verdicts": [
            f"{name}: K = [{', '.join(f'{k:.5g}' for k in d.K.reshape(-1))}]; discrete poles "
            f"|z| <= {float(np.abs(d.poles).max()):.6f} (stable)",
        ],
    }


def design_findings(cfg: Config, th: Sequence[float], name: str) -> List[Issue]:
    """The errors of controller.<name>'s design: Q/R, the model's stabilisability."""
    try:
        design_of(_section(cfg, name), model_of(cfg, th), f"controller.{name}")
    except DesignError as e:
        return [("error", e.path, e.value, e.allowed)]
    except ValueError as e:  # the Riccati equation or the linearisation
        return [("error", f"controller.{name}.q", _section(cfg, name).q, str(e))]
    return []


def checks(cfg: Config, th: Sequence[float]) -> Dict[str, Any]:
    return design_checks(cfg, th, "lqr")


def findings(cfg: Config, th: Sequence[float]) -> List[Issue]:
    return design_findings(cfg, th, "lqr")


KIND = ControllerKind(
    name="lqr",
    c_kind=lib.FR_CTRL_LQR,
    label="discrete LQR around upright (controllers/lqr.py)",
    symbol="LQR",
    keys=KEYS,
    fill=fill,
    singular=never,
    singular_what="",
    checks=checks,
    findings=findings,
)
