"""Training checkpoints: one dict written atomically (occflow_data.atomic), read back without arbitrary pickles.

A checkpoint holds `model` (state dict), `model_args` (what `hope_model.create_model` was called with),
`config` (the resolved TrainConfig as a dict), `code_version`, `optimizer`, `scaler`, `step`, `data` (epoch, batch
in epoch, seed, batch size, world size), `rng` (per-rank RNG states), `best` (best validation metric and its step)
and `swa` (the greedy-average state, or None). Loading uses `torch.load(weights_only=True)`: only tensors and plain
containers, so a checkpoint cannot run code.
"""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import torch

from occflow_data.atomic import atomic_open


def save_checkpoint(path: str | Path, state: dict) -> Path:
    """Write `state` to `path` atomically: a reader sees the old file or the complete new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(path) as f:
        torch.save(state, f)
    return path


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """Read a checkpoint written by `save_checkpoint`.

    Raises:
        FileNotFoundError: no file at `path`.
        ValueError: the file is not a checkpoint of this project (no model weights or model args).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises several types for a damaged or foreign file
        raise ValueError(f"{path}: not a readable checkpoint ({type(e).__name__}: {e})") from e
    if not isinstance(state, dict) or "model" not in state or "model_args" not in state:
        raise ValueError(f"{path}: not a hope_model checkpoint (needs 'model' and 'model_args')")
    return state


def capture_rng() -> dict:
    """This process's RNG states (python, numpy, torch CPU and CUDA) as tensors and plain values."""
    np_state = np.random.get_state()
    return {
        "python": random.getstate(),
        "numpy": {"key": torch.from_numpy(np_state[1].astype(np.int64)), "pos": int(np_state[2])},
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
    }


def restore_rng(state: dict) -> None:
    """Inverse of `capture_rng`."""
    py = state["python"]
    random.setstate((py[0], tuple(py[1]), py[2]))
    key = state["numpy"]["key"].numpy().astype(np.uint32)
    np.random.set_state(("MT19937", key, state["numpy"]["pos"], 0, 0.0))
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
