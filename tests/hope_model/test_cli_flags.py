"""hope-train's options are TrainConfig's fields, written once: each flag sets its field, --help shows its default."""

from __future__ import annotations

import pytest

from hope_model.cli import TRAIN_FLAGS, _config_default, resolve_train_config, train_main
from hope_model.training.train_config import TrainConfig


def test_every_flag_names_a_field_and_every_option_is_a_flag_or_a_known_extra():
    for flag in TRAIN_FLAGS:
        _config_default(flag.field)  # AttributeError for a field TrainConfig does not have
    names = {p.name for p in train_main.params}
    assert {f.dest for f in TRAIN_FLAGS} | {"config_file", "model_options", "pretrained", "quiet", "verbose",
                                            "debug"} == names


def test_help_shows_the_config_defaults():
    helps = {p.name: p.help for p in train_main.params}
    assert helps["lr"].endswith(f"[default: {TrainConfig().optim.lr}]")
    assert helps["batch_size"].endswith(f"[default: {TrainConfig().data.batch_size}]")
    assert helps["max_steps"].endswith("[default: 1000]")  # what a run without steps or epochs does
    assert "[default" not in helps["amp"] and "[default" not in helps["epochs"]


@pytest.mark.parametrize("flag", TRAIN_FLAGS, ids=lambda f: f.dest)
def test_each_flag_sets_its_field(flag):
    current = _config_default(flag.field)
    if flag.dest == "shards":
        value, expected = ("x",), "x"
    elif isinstance(current, bool) or "/" in flag.decl:
        value = expected = not bool(current)
    elif flag.dest == "variant":
        value = expected = "3d"
    elif flag.dest == "preset":
        value = expected = "paper"
    elif flag.dest in ("max_steps", "epochs"):
        value = expected = 3
    elif flag.dest == "val_shards":
        value = expected = "val"
    elif flag.dest == "device":
        value = expected = "cuda:1"  # a valid value other than the default (values are checked)
    elif isinstance(current, float):
        value = expected = current / 2 + 0.125
    elif isinstance(current, int) or current is None:
        value = expected = 7
    else:
        value = expected = f"{current}-changed"
    flags = {"shards": ("ds",), "out": "o", flag.dest: value}
    cfg = resolve_train_config(None, flags)
    obj = cfg
    for part in flag.field.split("."):
        obj = getattr(obj, part)
    assert obj == expected
