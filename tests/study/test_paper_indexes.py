"""The six paper experiments give the indexes `furuta-rt run` printed before
the package was reorganised, to the last printed digit (4 decimals): the
behaviour every later change must keep unless it says otherwise."""

from __future__ import annotations

import pytest
from conftest import CONFIGS

from furuta_rt import config
from furuta_rt.engine import experiment

#: MAV{e}, RMS{e}, RMS{tau}, IAE(t2), ISE(t2), IAE fit m, b, ISE fit m, b as printed
PRINTED = {
    "fl-slow": (0.0867, 0.0765, 0.6695, 0.5455, 0.0368, 0.0892, -0.7938, 0.0061, -0.0551),
    "fl-fast": (0.3649, 0.3094, 0.8503, 1.8356, 0.4815, 0.3704, -3.7346, 0.0976, -0.9883),
    "pid-slow": (0.1305, 0.1205, 0.8096, 0.8207, 0.0913, 0.1281, -1.1576, 0.0138, -0.1277),
    "pid-fast": (0.6108, 0.5279, 0.9973, 3.0721, 1.4018, 0.6071, -6.1245, 0.2751, -2.795),
    "ot-slow": (0.0816, 0.0719, 0.6312, 0.5133, 0.0325, 0.0814, -0.7049, 0.0053, -0.0463),
    "ot-fast": (0.4036, 0.3331, 0.9221, 2.0302, 0.558, 0.4095, -4.119, 0.1131, -1.143),
}


@pytest.mark.parametrize("name", sorted(PRINTED))
def test_paper_experiment_indexes_are_unchanged(name):
    ix = experiment.free_run(config.load_config(CONFIGS / "paper" / f"{name}.yaml")).indexes
    got = (
        ix["mav_e"],
        ix["rms_e"],
        ix["rms_tau"],
        ix["iae"],
        ix["ise"],
        ix["iae_fit"]["m"],
        ix["iae_fit"]["b"],
        ix["ise_fit"]["m"],
        ix["ise_fit"]["b"],
    )
    assert tuple(f"{x:.4f}" for x in got) == tuple(f"{x:.4f}" for x in PRINTED[name])
