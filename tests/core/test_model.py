"""The C model, eqs. (1)-(4), against the independent numpy reference."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import rel_close
from oracle import npref

from furuta_rt.core import ffi, lib, params_struct

THETA = npref.THETA_PAPER
P = params_struct(THETA, npref.BETA)


def random_states(rng, n=300):
    q = rng.uniform(-np.pi, np.pi, size=(n, 2))
    dq = rng.uniform(-20, 20, size=(n, 2))
    # include slow speeds, where tanh(beta dq) is not saturated
    dq[: n // 3] *= 0.005
    return q, dq


def c_vec(fn, *args, n=2):
    out = ffi.new(f"double[{n}]")
    fn(P, *args, out)
    return np.array(list(out))


def test_M_C_g_fv_fc_match_numpy(rng):
    for q, dq in zip(*random_states(rng)):
        q, dq = list(q), list(dq)
        assert rel_close(c_vec(lib.fr_model_M, q, n=4), npref.M(THETA, q).ravel())
        assert rel_close(c_vec(lib.fr_model_C, q, dq, n=4), npref.C(THETA, q, dq).ravel())
        assert rel_close(c_vec(lib.fr_model_g, q), npref.g(THETA, q))
        assert rel_close(c_vec(lib.fr_model_fv, dq), npref.fv(THETA, dq))
        assert rel_close(c_vec(lib.fr_model_fc, dq), npref.fc(THETA, npref.BETA, dq))


def test_fz_gz_match_numpy(rng):
    for q, dq in zip(*random_states(rng)):
        fz, gz = ffi.new("double[2]"), ffi.new("double[2]")
        lib.fr_model_fz_gz(P, list(q), list(dq), fz, gz)
        # f_z is a difference of terms: compare against the size of the terms
        ref_fz = npref.fz(THETA, npref.BETA, q, dq)
        assert rel_close(list(fz), ref_fz, atol_scale=1e-9)
        assert rel_close(list(gz), npref.gz(THETA, q))


def test_accel_satisfies_equation_1(rng):
    """M ddq + C dq + g + f_v + f_c = [tau, 0] with the C accelerations."""
    for q, dq in zip(*random_states(rng, 100)):
        tau = rng.uniform(-2, 2)
        ddq = c_vec(lambda p, out: lib.fr_model_accel(p, list(q), list(dq), tau, out))
        lhs = (
            npref.M(THETA, q) @ ddq
            + npref.C(THETA, q, dq) @ dq
            + npref.g(THETA, q)
            + npref.fv(THETA, dq)
            + npref.fc(THETA, npref.BETA, dq)
        )
        assert np.allclose(lhs, [tau, 0.0], rtol=0, atol=1e-12)


def test_other_parameters_flow_through(rng):
    """theta and beta come from the struct, not from constants in C."""
    theta = THETA * rng.uniform(0.5, 1.5, size=9)
    p = params_struct(theta, 37.0)
    q, dq = [0.3, -0.2], [1.0, 0.01]
    fz, gz = ffi.new("double[2]"), ffi.new("double[2]")
    lib.fr_model_fz_gz(p, q, dq, fz, gz)
    assert rel_close(list(fz), npref.fz(theta, 37.0, q, dq), atol_scale=1e-9)
    assert rel_close(list(gz), npref.gz(theta, q))


@pytest.mark.parametrize("cpr", [0, 1000, 4000])
def test_quantize_matches_numpy(rng, cpr):
    for q in rng.uniform(-7, 7, size=200):
        assert lib.fr_quantize(q, cpr) == pytest.approx(float(npref.quantize(q, cpr)), abs=1e-15)


def _plant_against_numpy(rng, speed, substeps):
    """10 random starts within +-speed, 20 ticks of random torques each: the
    C plant at `substeps` RK4 substeps per 1 ms tick against numpy's RK4."""
    pp = ffi.new("fr_plant_params *")
    pp.model = P[0]
    pp.substeps = substeps
    pp.counts_per_rev = 0
    pp.tau_max_nm = 100.0
    pl = ffi.new("fr_plant *")
    for _ in range(10):
        x0 = [*rng.uniform(-3, 3, size=2), *rng.uniform(-speed, speed, size=2)]
        pp.x0 = x0
        assert lib.fr_plant_init(pl, pp) == 0
        x = np.array(x0)
        for _ in range(20):
            tau = rng.uniform(-1, 1)
            lib.fr_plant_step(pl, tau, 1e-3)
            x = npref.rk4_step(THETA, npref.BETA, x, tau, 1e-3, substeps)
        assert rel_close(list(pl.x), x, atol_scale=1e-9)


@pytest.mark.parametrize("speed", [0.01, 1.0, 5.0, 40.0, 80.0, 150.0, 400.0])
def test_plant_rk4_matches_numpy(rng, speed):
    """The plant carries sin/cos q2 through a tick by angle addition (a
    series up to 0.005 rad per stage, sincos above, i.e. beyond 50-100
    rad/s): slow and fast pendulums alike match numpy's RK4 over 20 ticks."""
    _plant_against_numpy(rng, speed, 10)


@pytest.mark.parametrize("speed", [3.0, 8.0, 20.0, 50.0, 90.0, 150.0])
def test_plant_rk4_one_substep_matches_numpy(rng, speed):
    """At one RK4 substep per 1 ms tick (the environments') a stage turns q2
    by up to 0.5-1 ms of its speed: the longer series (0.005-0.1 rad, up to
    100 rad/s) and sincos beyond match numpy's RK4 over 20 ticks."""
    _plant_against_numpy(rng, speed, 1)


def test_plant_saturates_torque():
    pp = ffi.new("fr_plant_params *")
    pp.model = P[0]
    pp.substeps, pp.counts_per_rev, pp.tau_max_nm = 10, 0, 0.5
    pp.x0 = [0.0] * 4
    a, b = ffi.new("fr_plant *"), ffi.new("fr_plant *")
    lib.fr_plant_init(a, pp)
    lib.fr_plant_init(b, pp)
    lib.fr_plant_step(a, 5.0, 1e-3)
    lib.fr_plant_step(b, 0.5, 1e-3)
    assert list(a.x) == list(b.x)
    ref = npref.rk4_step(THETA, npref.BETA, [0.0] * 4, 0.5, 1e-3, 10)
    assert rel_close(list(a.x), ref, atol_scale=1e-9)


def test_plant_rejects_bad_parameters():
    pp = ffi.new("fr_plant_params *")
    pp.model = P[0]
    pp.substeps, pp.counts_per_rev, pp.tau_max_nm = 0, 0, 1.0
    assert lib.fr_plant_init(ffi.new("fr_plant *"), pp) == lib.FR_EINVAL


def test_coulomb_tanh_on_every_branch():
    """f_c's tanh(beta dq) is computed three ways (a rational function up to
    |beta dq| = ln(3)/2, exp up to 20, +-1 beyond): each within 1e-15 of
    numpy's tanh, also at and next to the joins."""
    j = np.log(3) / 2
    x = np.concatenate(
        [
            np.linspace(-25, 25, 20001),
            np.geomspace(1e-12, 0.6, 2000),
            [j, -j, 20.0, -20.0, 1e-300, 0.0],
            np.nextafter(j, [0, 1]),
            np.nextafter(20.0, [0, 30]),
        ]
    )
    for bx in x:
        fc = c_vec(lib.fr_model_fc, [bx / npref.BETA, bx / npref.BETA])
        want = THETA[7] * np.tanh(bx)
        assert abs(fc[0] - want) <= 1e-15 * abs(want) + 1e-300, bx
