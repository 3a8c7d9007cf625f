"""The ImageNet-1K SwinV2-T checkpoint the report starts from: where it comes from, how to check it, when to warn.

Nothing is downloaded at run time. The file is timm's `swinv2_tiny_window16_256.ms_in1k` weights, published on the
Hugging Face hub as `timm/swinv2_tiny_window16_256.ms_in1k` (`model.safetensors`; `pytorch_model.bin` holds the same
tensors). Given with `--pretrained PATH` (HopeConfig.swin_pretrained_file), timm loads it into the patch-2,
98-channel encoder the way it adapts any checkpoint: `resample_patch_embed` resizes the 4x4 patch-embedding kernel
to 2x2 (bicubic, anti-aliased, timm's pseudo-inverse resampling), then `adapt_input_conv` turns its 3 input channels
into 98 (the RGB kernel repeated and scaled by 3/98); every other weight loads unchanged, the relative-position
tables are recomputed for the window (16, the checkpoint's own), and the classifier head is not used.
"""

from __future__ import annotations

import hashlib
import logging
import warnings
from pathlib import Path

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


def check_pretrained_file(
    path: str | Path, expected_sha256: str | None = None, what: str = "swin_pretrained_file"
) -> Path:
    """The path of an existing pretrained file, its SHA-256 checked when `expected_sha256` is given.

    Raises:
        ValueError: the file does not exist, or its SHA-256 differs from the expected one.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"{what} {str(p)!r} does not exist; nothing is downloaded at run time (docs/MODEL.md says "
                         "where the file comes from)")
    if expected_sha256:
        got = sha256_file(p)
        if got != expected_sha256.lower():
            raise ValueError(f"{p}: SHA-256 is {got}, expected {expected_sha256.lower()}: not the checkpoint the "
                             "config names (a partial download or another file)")
    return p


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
