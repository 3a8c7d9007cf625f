"""The model registry: presets, one factory per variant, and the single create function.

The registered factories are the one list of variant names: hope-train's --variant offers `list_models()`. A
factory sets the encoder switches (use_swin / use_3d), and the HopeConfig's `variant` is what those say.
"""

from __future__ import annotations

from collections.abc import Callable

from occflow_data.schema.grids import GRID_PRESETS

from .config import HopeConfig

# Preset widths. `paper` follows the report (RegNetX-32GF, SwinV2-T with patch 2 and window 16); the report
# gives no widths for the sparse encoder, BiFPN, latent and decoder, so those are this project's choice.
PRESETS: dict[str, dict] = {
    "paper": dict(),
    # `tiny`: every block of `paper`, small enough to train on a CPU (benchmarks/overfit.py times its steps): a
    # 4-block RegNet of widths 8..64, SwinV2 with one block per stage and window 8, 4..8 sparse channels, width-16
    # aggregator and decoder, an 8-channel ConvLSTM and heads.
    "tiny": dict(
        regnet="regnetx_002",
        regnet_depth=4,
        regnet_w0=8,
        regnet_wa=13.6,
        regnet_wm=2.0,
        regnet_group_size=8,
        regnet_stem_width=8,
        swin_embed_dim=16,
        swin_depths=(1, 1, 1, 1),
        swin_num_heads=(1, 1, 2, 4),
        swin_window_size=8,
        sparse_channels=(4, 4, 8, 8, 8),
        fpn_channels=16,
        bifpn_layers=2,
        latent_channels=4,
        latent_global_channels=8,
        decoder_channels=16,
        decoder_groups=2,
        decoder_dilations=(1, 2),
        lstm_channels=8,
        head_channels=8,
        flow_output_scale=8.0,
    ),
}

_VARIANTS: dict[str, Callable[..., HopeConfig]] = {}


def register_model(fn: Callable[..., HopeConfig]) -> Callable[..., HopeConfig]:
    """Register a variant factory named `hope_<variant>`; a duplicate name raises ValueError."""
    name = fn.__name__.removeprefix("hope_")
    if name in _VARIANTS:
        raise ValueError(f"model variant {name!r} is already registered")
    _VARIANTS[name] = fn
    return fn


def _preset_config(preset: str, grid: str) -> HopeConfig:
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; choose one of {sorted(PRESETS)}")
    if grid not in GRID_PRESETS:
        raise ValueError(f"unknown grid preset {grid!r}; choose one of {sorted(GRID_PRESETS)}")
    return HopeConfig(preset=preset, grid=grid, **PRESETS[preset])


@register_model
def hope_swin(preset: str = "paper", grid: str = "paper", **overrides) -> HopeConfig:
    """HOPE-Swin: RegNet + SwinV2 (patch 2)."""
    return _preset_config(preset, grid).replace(use_swin=True, use_3d=False).replace(**overrides)


@register_model
def hope_3d(preset: str = "paper", grid: str = "paper", **overrides) -> HopeConfig:
    """HOPE-3D: RegNet + the 5-stage sparse 3D encoder."""
    return _preset_config(preset, grid).replace(use_swin=False, use_3d=True).replace(**overrides)


@register_model
def hope_regnet(preset: str = "paper", grid: str = "paper", **overrides) -> HopeConfig:
    """RegNet alone, no second encoder: Table 2's rows before "+swin" / "+ST3D"."""
    return _preset_config(preset, grid).replace(use_swin=False, use_3d=False).replace(**overrides)


PRETRAINED_FIELDS = ("regnet_pretrained_file", "swin_pretrained_file", "swin_pretrained_sha256")


def without_pretrained(model_args: dict) -> dict:
    """`model_args` without the pretrained-weight files: for rebuilding a model whose weights a checkpoint holds."""
    return {k: v for k, v in model_args.items() if k not in PRETRAINED_FIELDS}


def list_models() -> list[str]:
    """Registered variant names, sorted."""
    return sorted(_VARIANTS)


def model_config(variant: str, preset: str = "paper", grid: str = "paper", **overrides) -> HopeConfig:
    """The HopeConfig of `variant` at `preset` and `grid`, with `overrides` (HopeConfig field names) applied."""
    if variant not in _VARIANTS:
        raise ValueError(f"unknown model variant {variant!r}; choose one of {list_models()}")
    return _VARIANTS[variant](preset=preset, grid=grid, **overrides)


def create_model(variant: str, preset: str = "paper", grid: str = "paper", **overrides):
    """Build a HOPE model.

    Args:
        variant: a registered factory (`list_models()`; each factory's docstring says its encoders).
        preset: "tiny" (CPU-sized) or "paper" (the report's sizes).
        grid: input grid preset, "paper" (768x768, 120 m) or "challenge" (256x256, 80 m).
        **overrides: HopeConfig fields, e.g. latent=False, regnet_pretrained_file="regnet.pth".

    Returns:
        A `HopeModel` (torch nn.Module) whose forward(batch) returns the contract's output dict.

    Raises:
        ValueError: unknown variant, preset, grid or override name.
    """
    from .hope import HopeModel

    return HopeModel(model_config(variant, preset, grid, **overrides))
