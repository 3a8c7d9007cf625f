"""Pretrained encoder weights from a local file: where the SwinV2-T checkpoint comes from, how it is checked and
loaded, and when to warn.

Nothing is downloaded at run time. The file is timm's `swinv2_tiny_window16_256.ms_in1k` weights, published on the
Hugging Face hub as `timm/swinv2_tiny_window16_256.ms_in1k` (`model.safetensors`; `pytorch_model.bin` holds the same
tensors). Given with `--pretrained PATH` (HopeConfig.swin_pretrained_file), it is adapted the way timm adapts any
checkpoint (`load_encoder_weights`): timm's own checkpoint filter of the architecture (for SwinV2
`resample_patch_embed` resizes the 4x4 patch-embedding kernel to 2x2, bicubic, anti-aliased, and the
relative-position buffers are dropped: the encoder rebuilds them for its window), then `adapt_input_conv` turns its
3 input channels into 98 (the RGB kernel repeated and scaled by 3/98). Unlike timm's features_only loading, which
is not strict (a file whose keys carry another prefix loads nothing and says nothing), every other key must match
the encoder by name and shape: only the parts the feature extractor drops (the classifier head, SwinV2's final
norm) and the rebuilt buffers may be absent or left over. The file's SHA-256 is computed on every load, checked
against a pinned one, and reported with the count of tensors that differ from the encoder's random init.
"""

from __future__ import annotations

import hashlib
import logging
import re
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

log = logging.getLogger(__name__)

SWIN_HF_HUB_ID = "timm/swinv2_tiny_window16_256.ms_in1k"
SWIN_HF_FILE = "model.safetensors"


def sha256_file(path: str | Path, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes (compare with the hub's 'SHA256' of the file, or `sha256sum`)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def checked_file_digest(
    path: str | Path, expected_sha256: str | None = None, what: str = "swin_pretrained_file"
) -> tuple[Path, str]:
    """(path, SHA-256) of an existing pretrained file; its SHA-256 must equal `expected_sha256` when that is given.

    Raises:
        ValueError: the file does not exist, or its SHA-256 differs from the expected one (one line).
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{what} {str(p)!r} does not exist; nothing is downloaded at run time (docs/MODEL.md says "
                         "where the file comes from)")
    got = sha256_file(p)
    if expected_sha256 and got != expected_sha256.lower():
        raise ValueError(f"{p}: SHA-256 is {got}, expected {expected_sha256.lower()}: not the checkpoint the "
                         "config names (a partial download or another file)")
    return p, got


# Buffers timm computes from the window size when it builds SwinV2 (its checkpoint filter drops them from files).
REBUILT_BUFFERS = ("relative_position_index", "relative_coords_table", "attn_mask")
_FLATTENED = re.compile(r"^([A-Za-z_]+?)_(\d+)\.")  # features_only flattens Sequential children: layers_2. = layers.2.


class PretrainedMismatchError(ValueError):
    """A pretrained file that is not a checkpoint of the encoder's architecture (keys or shapes differ)."""


@dataclass(frozen=True)
class LoadedWeights:
    """What a pretrained file put into an encoder: the run's log and config.json say which weights it started from."""

    encoder: str  # "swin" or "regnet"
    file: str
    sha256: str
    tensors_loaded: int
    adapted: tuple[str, ...]  # keys changed by the documented adaptation (patch / stem kernel, input channels)
    not_used: tuple[str, ...]  # file keys the feature extractor drops (classifier head, final norm) or rebuilds
    tensors_changed: int  # loaded tensors whose values differ from the encoder's own random init
    tensors_compared: int

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    def summary(self) -> str:
        """One log line."""
        return (f"{self.encoder} weights from {self.file} (sha256 {self.sha256}): {self.tensors_loaded} tensors "
                f"loaded by name and shape ({len(self.adapted)} adapted: {', '.join(self.adapted) or 'none'}; "
                f"{len(self.not_used)} in the file not used: {', '.join(self.not_used) or 'none'}); "
                f"{self.tensors_changed} of {self.tensors_compared} differ from a fresh random init")


def checkpoint_key(features_key: str) -> str:
    """The full-model key of a timm features_only key (its Sequential stages are flattened: layers_2 -> layers.2)."""
    return _FLATTENED.sub(r"\1.\2.", features_key)


def timm_model_keys(name: str, **kwargs) -> set[str]:
    """State-dict keys of the whole timm model `name` (classifier included), built on the meta device: no memory."""
    import timm

    with torch.device("meta"):
        return set(timm.create_model(name, pretrained=False, **kwargs).state_dict())


def _examples(keys: list[str], n: int = 4) -> str:
    return ", ".join(keys[:n]) + (f" and {len(keys) - n} more" if len(keys) > n else "")


def _common_prefix(keys: list[str]) -> str:
    first = {k.split(".", 1)[0] for k in keys}
    return f"{first.pop()}." if len(first) == 1 and len(keys) > 1 else ""


def load_encoder_weights(
    body: nn.Module,
    path: str | Path,
    *,
    encoder: str,
    model_keys: set[str],
    in_chans: int,
    filter_fn: Callable[[dict, nn.Module], dict] | None = None,
    expected_sha256: str | None = None,
    what: str = "pretrained file",
) -> LoadedWeights:
    """Load a timm checkpoint file into a features_only `body`, strictly; see the module docstring.

    Args:
        body: the timm features_only model (random init) the weights go into.
        model_keys: `timm_model_keys` of the whole model: the keys beyond `body`'s are the ones the feature
            extractor drops, which the file may hold unused.
        in_chans: the encoder's input channels (the file's first convolution is adapted from its own).
        filter_fn: timm's checkpoint filter of the architecture (state dict, model) -> state dict.

    Raises:
        ValueError: a missing file, a SHA-256 other than `expected_sha256` (one line each);
        PretrainedMismatchError: keys missing or unexpected, or shapes that do not fit after the adaptation,
            named in the message; or a file whose weights all equal the random init.
    """
    from timm.models import load_state_dict
    from timm.models._manipulate import adapt_input_conv

    p, digest = checked_file_digest(path, expected_sha256, what)
    raw = load_state_dict(str(p))
    state = dict(filter_fn(raw, body)) if filter_fn is not None else dict(raw)
    adapted = [k for k in state if k in raw and state[k].shape != raw[k].shape]
    first_conv = (getattr(body, "pretrained_cfg", None) or {}).get("first_conv")
    targets = {checkpoint_key(k): k for k in body.state_dict()}
    own = body.state_dict()
    if first_conv and f"{first_conv}.weight" in state and f"{first_conv}.weight" in targets:
        k = f"{first_conv}.weight"
        w = state[k]
        if w.ndim == 4 and w.shape[1] != in_chans:
            state[k] = adapt_input_conv(in_chans, w, base_chans=w.shape[1])
            adapted.append(k)

    def rebuilt(k: str) -> bool:
        return any(b in k for b in REBUILT_BUFFERS)

    dropped_by_features = model_keys - set(targets)
    missing = sorted(k for k in targets if k not in state and not rebuilt(k))
    unexpected = sorted(k for k in state if k not in targets and k not in dropped_by_features and not rebuilt(k))
    shapes = sorted(f"{k} {tuple(state[k].shape)} (encoder {tuple(own[targets[k]].shape)})"
                    for k in state if k in targets and state[k].shape != own[targets[k]].shape)
    if missing or unexpected or shapes:
        problems = []
        if missing:
            problems.append(f"{len(missing)} of the encoder's keys are missing ({_examples(missing)})")
        if unexpected:
            prefix = _common_prefix(unexpected)
            hint = f"; every unexpected key starts with {prefix!r}: strip it" if prefix and missing else ""
            problems.append(f"{len(unexpected)} keys are not the encoder's ({_examples(unexpected)}){hint}")
        if shapes:
            problems.append(f"{len(shapes)} shapes do not fit after the adaptation ({_examples(shapes, 3)})")
        raise PretrainedMismatchError(f"{p}: not a checkpoint of this {encoder} encoder: " + "; ".join(problems))

    loading = {targets[k]: v for k, v in state.items() if k in targets and not rebuilt(k)}
    before = {k: own[k].detach().clone() for k in loading if own[k].is_floating_point()}
    result = body.load_state_dict(loading, strict=False)
    leftover = [k for k in result.missing_keys if not rebuilt(k)]
    if leftover or result.unexpected_keys:  # cannot happen after the checks above; never load half a file quietly
        raise PretrainedMismatchError(f"{p}: loading left {_examples(leftover + list(result.unexpected_keys))}")
    after = body.state_dict()
    changed = sum(not torch.equal(before[k], after[k]) for k in before)
    if before and changed == 0:
        raise PretrainedMismatchError(f"{p}: every weight equals the {encoder} encoder's random init: the file holds "
                                      "no trained weights")
    not_used = sorted(k for k in state if k not in targets)
    return LoadedWeights(encoder, str(p), digest, len(loading), tuple(sorted(set(adapted))), tuple(not_used),
                         int(changed), len(before))


def missing_pretrained_warning(cfg) -> str | None:
    """The warning for a paper-preset SwinV2 encoder that starts from random weights (None when nothing is missing)."""
    if cfg.preset != "paper" or not cfg.use_swin or cfg.swin_pretrained_file:
        return None
    return (
        "the paper preset's SwinV2-T starts from RANDOM weights: the HOPE report fine-tunes the ImageNet-1K "
        f"checkpoint ({SWIN_HF_HUB_ID}, {SWIN_HF_FILE}); give it with --pretrained PATH "
        "(or model.overrides.swin_pretrained_file), see docs/MODEL.md"
    )


def warn_if_not_pretrained(cfg) -> bool:
    """Log and warn (UserWarning) when `missing_pretrained_warning(cfg)` has something to say; True if it did."""
    message = missing_pretrained_warning(cfg)
    if message is None:
        return False
    log.warning("!" * 20 + " %s " + "!" * 20, message)
    warnings.warn(message, UserWarning, stacklevel=2)
    return True
