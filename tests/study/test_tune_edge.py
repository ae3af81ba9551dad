"""`tune` says when its result sits on the edge of the search box (the best
may lie outside it); it did not."""

from __future__ import annotations

from furuta_rt.study import tune


def test_a_value_on_an_edge_is_named_with_a_wider_box():
    keys = ["controller.fl.kp", "controller.fl.delta1"]
    bounds = [(0.5, 8.0), (1.0, 20.0)]
    notes = tune.edge_notes({"controller.fl.kp": 7.99, "controller.fl.delta1": 5.0}, keys, bounds)
    (n,) = notes
    assert n.startswith("controller.fl.kp = 7.99 is on the upper edge of the search box (8)")
    assert "--bounds controller.fl.kp=0.5:16" in n
    (n,) = tune.edge_notes({"controller.fl.kp": 0.5, "controller.fl.delta1": 5.0}, keys, bounds)
    assert "lower edge" in n and "--bounds controller.fl.kp=0.25:8" in n


def test_a_value_inside_the_box_is_no_note():
    assert tune.edge_notes({"controller.fl.kp": 2.0}, ["controller.fl.kp"], [(0.5, 8.0)]) == []
