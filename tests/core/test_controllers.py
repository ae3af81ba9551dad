"""The three controllers, the velocity estimate and the reference in C,
against the independent numpy reference; and eq. (12) for tau_fl."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import CONFIGS, rel_close
from oracle import npref

from furuta_rt import config, controllers, params
from furuta_rt.core import ctrl_in_struct, ffi, lib, params_struct

THETA = npref.THETA_PAPER
P = params_struct(THETA, npref.BETA)
G = npref.PAPER_GAINS


def random_inputs(rng, n=300):
    for _ in range(n):
        q = rng.uniform(-0.7, 0.7, size=2)  # inside the fl validity region
        dq = rng.uniform(-10, 10, size=2)
        if rng.random() < 0.3:
            dq *= 0.002
        qd1, dqd1, ddqd1 = rng.uniform(-3, 3, size=3)
        yield q, dq, qd1, dqd1, ddqd1


def fl_gains(kp=2.0, d1=6.0, d2=8.0):
    g = ffi.new("fr_fl_gains *")
    g.kp, g.delta1, g.delta2 = kp, d1, d2
    return g


def ot_gains(variant="printed", **kw):
    o = {**G["ot"], **kw}
    g = ffi.new("fr_ot_gains *")
    g.r_star, g.h, g.k1, g.k2, g.k3 = o["r_star"], o["h"], o["k1"], o["k2"], o["k3"]
    g.variant = lib.FR_OT_EXACT if variant == "exact" else lib.FR_OT_PRINTED
    return g


def test_tau_fl_matches_numpy(rng):
    g = fl_gains()
    y = ffi.new("double *")
    for q, dq, qd1, dqd1, ddqd1 in random_inputs(rng):
        tau = lib.fr_fl_step(P, g, ctrl_in_struct(q, dq, qd1, dqd1, ddqd1), y)
        ref_tau, ref_y = npref.tau_fl(THETA, npref.BETA, q, dq, qd1, dqd1, ddqd1, 2.0, 6.0, 8.0)
        assert rel_close(tau, ref_tau, atol_scale=1e-9)
        assert rel_close(y[0], ref_y, atol_scale=1e-9)


@pytest.mark.parametrize("variant", ["printed", "exact"])
def test_tau_ot_matches_numpy(rng, variant):
    g = ot_gains(variant)
    for q, dq, qd1, dqd1, ddqd1 in random_inputs(rng):
        q = q * 0.7  # inside tau_ot's region (|q2| < 0.537 rad printed)
        tau = lib.fr_ot_step(P, g, ctrl_in_struct(q, dq, qd1, dqd1, ddqd1))
        ref = npref.tau_ot(
            THETA,
            npref.BETA,
            q,
            dq,
            qd1,
            dqd1,
            ddqd1,
            variant=variant,
            **{k: v for k, v in G["ot"].items() if k != "variant"},
        )
        assert rel_close(tau, ref, atol_scale=1e-9)


def test_tau_ot_variants_differ_only_by_theta2_theta4():
    """With theta2 = theta4 the printed law is the exact one (eq. 54)."""
    theta = THETA.copy()
    theta[1] = theta[3]
    p = params_struct(theta, npref.BETA)
    cin = ctrl_in_struct([0.2, 0.1], [1.0, -0.5], 0.3, 0.2, -0.1)
    a = lib.fr_ot_step(p, ot_gains("printed"), cin)
    b = lib.fr_ot_step(p, ot_gains("exact"), cin)
    assert a == pytest.approx(b, rel=1e-14)
    assert lib.fr_ot_step(P, ot_gains("printed"), cin) != pytest.approx(
        lib.fr_ot_step(P, ot_gains("exact"), cin), rel=1e-6
    )


@pytest.mark.parametrize("late", [False, True])
def test_tau_pid_matches_numpy_over_a_sequence(rng, late):
    """On time (dt_s = 0: the nominal T) and after late ticks, where the
    integral step is the time since the previous sample (fr_ctrl_in.dt_s)."""
    g = ffi.new("fr_pid_gains *")
    g.k_pd, g.k_i = G["pid"]["k_pd"], G["pid"]["k_i"]
    s = ffi.new("fr_pid_state *")
    lib.fr_pid_reset(s, 1e-3)
    ref = npref.PidRef(G["pid"]["k_pd"], G["pid"]["k_i"], 1e-3)
    for q, dq, qd1, dqd1, _ in random_inputs(rng, 500):
        c = ctrl_in_struct(q, dq, qd1, dqd1, 0.0)
        dt = float(rng.choice([1e-3, 2e-3, 5e-3])) if late else None
        if late:
            c.dt_s = dt
        assert rel_close(
            lib.fr_pid_step(g, s, c), ref.step(q, dq, qd1, dqd1, dt=dt), atol_scale=1e-9
        )


def test_pid_integral_is_forward_euler():
    """xi_0 = 0 and xi_k = xi_{k-1} + T e_{k-1} (docs/conventions.md)."""
    g = ffi.new("fr_pid_gains *")
    g.k_pd, g.k_i = [0, 0, 0, 0], [1.0, 0.0]
    s = ffi.new("fr_pid_state *")
    lib.fr_pid_reset(s, 0.5)
    # constant e1 = 1: tau = -xi1 = 0, -0.5, -1.0
    taus = [lib.fr_pid_step(g, s, ctrl_in_struct([0, 0], [0, 0], 1.0, 0, 0)) for _ in range(3)]
    assert taus == [0.0, -0.5, -1.0]


def test_controller_dispatch_by_kind(rng):
    c = ffi.new("fr_ctrl_params *")
    c.kind = lib.FR_CTRL_FL
    c.fl = fl_gains()[0]
    st = ffi.new("fr_ctrl_state *")
    lib.fr_ctrl_reset(c, st, 1e-3)
    y = ffi.new("double *")
    cin = ctrl_in_struct([0.1, 0.05], [0.2, 0.1], 0.5, 0.1, 0.0)
    assert lib.fr_ctrl_step(P, c, st, cin, y) == lib.fr_fl_step(
        P, ffi.addressof(c, "fl"), cin, ffi.NULL
    )
    c.kind = lib.FR_CTRL_NONE
    assert lib.fr_ctrl_step(P, c, st, cin, y) == 0.0 and math.isnan(y[0])
    c.kind = 99
    assert lib.fr_ctrl_check(c) == lib.FR_EINVAL


def test_the_external_torque_is_added_to_every_kind_alike(rng):
    """fr_ctrl_params.external_tau_nm (an agent's action, csrc/vecenv.c) is a
    wrapper of controller.c around every registered kind: the kind's torque
    plus it, the kind's output y unchanged; the config never sets it; a
    non-finite one fails the check."""
    cfg = config.load_config(CONFIGS / "paper" / "fl-fast.yaml")
    y = ffi.new("double *")
    for name, kind in controllers.REGISTRY.items():
        lp = params.loop_params(config.replace(cfg, {"controller.kind": name}))
        c, pc, pm = lp.ctrl, ffi.addressof(lp, "ctrl"), ffi.addressof(lp, "model")
        assert c.kind == kind.c_kind and c.external_tau_nm == 0.0  # never configured
        for q, dq, qd1, dqd1, ddqd1 in random_inputs(rng, 20):
            q = q * 0.7  # inside every upright law's region (tau_ot's the smallest)
            cin = ctrl_in_struct(q, dq, qd1, dqd1, ddqd1)
            a = float(rng.uniform(-0.1, 0.1))
            taus, ys = [], []
            for ext in (0.0, a):
                c.external_tau_nm = ext
                st = ffi.new("fr_ctrl_state *")
                lib.fr_ctrl_reset(pc, st, 1e-3)
                taus.append(lib.fr_ctrl_step(pm, pc, st, cin, y))
                ys.append(y[0])
            assert taus[1] == taus[0] + a, name
            assert ys[1] == ys[0] or (math.isnan(ys[0]) and math.isnan(ys[1])), name
            if name == "fl":  # against the oracle, not only against itself
                ref, _ = npref.tau_fl(
                    params.theta(cfg),
                    cfg.model.beta,
                    q,
                    dq,
                    qd1,
                    dqd1,
                    ddqd1,
                    kp=cfg.controller.fl.kp,
                    delta1=cfg.controller.fl.delta1,
                    delta2=cfg.controller.fl.delta2,
                )
                assert rel_close(taus[1], ref + a, atol_scale=1e-9)
        for bad in (math.nan, math.inf):
            c.external_tau_nm = bad
            assert lib.fr_ctrl_check(pc) == lib.FR_EINVAL, name
        c.external_tau_nm = 0.25
        assert lib.fr_ctrl_check(pc) == lib.FR_OK, name


def test_fl_output_derivative_is_minus_kp_y_exactly(rng):
    """Eq. (12): along the continuous plant, dy/dt = -K_p y for tau = tau_fl.

    dy/dt = D1 de1 + D2 de2 + dde1 + dde2 with dde = ddq_d - ddq and ddq from
    the C model under the C controller's torque."""
    kp, d1, d2 = 2.0, 6.0, 8.0
    g = fl_gains(kp, d1, d2)
    y = ffi.new("double *")
    ddq = ffi.new("double[2]")
    for q, dq, qd1, dqd1, ddqd1 in random_inputs(rng):
        tau = lib.fr_fl_step(P, g, ctrl_in_struct(q, dq, qd1, dqd1, ddqd1), y)
        lib.fr_model_accel(P, list(q), list(dq), tau, ddq)
        de1, de2 = dqd1 - dq[0], -dq[1]
        dy = d1 * de1 + d2 * de2 + (ddqd1 - ddq[0]) + (0.0 - ddq[1])
        assert dy == pytest.approx(-kp * y[0], rel=1e-9, abs=1e-9)


def test_fl_closed_loop_y_decays_exponentially():
    """The C plant under tau_fl from the true state: y(t) = y(0) exp(-K_p t)
    up to the zero-order hold, whose error shrinks with T."""
    kp = 2.0
    g = fl_gains(kp)
    pp = ffi.new("fr_plant_params *")
    pp.model = P[0]
    pp.substeps, pp.counts_per_rev, pp.tau_max_nm = 4, 0, 100.0
    errs = []
    for T in (1e-3, 1e-4):
        pp.x0 = [0.0, 0.05, 0.0, 0.0]
        pl = ffi.new("fr_plant *")
        lib.fr_plant_init(pl, pp)
        y = ffi.new("double *")
        ys, ts = [], []
        for k in range(int(round(2.0 / T)) + 1):
            t = k * T
            qd1, dqd1, ddqd1 = math.sin(t), math.cos(t), -math.sin(t)
            x = list(pl.x)
            tau = lib.fr_fl_step(P, g, ctrl_in_struct(x[:2], x[2:], qd1, dqd1, ddqd1), y)
            ys.append(y[0])
            ts.append(t)
            lib.fr_plant_step(pl, tau, T)
        ys, ts = np.array(ys), np.array(ts)
        errs.append(np.max(np.abs(ys - ys[0] * np.exp(-kp * ts))) / abs(ys[0]))
    assert errs[0] < 2e-2
    assert errs[1] < errs[0] / 5  # first order in T


def test_backward_difference_velocity(rng):
    vp = ffi.new("fr_vel_params *")
    vp.method = lib.FR_VEL_DIFFERENCE
    s = ffi.new("fr_vel_state *")
    assert lib.fr_vel_init(s, vp, 1e-3) == 0
    ref = npref.DiffRef(1e-3)
    dq = ffi.new("double[2]")
    for k in range(200):
        q = rng.uniform(-1, 1, size=2)
        lib.fr_vel_step(s, list(q), dq)
        r = ref.step(q)
        assert rel_close(list(dq), r, atol_scale=1e-9)
        if k == 0:
            assert list(dq) == [0.0, 0.0]  # q_{-1} := q_0


def test_filtered_velocity(rng):
    vp = ffi.new("fr_vel_params *")
    vp.method, vp.cutoff_hz = lib.FR_VEL_FILTERED, 40.0
    s = ffi.new("fr_vel_state *")
    assert lib.fr_vel_init(s, vp, 1e-3) == 0
    ref = npref.FilteredDiffRef(1e-3, 40.0)
    dq = ffi.new("double[2]")
    for _ in range(300):
        q = rng.uniform(-1, 1, size=2)
        lib.fr_vel_step(s, list(q), dq)
        assert rel_close(list(dq), ref.step(q), atol_scale=1e-9)
    vp.cutoff_hz = 0.0
    assert lib.fr_vel_init(s, vp, 1e-3) == lib.FR_EINVAL


def test_sine_reference_and_its_derivatives(rng):
    r = ffi.new("fr_ref_params *")
    r.shape, r.amplitude_rad, r.omega_rad_s, r.offset_rad = lib.FR_REF_SINE, 0.8, 2.5, 0.0
    out = ffi.new("fr_ref_out *")
    for t in rng.uniform(0, 20, size=50):
        lib.fr_ref_eval(r, t, out)
        ref = npref.sine_ref(t, 0.8, 2.5)
        assert rel_close([out.qd1, out.dqd1, out.ddqd1], ref, atol_scale=1e-12)


def test_blended_reference_is_smooth_and_reaches_full_amplitude():
    """fr_ref_blend from a constant 0 into sin(2.5 t): the smooth start."""
    r = ffi.new("fr_ref_params *")
    r.shape, r.amplitude_rad, r.omega_rad_s = lib.FR_REF_SINE, 1.0, 2.5
    hold = ffi.new("fr_ref_params *")
    hold.shape = lib.FR_REF_CONSTANT
    out = ffi.new("fr_ref_out *")
    ramp = 2.0
    T = 1e-4
    ts = np.arange(0, 4.0, T)
    vals = []
    for t in ts:
        lib.fr_ref_blend(hold, r, 0.0, ramp, t, out)
        vals.append((out.qd1, out.dqd1, out.ddqd1))
    v = np.array(vals)
    assert v[0].tolist() == [0.0, 0.0, 0.0]  # no kick at engagement: de1(0) = 0
    # derivatives agree with numerical differentiation of the value
    assert np.allclose(np.gradient(v[:, 0], T)[5:-5], v[5:-5, 1], atol=1e-5)
    assert np.allclose(np.gradient(v[:, 1], T)[5:-5], v[5:-5, 2], atol=1e-3)
    after = ts >= ramp
    assert np.allclose(v[after, 0], np.sin(2.5 * ts[after]), atol=1e-12)
