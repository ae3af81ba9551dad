"""furuta_rt.analysis against the model of tests/npref.py: validity regions,
A of (64) and the tuning condition (66), the linearisation of (6) and pole
placement, the Lyapunov equation and the ultimate bound, tuning_checks."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from oracle import npref

from furuta_rt import config
from furuta_rt.controllers import analysis as an
from furuta_rt.engine import checks
from furuta_rt.study import bound

TH = np.array(config.THETA_PAPER)
BETA = 100.0
PAPER_POLES = [-7, -5, -5 + 5j, -5 - 5j]


def theta_with(**kw: float) -> np.ndarray:
    th = TH.copy()
    for k, v in kw.items():
        th[int(k[5:]) - 1] = v
    return th


# --------------------------------------------------------------------------
# The internal dynamics straight from the model (eqs. (2)-(6), (16)), without
# (17), (19) or Appendix A: the reference the analysis is checked against.
# --------------------------------------------------------------------------


def _ratio(th: np.ndarray, q2: float) -> float:
    """-g_z2/g_z1: the coefficient of de1 in eta3 of (16)."""
    g = npref.gz(th, [0.0, q2])
    return -g[1] / g[0]


def eta_dot_model(th, beta, d1, d2, zeta1, eta, qd=(0.0, 0.0, 0.0), tau=0.0) -> np.ndarray:
    """d/dt of eta = [e1, e2, r(q2) de1 + de2] along (2), x recovered by solving (16) for de."""
    qd1, dqd1, ddqd1 = qd
    e1, e2, e3 = eta
    q = np.array([qd1 - e1, 0.0 - e2])
    r = _ratio(th, q[1])
    de = np.linalg.solve([[r, 1.0], [1.0, 1.0]], [e3, zeta1 - d1 * e1 - d2 * e2])
    dq = np.array([dqd1 - de[0], 0.0 - de[1]])
    ddq = npref.accel(th, beta, q, dq, tau)
    dde = np.array([ddqd1 - ddq[0], 0.0 - ddq[1]])
    h = 1e-6
    dr = (_ratio(th, q[1] + h) - _ratio(th, q[1] - h)) / (2 * h) * dq[1]
    return np.array([de[0], de[1], dr * de[0] + r * dde[0] + dde[1]])


def same_roots(a, b, atol: float) -> bool:
    """Two multisets of complex numbers equal within atol (greedy nearest matching)."""
    rest = [complex(v) for v in b]
    if len(rest) != len(a):
        return False
    for v in a:
        i = int(np.argmin([abs(complex(v) - u) for u in rest]))
        if abs(complex(v) - rest[i]) > atol:
            return False
        rest.pop(i)
    return True


def fd_jacobian(f, x0: np.ndarray, h: float) -> np.ndarray:
    cols = []
    for j in range(len(x0)):
        step = np.zeros(len(x0))
        step[j] = h
        cols.append((f(x0 + step) - f(x0 - step)) / (2 * h))
    return np.stack(cols, axis=1)


# --------------------------------------------------------------------------
# Validity regions
# --------------------------------------------------------------------------


def test_fl_region_is_where_gz_sum_changes_sign():
    region = an.fl_region_q2(TH)
    assert region == pytest.approx(math.acos(0.0131 / 0.0185)) and region == pytest.approx(
        0.7840, abs=1e-4
    )
    q2 = np.linspace(-1.2, 1.2, 241)
    s = an.gz_sum(TH, q2)
    ref = np.array([npref.gz(TH, [0.0, v]).sum() for v in q2])
    assert np.allclose(s, ref, rtol=1e-12, atol=0)
    assert np.all(s[np.abs(q2) < region - 1e-9] < 0) and np.all(s[np.abs(q2) > region + 1e-9] > 0)
    assert abs(float(an.gz_sum(TH, region))) < 1e-12
    assert an.fl_region_q2(theta_with(theta4=0.02)) == math.pi  # theta4 > theta3: never singular


@pytest.mark.parametrize("variant, th_den", [("printed", 1), ("exact", 3)])
def test_ot_singularity_is_where_the_denominator_of_G_vanishes(variant, th_den):
    q2 = an.ot_singular_q2(TH, 0.55, 0.6, variant)
    den = TH[2] * 0.6 * math.cos(q2) ** 2 - TH[th_den] * 0.55
    assert abs(den) < 1e-15
    assert abs(npref.ot_G(TH, q2 - 1e-6, 0.55, 0.6, variant)) > 1e3
    assert an.ot_singular_q2(TH, 5.0, 0.6, variant) is None
    if variant == "printed":
        assert q2 == pytest.approx(0.5370, abs=1e-4)


# --------------------------------------------------------------------------
# A of (64), kappa1 (65), kappa2 (66)
# --------------------------------------------------------------------------


@pytest.mark.parametrize("d1, d2", [(6.0, 8.0), (2.0, 3.0), (10.0, 25.0)])
def test_A64_is_the_jacobian_of_the_internal_dynamics(d1, d2):
    th = theta_with(theta9=0.0)  # (61)/(64) drop the pendulum's Coulomb term
    J = fd_jacobian(lambda e: eta_dot_model(th, BETA, d1, d2, 0.0, e), np.zeros(3), 1e-6)
    A = np.array(an.internal_dynamics(TH, d1, d2, "viscous")["A"])
    assert np.allclose(A, J, rtol=1e-6, atol=1e-6)
    # ... and the w1 of (61) as implemented has the same Jacobian
    Jw = fd_jacobian(lambda e: an.w1(TH, d1, d2, 0.0, e), np.zeros(3), 1e-6)
    assert np.allclose(Jw, A, rtol=1e-7, atol=1e-7)


def test_coulomb_linearized_A_is_the_jacobian_of_the_full_model():
    """With tanh friction (beta = 100) the Jacobian at 0 is (64) with theta7 -> theta7 + theta9 beta."""
    J = fd_jacobian(lambda e: eta_dot_model(TH, BETA, 6.0, 8.0, 0.0, e), np.zeros(3), 1e-8)
    res = an.internal_dynamics(TH, 6.0, 8.0, "coulomb_linearized", BETA)
    assert res["theta7_eff"] == pytest.approx(TH[6] + TH[8] * BETA)
    assert np.allclose(np.array(res["A"]), J, rtol=1e-5, atol=1e-4)
    assert (
        "theta9" in res["friction_terms"]
        and "theta9" in an.internal_dynamics(TH, 6, 8)["friction_terms"]
    )


def test_w1_w2_are_the_internal_dynamics_19(rng):
    """(61) + (62) = d eta/dt of the model, for any zeta1, reference and torque (L_g eta = 0, (15))."""
    th0 = theta_with(theta9=0.0)
    for _ in range(20):
        eta = rng.uniform(-0.3, 0.3, 3)
        zeta1 = rng.uniform(-1, 1)
        qd = tuple(rng.uniform(-2, 2, 3))
        tau = rng.uniform(-3, 3)
        ref = eta_dot_model(th0, BETA, 6.0, 8.0, zeta1, eta, qd, tau)
        got = an.w1(TH, 6.0, 8.0, zeta1, eta) + an.w2(TH, 6.0, 8.0, zeta1, eta, qd[1], qd[2])
        assert np.allclose(got, ref, rtol=1e-7, atol=1e-7)
        ref_c = eta_dot_model(TH, BETA, 6.0, 8.0, zeta1, eta, qd, tau)
        got_c = an.w1(TH, 6.0, 8.0, zeta1, eta, coulomb_beta=BETA) + an.w2(
            TH, 6.0, 8.0, zeta1, eta, qd[1], qd[2]
        )
        assert np.allclose(got_c, ref_c, rtol=1e-7, atol=1e-7)


def max_re(d1: float, d2: float, theta7=None) -> float:
    return float(np.max(np.linalg.eigvals(an.internal_matrix(TH, d1, d2, theta7)).real))


def bisect_delta2(d1: float, lo: float = 0.0, hi: float = 200.0) -> float:
    """The Delta2 where max Re eig(A) crosses 0 (unstable at lo, stable at hi)."""
    assert max_re(d1, lo) > 0 > max_re(d1, hi)
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if max_re(d1, mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("d1", [0.5, 2.0, 6.0, 15.0, 40.0])
def test_kappa2_is_the_hurwitz_boundary(d1):
    k2 = an.kappa2(TH, d1)
    assert k2 == pytest.approx(bisect_delta2(d1), rel=1e-9, abs=1e-9)
    assert an.kappa1(TH, d1) < k2  # (67), holds for Delta1 < theta5/theta7


def test_paper_gains_are_hurwitz_and_delta2_below_kappa2_is_not():
    res = an.internal_dynamics(TH, 6.0, 8.0)
    assert res["hurwitz"] and res["routh"]["hurwitz"]
    assert res["kappa2"] == pytest.approx(6.0524, abs=1e-4) and res["kappa1"] == pytest.approx(
        4.2865, abs=1e-4
    )
    eig = [complex(a, b) for a, b in res["eigenvalues"]]
    assert same_roots(np.linalg.eigvals(np.array(res["A"])), eig, 1e-12)
    below = an.internal_dynamics(TH, 6.0, res["kappa2"] - 0.05)
    assert not below["hurwitz"] and below["max_real_eig"] > 0
    above = an.internal_dynamics(TH, 6.0, res["kappa2"] + 0.05)
    assert above["hurwitz"]


def test_kappa_conditions_need_delta1_below_theta5_over_theta7():
    """(65)-(66) omit Routh's c1 = G10 (theta5 - theta7 Delta1)/theta4 > 0."""
    d1 = 1.2 * TH[4] / TH[6]
    for d2 in (1e2, 1e3, 1e4, 1e5):
        assert max_re(d1, d2) > 0
    res = an.internal_dynamics(TH, d1, 1e4)
    assert (
        not res["kappa_conditions_sufficient"] and not res["routh"]["c1_pos"] and not res["hurwitz"]
    )
    G10, _ = an.g_origin(TH)
    assert an.internal_dynamics(TH, 6, 8)["routh"]["c1"] == pytest.approx(
        G10 * (TH[4] - TH[6] * 6) / TH[3]
    )


def test_coulomb_linearized_A_is_not_hurwitz_for_any_delta2_at_delta1_6():
    t7 = TH[6] + TH[8] * BETA
    for d2 in (8.0, 60.0, 1e3, 1e5):
        assert max_re(6.0, d2, t7) > 0
    res = an.internal_dynamics(TH, 6.0, 8.0, "coulomb_linearized", BETA)
    assert not res["hurwitz"] and res["delta1_max"] == pytest.approx(TH[4] / t7)


# --------------------------------------------------------------------------
# Linearised error dynamics (6) and pole placement (49)-(51)
# --------------------------------------------------------------------------


def f_open_loop(th, beta, x, tau=0.0):
    """(6) with q_d = 0: dx/dt = -[dq; ddq], q = -e, dq = -de."""
    q, dq = -x[:2], -x[2:]
    return np.concatenate([-dq, -npref.accel(th, beta, q, dq, tau)])


@pytest.mark.parametrize(
    "friction, th, h",
    [
        ("none", theta_with(theta6=0.0, theta7=0.0, theta8=0.0, theta9=0.0), 1e-6),
        ("viscous", theta_with(theta8=0.0, theta9=0.0), 1e-6),
        ("full", TH, 1e-8),
    ],
)
def test_linearization_matches_finite_differences(friction, th, h):
    A, B = an.linearize_error_dynamics(TH, BETA, friction)
    J = fd_jacobian(lambda x: f_open_loop(th, BETA, x), np.zeros(4), h)
    assert np.allclose(A, J, rtol=1e-6, atol=1e-5)
    Bfd = f_open_loop(th, BETA, np.zeros(4), 1.0) - f_open_loop(th, BETA, np.zeros(4), 0.0)
    assert np.allclose(B[:, 0], Bfd, rtol=1e-12)
    assert np.allclose(B[2:, 0], -npref.gz(TH, [0.0, 0.0]))


@pytest.mark.parametrize("friction", ["none", "viscous", "full"])
@pytest.mark.parametrize(
    "poles", [PAPER_POLES, [-2, -3, -4, -10], [-1 + 2j, -1 - 2j, -3 + 1j, -3 - 1j]]
)
def test_placed_gains_put_the_poles_where_asked(friction, poles):
    K = an.place_pid(poles, TH, BETA, friction)
    A, B = an.linearize_error_dynamics(TH, BETA, friction)
    assert same_roots(np.linalg.eigvals(A - B @ K.reshape(1, 4)), poles, 1e-6)


def test_viscous_placement_rounds_to_the_papers_gains():
    K = an.place_pid(PAPER_POLES, TH, BETA, "viscous")
    assert list(np.round(K, 2)) == [1.62, 8.07, 0.89, 1.18]
    assert round(K[1], 1) == 8.1  # the paper prints k_p2 with two digits
    for fr in ("none", "full"):
        assert np.max(
            np.abs(an.place_pid(PAPER_POLES, TH, BETA, fr) - [1.62, 8.1, 0.89, 1.18])
        ) > np.max(np.abs(K - [1.62, 8.1, 0.89, 1.18]))
    eig = an.closed_loop_eigenvalues(TH, [1.62, 8.1, 0.89, 1.18], BETA, "viscous")
    assert same_roots(eig, [-6.2412, -5.5249, -5.1308 + 4.9560j, -5.1308 - 4.9560j], 1e-3)


@pytest.mark.parametrize(
    "poles", [[-7, -5, -5 + 5j, -5 - 4j], [-7, -5, -5 + 5j], [-1, -2, -3, -4, -5]]
)
def test_place_rejects_bad_pole_sets(poles):
    with pytest.raises(ValueError):
        an.place_pid(poles, TH, BETA)


# --------------------------------------------------------------------------
# Lyapunov equation (31) and the ultimate bound (42), (45)
# --------------------------------------------------------------------------


def test_lyapunov_solves_31(rng):
    A = np.array(an.internal_dynamics(TH, 6, 8)["A"])
    M = rng.standard_normal((3, 3))
    Q = M @ M.T + np.eye(3)
    P = bound.lyapunov(A, Q)
    assert np.allclose(0.5 * (P @ A + A.T @ P), -Q, atol=1e-9)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    # the bound used by bound_feasibility: ||P|| >= lambda_min(Q) / alpha
    alpha = -np.max(np.linalg.eigvals(A).real)
    assert np.linalg.norm(P, 2) >= np.min(np.linalg.eigvalsh(Q)) / alpha * (1 - 1e-12)


def test_ultimate_bound_does_not_apply_to_the_paper_experiment():
    gains = {"kp": 2.0, "delta1": 6.0, "delta2": 8.0}
    ub = bound.ultimate_bound(TH, BETA, gains, 0.2, delta=1.0, n_samples=800, seed=3)
    assert not ub["applies"] and ub["reasons"]
    assert ub["lambda_min_Q0"] <= 0 and ub["c1"] >= TH[2] / TH[3] * 1.0 * (1 - 1e-12)
    assert "estimate" in ub["method"] and "lower bound" in ub["method"]
    json.dumps(ub)
    fz = bound.bound_feasibility(TH, 6.0, 8.0, 1.0)
    assert not fz["feasible"] and fz["b_lower"] == pytest.approx(0.8110, abs=1e-4)
    assert fz["b_lower"] > an.fl_region_q2(TH)
    with pytest.raises(ValueError):
        bound.ultimate_bound(TH, BETA, gains, 0.9)


def test_ultimate_bound_applies_for_a_constant_reference():
    """q_d1 constant: c1 = 0, mu = 0 (the paper's remark after Proposition 1)."""
    gains = {"kp": 2.0, "delta1": 6.0, "delta2": 8.0}
    ub = bound.ultimate_bound(TH, BETA, gains, 0.001, eps=1e-4, delta=0.0, n_samples=400, seed=0)
    assert ub["c1"] == 0.0 and ub["lambda_min_Q0"] > 0
    assert ub["applies"] and ub["mu"] == 0.0 and ub["b"] == 0.0


# --------------------------------------------------------------------------
# tuning_checks
# --------------------------------------------------------------------------


def test_tuning_checks_fl():
    res = checks.tuning_checks(config.validate({"controller": {"kind": "fl"}}))
    json.dumps(res, allow_nan=False)
    for key in (
        "kappa1",
        "kappa2",
        "A_eigenvalues",
        "hurwitz",
        "region_q2_rad",
        "q2_limit_ok",
        "friction_terms",
        "coulomb_linearized",
        "verdicts",
    ):
        assert key in res
    assert res["hurwitz"] is True and res["q2_limit_ok"] is True
    assert res["region_q2_rad"] == pytest.approx(an.fl_region_q2(TH))
    assert all(len(p) == 2 and all(isinstance(v, float) for v in p) for p in res["A_eigenvalues"])
    assert max(p[0] for p in res["A_eigenvalues"]) == pytest.approx(-1.7414, abs=1e-4)
    assert res["coulomb_linearized"]["hurwitz"] is False
    assert any("κ2 = 6.0524" in v and "Hurwitz" in v for v in res["verdicts"])
    untuned = checks.tuning_checks(
        config.validate({"controller": {"kind": "fl", "fl": {"delta2": 5.0}}})
    )
    assert untuned["hurwitz"] is False and any("NOT Hurwitz" in v for v in untuned["verdicts"])
    wide = checks.tuning_checks(config.validate({"safety": {"q2_limit_rad": 0.8}}))
    assert wide["q2_limit_ok"] is False


def test_tuning_checks_ot_and_pid():
    ot = checks.tuning_checks(config.validate({"controller": {"kind": "ot"}}))
    assert ot["singular_q2_rad"] == pytest.approx(0.5370, abs=1e-4) and ot["q2_limit_ok"] is True
    assert (
        checks.tuning_checks(
            config.validate({"controller": {"kind": "ot"}, "safety": {"q2_limit_rad": 0.6}})
        )["q2_limit_ok"]
        is False
    )
    pid = checks.tuning_checks(config.validate({"controller": {"kind": "pid"}}))
    json.dumps(pid, allow_nan=False)
    assert set(pid["closed_loop"]) == {"none", "viscous", "full"}
    assert pid["closed_loop"]["viscous"]["hurwitz"] and pid["closed_loop"]["none"]["hurwitz"]
    assert not pid["closed_loop"]["full"]["hurwitz"]
    assert len(pid["verdicts"]) == 3
    none = checks.tuning_checks(config.validate({"controller": {"kind": "none"}}))
    assert none["controller"] == "none" and none["verdicts"]
