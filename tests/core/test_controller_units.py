"""A controller is a unit: one module per kind in furuta_rt/controllers/
(found by its KIND, no list to edit), whose fill sees the model, behind its
C operations table."""

from __future__ import annotations

import dataclasses

from conftest import CONFIGS, ROOT

from furuta_rt import config, controllers, params
from furuta_rt.controllers.base import ControllerKind
from furuta_rt.core import lib


def test_every_unit_module_is_in_the_registry_and_nothing_else():
    pkg = ROOT / "furuta_rt" / "controllers"
    units = {p.stem for p in pkg.glob("*.py") if "\nKIND = ControllerKind(" in p.read_text()}
    assert units == set(controllers.REGISTRY)
    for name, k in controllers.REGISTRY.items():
        assert isinstance(k, ControllerKind) and k.name == name
        assert lib.fr_ctrl_known(k.c_kind), name  # its C table is registered


def test_fill_sees_the_model(monkeypatch):
    seen = []
    k = controllers.get("fl")

    def spy(ctrl, section, model):
        seen.append(model)
        k.fill(ctrl, section, model)

    monkeypatch.setitem(controllers.REGISTRY, "fl", dataclasses.replace(k, fill=spy))
    cfg = config.load_config(CONFIGS / "paper" / "fl-fast.yaml", ["model.theta3=0.0051"])
    lp = params.loop_params(cfg)
    (m,) = seen
    assert m.theta == tuple(params.theta(cfg)) and m.theta[2] == 0.0051
    assert m.beta == cfg.model.beta and m.period_s == cfg.loop.period_s
    assert m.reference == cfg.reference  # a design along q_d1(t) needs it (lqr's sine)
    assert lp.ctrl.kind == lib.FR_CTRL_FL and lp.ctrl.fl.delta1 == cfg.controller.fl.delta1


def test_a_kinds_findings_reach_the_checks():
    from furuta_rt.engine import checks

    cfg = config.load_config_text("controller: {kind: pid}\nsafety: {q2_limit_rad: 1.6}\n")
    found = [f for f in checks.findings(cfg) if f.path == "safety.q2_limit_rad"]
    assert any("below the horizontal" in f.allowed for f in found)
    cfg = config.load_config_text("controller: {kind: fl, fl: {delta2: 0.1}}\n")
    (f,) = [f for f in checks.findings(cfg) if f.path == "controller.fl.delta2"]
    assert f.level == "error" and "kappa2" in f.allowed
