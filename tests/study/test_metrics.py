"""The indexes of Tables II and III on signals with known integrals."""

from __future__ import annotations

import numpy as np
import pytest

from furuta_rt.engine import metrics


def test_constant_errors_give_exact_indexes():
    t = np.arange(0, 15001) * 1e-3
    e1 = np.full_like(t, 0.2)
    e2 = np.full_like(t, -0.1)
    tau = np.full_like(t, 0.5)
    s = metrics.indexes(t, e1, e2, tau, 8.71, 15.0)
    span = 15.0 - 8.71
    assert s["mav_e"] == pytest.approx(0.3, rel=1e-12)
    assert s["rms_e"] == pytest.approx(np.sqrt(0.05), rel=1e-12)
    assert s["rms_tau"] == pytest.approx(0.5, rel=1e-12)
    assert s["iae"] == pytest.approx(0.3 * span, rel=1e-12)
    # IAE(t) = 0.3 (t - t1): slope 0.3, offset -0.3 t1
    assert s["iae_fit"]["m"] == pytest.approx(0.3, rel=1e-9)
    assert s["iae_fit"]["b"] == pytest.approx(-0.3 * 8.71, rel=1e-9)


def test_sine_error_integrals():
    t = np.arange(0, 15001) * 1e-3
    e1 = np.sin(t)
    e2 = np.zeros_like(t)
    s = metrics.indexes(t, e1, e2, e1, 0.0, 2 * np.pi)
    # over a period: mean |sin| = 2/pi, mean sin^2 = 1/2 (window ends at the
    # last sample <= 2 pi, so allow the sub-millisecond remainder)
    assert s["mav_e"] == pytest.approx(2 / np.pi, rel=1e-3)
    assert s["rms_e"] == pytest.approx(np.sqrt(0.5), rel=1e-3)


def test_window_includes_both_ends():
    t = np.arange(0, 15001) * 1e-3
    m = metrics.window_mask(t, 9.97, 15.0)
    assert t[m][0] == pytest.approx(9.97) and t[m][-1] == pytest.approx(15.0)
    assert m.sum() == 5031


def test_identities_hold():
    rng = np.random.default_rng(1)
    t = np.arange(0, 15001) * 1e-3
    e1, e2, tau = rng.normal(size=(3, t.size))
    s = metrics.indexes(t, e1, e2, tau, 9.97, 15.0)
    assert s["iae"] == pytest.approx(s["mav_e"] * (15.0 - 9.97), rel=1e-12)
    assert s["ise"] == pytest.approx(s["rms_e"] ** 2 * (15.0 - 9.97), rel=1e-12)


def test_empty_window_is_an_error():
    t = np.arange(0, 100) * 1e-3
    with pytest.raises(ValueError, match="window"):
        metrics.indexes(t, t, t, t, 5.0, 6.0)
