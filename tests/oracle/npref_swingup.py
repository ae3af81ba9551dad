"""Independent numpy reference of the swing-up (docs/swing-up.md): the
pendulum's energy, the energy-control law realised through the arm by
collocated partial feedback linearisation, and the mode switch of the tick
(swing-up -> controller at the catch, back at the fall-back bound).

Written from Astrom and Furuta, "Swinging up a pendulum by energy control"
(Automatica 36(2), 2000) and the design in docs/swing-up.md; the model
comes from npref (eqs. (1)-(4) solved with numpy.linalg), nothing from
furuta_rt.  q2 is measured from upright (the paper's convention).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Sequence

import numpy as np

from oracle import npref

PUMP, LETDOWN = "pump", "letdown"


def wrap(q: float) -> float:
    """q in (-pi, pi]."""
    r = math.remainder(q, 2.0 * math.pi)  # [-pi, pi]
    return math.pi if r == -math.pi else r


def energy(theta: Sequence[float], q2: float, dq2: float) -> float:
    """E = 1/2 theta4 dq2^2 + theta5 (cos q2 - 1): 0 upright at rest,
    -2 theta5 hanging at rest (J)."""
    return 0.5 * theta[3] * dq2**2 + theta[4] * (math.cos(q2) - 1.0)


def arm_inertia(theta: Sequence[float], q2: float) -> float:
    """M11 = theta1 + theta2 sin^2 q2 (kg m^2), the arm's inertia about the
    vertical axis with the pendulum at q2."""
    return theta[0] + theta[1] * math.sin(q2) ** 2


def reduced_energy(theta: Sequence[float], q2: float, dq2: float) -> float:
    """Er, the total energy 1/2 dq^T M dq + theta5 (cos q2 - 1) less the
    arm's rotation energy p1^2 / (2 M11), p1 = M11 dq1 + theta3 cos q2 dq2
    (worked out from the inertia matrix M of eq. (2): it leaves
    1/2 det M / M11 dq2^2 + theta5 (cos q2 - 1))."""
    m = np.array(
        [[arm_inertia(theta, q2), theta[2] * math.cos(q2)], [theta[2] * math.cos(q2), theta[3]]]
    )
    return 0.5 * float(np.linalg.det(m)) / m[0, 0] * dq2**2 + theta[4] * (math.cos(q2) - 1.0)


@dataclass
class Gains:
    """The swing_up section (units as in the config)."""

    k_energy: float
    accel_max_rad_s2: float
    kp_arm: float
    kd_arm: float
    travel_rad: float
    tau_max_nm: float
    kick_speed_rad_s: float
    kick_energy_j: float
    energy_top_q2_rad: float
    target_energy_j: float
    catch_q2_rad: float
    catch_energy_j: float
    let_down_damping: float = 0.0
    let_down_k_energy: float = 0.0
    let_down_kp_arm: float = 0.0
    let_down_kd_arm: float = 0.0
    fall_back_q2_rad: float = 0.0  # 0: no fall-back

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], fall_back_q2_rad: float = 0.0) -> Gains:
        """From a whole config; the nulls derived as docs/swing-up.md says
        (k_E = a_max / (0.015 2 theta5); the catch bound 0.6 x the fall-back
        bound, at most 0.35 rad)."""
        su = cfg.swing_up.to_dict()
        if su["k_energy"] is None:
            su["k_energy"] = su["accel_max_rad_s2"] / (0.015 * 2.0 * cfg.model.theta5)
        if su["catch_q2_rad"] is None:
            fb = su["fall_back_q2_rad"]
            bound = cfg.safety.q2_limit_rad if fb is None else fb
            su["catch_q2_rad"] = min(0.35, 0.6 * bound)
        keys = [k for k in cls.__dataclass_fields__ if k != "fall_back_q2_rad"]
        return cls(**{k: float(su[k]) for k in keys}, fall_back_q2_rad=fall_back_q2_rad)


HYST = 0.02  # rad past the closest approach before it counts
LEARN_Q2 = 0.8  # rad: the bias is learnt from approaches closer than this
BIAS_MAX = 0.1  # J
TOP_DAMPING = 2.0  # the pump's momentum damping above horizontal: kd_arm (1 + this cos^2 q2)


@dataclass
class HeldEnergy:
    """The energy estimate the law pumps with (docs/swing-up.md): primed
    with E; then the model's energy balance of the arm acceleration the
    model makes of the torque and the pendulum's friction over each
    measured step of q2; at each closest
    approach to upright (|q2| back up by HYST past its least value) reset
    to the height there (approached and left on the same side: a turning
    point) or E there (over the top), the increments since kept; a bias,
    half the last miss plus half the old bias, learnt from approaches
    within LEARN_Q2, is taken off in proportion to the path travelled since
    the last approach (of 2 (pi - its |q2|), a swing's).  E itself within energy_top_q2_rad."""

    value: Optional[float] = None
    q2_prev: float = 0.0
    a1_prev: float = 0.0
    m_prev: float = 0.0  # the arm inertia of the last pump step (0: none)
    approaching: bool = False
    d_min: float = 4.0
    side: int = 0
    at_min: float = 0.0
    e_at: float = 0.0
    bias: float = 0.0
    path: float = 0.0
    path_swing: float = 0.0

    def update(
        self,
        theta: Sequence[float],
        beta: float,
        g: Gains,
        q2: float,
        dq: Sequence[float],
        e: Optional[float] = None,
        sweep: float = 0.0,
    ) -> float:
        """``e``: the energy the estimate follows (E, or the pump's Er);
        ``sweep``: what the step moved into it besides the torque's and the
        friction's work (the pump's p1^2 dM11 / (2 M11^2))."""
        qw = wrap(q2)
        d = abs(qw)
        sg = 1 if qw >= 0 else -1
        if e is None:
            e = energy(theta, q2, dq[1])
        if self.value is None:
            self.value = e
        else:
            step = wrap(qw - self.q2_prev)
            cm = 0.5 * (math.cos(qw) + math.cos(self.q2_prev))
            self.path += abs(step)
            power = (
                -theta[2] * cm * self.a1_prev
                - theta[6] * dq[1]
                - theta[8] * math.tanh(beta * dq[1])
            )
            self.value += sweep + step * power
        if not self.approaching:
            if d >= self.d_min or self.d_min > math.pi:
                self.d_min = d
            elif d < self.d_min - HYST:
                self.approaching, self.d_min, self.side = True, 4.0, sg
        if self.approaching:
            if d <= self.d_min:
                self.d_min, self.at_min, self.e_at = d, self.value, e
            elif d > self.d_min + HYST:
                there = theta[4] * (math.cos(self.d_min) - 1.0) if sg == self.side else self.e_at
                if self.d_min < LEARN_Q2:
                    self.bias = float(
                        np.clip(0.5 * self.bias + 0.5 * (self.at_min - there), -BIAS_MAX, BIAS_MAX)
                    )
                self.value = there + (self.value - self.at_min)
                self.path, self.path_swing = d - self.d_min, 2.0 * (math.pi - self.d_min)
                self.approaching, self.d_min = False, d
        if d <= g.energy_top_q2_rad:
            self.value = e
        self.q2_prev = qw
        f = self.path / self.path_swing if self.path_swing > 0 else 1.0
        return self.value - self.bias * min(f, 1.0)


def pump(
    theta: Sequence[float],
    beta: float,
    g: Gains,
    held: HeldEnergy,
    q: Sequence[float],
    dq: Sequence[float],
) -> Dict[str, float]:
    """The swing-up step (docs/swing-up.md, "The law"): energy control of
    the reduced pendulum in torque.  With the arm's momentum
    p1 = M11 dq1 + theta3 cos q2 dq2 (d p1/dt = tau - the arm's friction f1)
    dEr/dt = -theta3 cos q2 dq2 (tau - f1) / M11 + p1^2 dM11/dt / (2 M11^2)
    less the pendulum's friction; the held estimate integrates that over
    the measured steps.  tau = f1 + sat(k_E theta1 (Er_hat - E_t) sign(dq2
    cos q2), theta1 a_max) (faded outwards near the travel) - kd_arm p1 -
    kp_arm M11 q1, within tau_max; hanging at rest the energy term is its
    limit."""
    m11 = arm_inertia(theta, q[1])
    er = reduced_energy(theta, q[1], dq[1])
    p1 = m11 * dq[0] + theta[2] * math.cos(q[1]) * dq[1]
    f1 = theta[5] * dq[0] + theta[7] * math.tanh(beta * dq[0])
    sweep = 0.5 * p1**2 / m11**2 * (m11 - held.m_prev) if held.m_prev > 0 else 0.0
    held.m_prev = m11
    eh = held.update(theta, beta, g, q[1], dq, e=er, sweep=sweep)
    limit = min(g.accel_max_rad_s2 * theta[0], g.tau_max_nm)
    if er + 2.0 * theta[4] < g.kick_energy_j and abs(dq[1]) < g.kick_speed_rad_s:
        t_e = limit
    else:
        w = dq[1] * math.cos(q[1])
        t_e = float(
            np.clip(g.k_energy * theta[0] * (eh - g.target_energy_j) * np.sign(w), -limit, limit)
        )
    if t_e * q[0] > 0:
        t_e *= max(0.0, 1.0 - (abs(q[0]) / g.travel_rad) ** 2)
    c = math.cos(q[1])
    kd = g.kd_arm * (1.0 + TOP_DAMPING * c * c if c > 0 else 1.0)  # the arm slow at the catch
    raw = f1 + t_e - kd * p1 - g.kp_arm * m11 * q[0]
    tau = float(np.clip(raw, -g.tau_max_nm, g.tau_max_nm))
    held.a1_prev = (tau - f1) / m11
    return {"v": held.a1_prev, "tau": tau, "E": er, "E_held": eh}


def law(
    theta: Sequence[float],
    beta: float,
    g: Gains,
    held: HeldEnergy,
    mode: str,
    q: Sequence[float],
    dq: Sequence[float],
) -> Dict[str, float]:
    """One step: the swing-up's torque (:func:`pump`), or the let-down's:
    the commanded arm acceleration v and the torque that realises it
    through the model, saturated at tau_max_nm."""
    if mode == PUMP:
        return pump(theta, beta, g, held, q, dq)
    e = energy(theta, q[1], dq[1])
    e_hang = -2.0 * theta[4]
    eh = held.update(theta, beta, g, q[1], dq)
    w = dq[1] * math.cos(q[1])
    a = g.let_down_k_energy * (eh - e_hang) * np.sign(w)
    a += g.let_down_damping * w  # d/dt E of it is -theta3 c w^2
    t_e = float(np.clip(a, -g.accel_max_rad_s2, g.accel_max_rad_s2))
    if t_e * q[0] > 0:  # outwards: fades to nothing at the travel
        r = abs(q[0]) / g.travel_rad
        t_e *= max(0.0, 1.0 - r * r)
    v = t_e - g.let_down_kp_arm * q[0] - g.let_down_kd_arm * dq[0]
    # collocated PFL: ddq1 = fz1 + gz1 tau = v
    f = npref.fz(theta, beta, q, dq)
    b = npref.gz(theta, q)
    raw = (v - f[0]) / b[0]
    tau = float(np.clip(raw, -g.tau_max_nm, g.tau_max_nm))
    # the arm acceleration the model makes of the torque, for the next step's balance
    held.a1_prev = f[0] + b[0] * tau
    return {"v": v, "tau": tau, "E": e, "E_held": eh}


def caught(theta: Sequence[float], g: Gains, q2: float, dq2: float) -> bool:
    """|q2| within the catch bound, moving towards upright (or still), and
    |Er| (the energy the swing-up pumps) within the catch energy."""
    w = wrap(q2)
    return (
        abs(w) <= g.catch_q2_rad
        and w * dq2 <= 0
        and abs(reduced_energy(theta, w, dq2)) <= g.catch_energy_j
    )


def fell(g: Gains, q2: float) -> bool:
    return g.fall_back_q2_rad > 0 and abs(wrap(q2)) > g.fall_back_q2_rad


@dataclass
class Expected:
    """What the tick must have done, tick by tick, from its inputs."""

    mode: List[str] = field(default_factory=list)  # "swing_up" or "control"
    caught: List[bool] = field(default_factory=list)
    fell: List[bool] = field(default_factory=list)
    engaged: List[bool] = field(default_factory=list)
    tau_cmd: List[float] = field(default_factory=list)  # NaN where the controller ran
    t: List[float] = field(default_factory=list)


def replay(
    theta: Sequence[float], beta: float, g: Gains, q_m: np.ndarray, dq: np.ndarray, period_s: float
) -> Expected:
    """The mode machine over the inputs of consecutive armed ticks (measured
    positions and the velocity estimate), starting in swing-up: the tick the
    catch condition holds runs the controller (the first catch is t = 0),
    the tick |q2| leaves the fall-back bound runs the swing-up again with
    its held energy started afresh, the learnt bias with it."""
    out = Expected()
    mode = "swing_up"
    held = HeldEnergy()
    k0: Optional[int] = None
    for k in range(len(q_m)):
        q, w = q_m[k], dq[k]
        c = f = e = False
        if mode == "swing_up" and caught(theta, g, q[1], w[1]):
            mode, c = "control", True
            if k0 is None:
                k0, e = k, True
        elif mode == "control" and fell(g, q[1]):
            mode, f = "swing_up", True
            held = HeldEnergy()
        tau = law(theta, beta, g, held, PUMP, q, w)["tau"] if mode == "swing_up" else math.nan
        out.mode.append(mode)
        out.caught.append(c)
        out.fell.append(f)
        out.engaged.append(e)
        out.tau_cmd.append(tau)
        out.t.append(0.0 if k0 is None else (k - k0) * period_s)
    return out
