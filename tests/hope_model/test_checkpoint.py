"""Checkpoints: atomic writes, safe loads (no arbitrary pickles), RNG round trips."""

from __future__ import annotations

import pickle
import random

import numpy as np
import pytest
import torch

from hope_model.checkpoint import capture_rng, load_checkpoint, restore_rng, save_checkpoint


def test_round_trip_and_rng(tmp_path):
    random.seed(3)
    np.random.seed(4)
    torch.manual_seed(5)
    rng = capture_rng()
    expected = (random.random(), np.random.rand(), torch.rand(2).tolist())
    state = {"model": {"w": torch.arange(4.0)}, "model_args": {"variant": "swin"}, "rng": [rng], "step": 7}
    path = save_checkpoint(tmp_path / "last.pt", state)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt"]  # no temp file left
    back = load_checkpoint(path)
    assert back["step"] == 7 and torch.equal(back["model"]["w"], torch.arange(4.0))
    restore_rng(back["rng"][0])
    assert (random.random(), np.random.rand(), torch.rand(2).tolist()) == expected


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_refuses_foreign_and_code_carrying_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
    torch.save({"weights": torch.zeros(1)}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a hope_model checkpoint"):
        load_checkpoint(tmp_path / "other.pt")

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    with open(tmp_path / "evil.pt", "wb") as f:
        pickle.dump({"model": Evil(), "model_args": {}}, f)
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "evil.pt")


def test_failed_write_keeps_the_old_checkpoint(tmp_path):
    path = save_checkpoint(tmp_path / "last.pt", {"model": {}, "model_args": {}, "step": 1})

    class Unsaveable:
        def __reduce__(self):
            raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        save_checkpoint(path, {"model": {}, "model_args": {}, "step": 2, "x": Unsaveable()})
    assert load_checkpoint(path)["step"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["last.pt"]
