"""Every agent config field is documented, and `main.py train --show-config METHOD` lists each one with its
default and its doc (the world model's fields too, for the model-based methods)."""

from __future__ import annotations

import dataclasses

import pytest

import main
from gtr2l.agents import METHODS, agent_class
from gtr2l.agents.idm import IDMParams
from gtr2l.agents.reference import ReferenceParams
from gtr2l.config_docs import field_docs
from gtr2l.models import WorldModelConfig


@pytest.mark.parametrize(
    "config_cls",
    [*(agent_class(m).Config for m in METHODS), WorldModelConfig, IDMParams, ReferenceParams],
    ids=lambda cls: cls.__name__,
)
def test_every_config_field_has_a_docstring(config_cls):
    docs = field_docs(config_cls)
    missing = [f.name for f in dataclasses.fields(config_cls) if not docs.get(f.name, "").strip()]
    assert not missing, (
        f"{config_cls.__name__}: write a docstring under each of {missing} "
        "(a string literal on the line after the field, as WorldModelConfig does)"
    )


@pytest.mark.parametrize("method", list(METHODS))
def test_show_config_lists_every_field_with_its_default_and_doc(method, capsys):
    assert main.main(["train", "--show-config", method]) == 0
    out = capsys.readouterr().out
    config = agent_class(method).Config()
    docs = field_docs(type(config))
    for f in dataclasses.fields(config):
        assert f"  {f.name}: {f.type} = {getattr(config, f.name)!r}\n" in out, f.name
        assert " ".join(docs.get(f.name, "(undocumented)").split()[:4]) in " ".join(out.split()), f.name
    has_model = hasattr(agent_class(method), "world_model_config")
    assert ("world_model: WorldModelConfig" in out) == has_model
    if has_model:
        for f in dataclasses.fields(WorldModelConfig):
            assert f"  {f.name}: {f.type} = " in out, f.name


def test_train_help_names_show_config(capsys):
    with pytest.raises(SystemExit):
        main.main(["train", "--help"])
    assert "--show-config METHOD" in capsys.readouterr().out


def test_show_config_gives_the_method_own_world_model_settings(capsys):
    main.main(["train", "--show-config", "smbpo"])
    out = capsys.readouterr().out.split("world_model: WorldModelConfig", 1)[1]
    assert "  game_reasoning: bool = False\n" in out  # SMBPO builds a one-level model
