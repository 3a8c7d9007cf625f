"""What hope-train and hope-predict check before any work, so a bad option or file costs one line and no time.

- Every config value has its type and range checked where the config is built (`train_config`, `HopeConfig`).
- The model the options describe is built on the meta device (no memory is allocated) and run on a meta batch:
  options that do not make a model, make one of more than MAX_PARAMETERS parameters, or one whose forward pass fails
  on shapes, are refused naming them (`dry_build`).
- Weight files given as inputs (`--pretrained`, `regnet_pretrained_file`) are opened the way the model will open
  them, tensors only: a pickle that would run code, a damaged or foreign file is refused (`check_weights_file`).
- The run directory: a new run never overwrites another run's files (`check_run_dir`).
All of them raise ValueError (the tools' exit 1, docs/BAD_INPUT.md).
"""

from __future__ import annotations

import logging
from pathlib import Path

log = logging.getLogger(__name__)

MAX_PARAMETERS = 1_000_000_000  # the paper's HOPE-Swin has ~150 M
# The files a training run writes in its directory (hope_model.training.train), and the patterns of the per-rank logs.
RUN_FILES = ("config.json", "metrics.jsonl", "last.pt", "best.pt", "swa.pt")
RUN_FILE_PATTERNS = ("samples-rank*.jsonl",)


def _reason(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text[:300]}{'...' if len(text) > 300 else ''}"


def check_weights_file(path: str | Path, what: str) -> Path:
    """`path`, once it has opened as tensors without running code: a .safetensors file by its header, any other
    (a torch .pth / .bin) with torch.load(weights_only=True), as timm opens them.

    Raises:
        ValueError: missing, not a regular file, or not a file of tensors (a pickle of other objects is never
            run: it is refused).
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{what} {p}: {'not a regular file' if p.exists() else 'no such file'}")
    if p.name.endswith(".safetensors"):
        try:
            from safetensors import safe_open

            with safe_open(str(p), framework="pt", device="cpu") as f:
                f.keys()
        except Exception as e:  # safetensors raises its own types for a damaged header
            raise ValueError(f"{what} {p}: not a readable safetensors file ({_reason(e)})") from None
        return p
    import pickle

    import torch

    try:
        try:
            torch.load(p, map_location="cpu", weights_only=True, mmap=True)  # mmap: the tensors are not read
        except RuntimeError as e:
            if "mmap" not in str(e):
                raise
            torch.load(p, map_location="cpu", weights_only=True)  # the legacy (non-zip) format cannot be mapped
    except (pickle.UnpicklingError, RuntimeError) as e:
        if "weights_only" in str(e) or isinstance(e, pickle.UnpicklingError):
            raise ValueError(f"{what} {p}: holds pickled objects that are not tensors; refused without running "
                             "them (only files of tensors are loaded)") from None
        raise ValueError(f"{what} {p}: not a readable weights file ({_reason(e)})") from None
    except Exception as e:  # torch raises several types for a damaged or foreign file
        raise ValueError(f"{what} {p}: not a readable weights file ({_reason(e)})") from None
    return p


def dry_build(model_args: dict) -> int:
    """The parameter count of the model `model_args` make, built on the meta device (no memory for the model; a
    pretrained file is read and checked against it as the real build does, so weights of other keys or shapes fail
    here).

    Raises:
        ValueError: the options make no model (naming the builder's complaint), one of more than MAX_PARAMETERS
            parameters, one whose forward pass fails on shapes, or pretrained weights that do not fit it.
    """
    import torch

    from ..model.registry import PRETRAINED_FIELDS, create_model, without_pretrained

    args = dict(model_args)
    if any(args.get(k) for k in PRETRAINED_FIELDS):  # the file against the meta model: keys and shapes
        try:
            with torch.device("meta"):
                create_model(**args)
        except (ValueError, OSError):
            raise
        except Exception as e:  # loading the values needs real tensors: past the checks of keys and shapes
            if "meta" not in str(e).lower():
                raise ValueError(f"the pretrained weights do not fit the model {_options(args)} "
                                 f"({_reason(e)})") from None
    args = without_pretrained(args)
    try:
        with torch.device("meta"):
            model = create_model(**args)
    except ValueError:
        raise
    except Exception as e:  # timm and torch say "does not build" with RuntimeError, AssertionError, TypeError ...
        raise ValueError(f"the model options {_options(args)} do not build a model ({_reason(e)})") from None
    n = sum(p.numel() for p in model.parameters())
    if n > MAX_PARAMETERS:
        raise ValueError(f"the model options {_options(args)} make a model of {n / 1e9:.1f} billion parameters "
                         f"(more than {MAX_PARAMETERS / 1e9:g} billion: the paper's has 0.15)")
    try:  # shapes that only meet in the forward pass (heads that do not divide a width): on meta tensors too
        with torch.no_grad():
            model.eval()(_meta_batch(args.get("grid", "paper")))
    except Exception as e:
        if "meta" not in str(e).lower():  # a data-dependent step (the sparse path) cannot run on meta tensors
            raise ValueError(f"the model options {_options(args)} do not make a working model: its forward pass "
                             f"fails ({_reason(e)})") from None
    return n


def _meta_batch(grid: str) -> dict:
    """A one-sample batch of the model's inputs at `grid`, as meta tensors (shapes only)."""
    import torch

    from occflow_data.schema.channels import INPUT_2D_CHANNELS, INPUT_3D_FEATURES
    from occflow_data.schema.grids import get_grid

    size = get_grid(grid).input_size
    meta = torch.device("meta")
    return {"input_2d": torch.empty(1, len(INPUT_2D_CHANNELS), size, size, device=meta),
            "input_3d_coords": torch.empty(8, 4, dtype=torch.int32, device=meta),
            "input_3d_feats": torch.empty(8, len(INPUT_3D_FEATURES), device=meta)}


def _options(args: dict) -> str:
    text = ", ".join(f"{k}={v!r}" for k, v in args.items())
    return f"({text[:240]}{'...' if len(text) > 240 else ''})"


def check_run_dir(out: str | Path, resume: bool) -> None:
    """A new run (no `resume`) must not overwrite another run's files: ValueError naming those `out` holds.

    An empty or missing directory, or one of other files only, is fine (they are left alone).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: not a directory")
    if resume or not out.is_dir():
        return
    present = [n for n in RUN_FILES if (out / n).exists()]
    present += sorted(p.name for pattern in RUN_FILE_PATTERNS for p in out.glob(pattern))
    if present:
        raise ValueError(f"--out {out} already holds a training run ({', '.join(present)}): --resume continues it, "
                         "another --out starts a new one; nothing was changed")


def preflight_train(cfg) -> None:
    """Everything `hope_model.training.train.train(cfg)` would refuse late, refused now (see the module docstring)."""
    from occflow_data.dataset.metadata import dataset_grid

    from ..model.registry import model_config
    from .shards import shard_dirs

    check_run_dir(cfg.out, cfg.resume)
    overrides = cfg.model.overrides
    for key in ("swin_pretrained_file", "regnet_pretrained_file"):
        if overrides.get(key):
            check_weights_file(overrides[key], "--pretrained" if key == "swin_pretrained_file" else key)
    if cfg.resume and (Path(cfg.out) / "last.pt").is_file():
        return  # the checkpoint's own model (train checks it fits this run)
    dirs = shard_dirs(cfg.data.shards)
    grid = cfg.model.grid or dataset_grid(dirs[0])
    model_config(cfg.model.variant, cfg.model.preset, grid, **overrides)
    dry_build(dict(variant=cfg.model.variant, preset=cfg.model.preset, grid=grid, **overrides))
