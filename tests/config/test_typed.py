"""The typed, immutable configuration: generated from the schema, built by
loading, derived only by a replace that validates again."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from furuta_rt import config
from furuta_rt.config import gen
from furuta_rt.config.schema import SCHEMA
from furuta_rt.config.schema import defaults as checked_defaults

FL_FAST = Path(__file__).resolve().parents[2] / "configs" / "paper" / "fl-fast.yaml"


def test_types_module_is_the_generators_output():
    assert gen.TARGET.read_text() == gen.render(), (
        f"furuta_rt/config/types.py is stale: run `{gen.COMMAND}` and commit it"
    )


def _walk(schema, sec, path=""):
    for key, node in schema.items():
        sub = f"{path}.{key}" if path else key
        assert hasattr(sec, key), sub
        if isinstance(node, dict):
            assert isinstance(getattr(sec, key), config.Section), sub
            assert type(getattr(sec, key)).__name__ == gen.class_name(sub)
            _walk(node, getattr(sec, key), sub)
    names = {f.name for f in dataclasses.fields(sec)}
    assert names == set(schema), path


def test_every_schema_key_is_an_attribute_and_nothing_else():
    _walk(SCHEMA, config.defaults())


def test_config_is_frozen_and_lists_are_tuples():
    cfg = config.load_config(FL_FAST)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.loop.period_s = 0.002  # type: ignore[misc]
    assert isinstance(cfg.experiment.window_s, tuple)
    assert isinstance(cfg.controller.pid.k_pd, tuple)
    hash(cfg)  # immutable all the way down


def test_to_dict_is_the_checked_dict_and_json_able():
    assert config.defaults().to_dict() == checked_defaults()
    d = config.load_config(FL_FAST).to_dict()
    assert json.loads(json.dumps(d)) == d
    assert config.validate(d) == config.load_config(FL_FAST)


def test_replace_sets_dotted_keys_and_leaves_the_original():
    base = config.load_config(FL_FAST)
    new = config.replace(base, {"controller.fl.kp": 3, "experiment.window_s": [1, 2]})
    assert new.controller.fl.kp == 3.0 and isinstance(new.controller.fl.kp, float)
    assert new.experiment.window_s == (1.0, 2.0)
    assert base.controller.fl.kp == 2.0
    assert new.model is base.model  # the untouched sections are shared
    assert new == config.load_config(FL_FAST, ["controller.fl.kp=3", "experiment.window_s=[1, 2]"])


@pytest.mark.parametrize(
    "changes, path, what",
    [
        ({"controller.fl.kp": -1}, "controller.fl.kp", "> 0"),
        ({"controller.fl.kpp": 1}, "controller.fl.kpp", "did you mean 'kp'"),
        ({"controller.fl": 1}, "controller.fl", "a key, not a section"),
        ({"loop.pacing": "fast"}, "loop.pacing", "'realtime'"),
        ({"experiment.window_s": [1]}, "experiment.window_s", "a list of 2"),
    ],
)
def test_replace_validates_again_and_names_the_key_path(changes, path, what):
    with pytest.raises(config.ConfigError) as e:
        config.replace(config.defaults(), changes, source="a test")
    assert e.value.path == path
    assert what in str(e.value) and "a test" in str(e.value)


def test_replace_wants_a_config():
    with pytest.raises(TypeError):
        config.replace({"loop": {}}, {"loop.period_s": 0.002})  # type: ignore[arg-type]


def test_typed_lookups_by_kind():
    cfg = config.load_config_text("controller: {kind: pid}\nbackend: {kind: s626}\n")
    assert config.controller_section(cfg) is cfg.controller.pid
    assert config.controller_section(cfg, "fl") is cfg.controller.fl
    assert config.backend_section(cfg) is cfg.backend.s626
    assert config.backend_section(config.defaults()) is None  # sim: plant.*
