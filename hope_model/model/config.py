"""HopeConfig: the one dataclass that builds a HOPE model and its losses (HOPE report, SPEC §8)."""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, fields

from occflow_data.dataclass_dicts import Range, check_known_keys, check_values

SPARSE_BACKENDS = ("auto", "dense", "spconv")
TRACED_FLOW_BOUNDS = ("probability", "clip")
LATENT_SAMPLES = ("present", "future")

# The range of every number of a HopeConfig (docs/BAD_INPUT.md, "Values checked before any work"): far beyond
# the presets, so only a typo or a crafted file is refused; a value of the wrong type or not finite is refused too.
CHANNELS = Range(1, 4096)
WEIGHT = Range(0.0, 1e6)
VALUE_RANGES = {
    "tta_weight": Range(0.0, 1.0),
    "regnet_depth": Range(1, 64), "regnet_w0": Range(8, 4096), "regnet_wa": Range(0.0, 4096.0),
    "regnet_wm": Range(1.0, 16.0, lo_open=True), "regnet_group_size": CHANNELS, "regnet_stem_width": CHANNELS,
    "swin_patch_size": Range(1, 16), "swin_window_size": Range(1, 64), "swin_embed_dim": CHANNELS,
    "swin_depths": Range(1, 64), "swin_num_heads": Range(1, 256), "sparse_channels": CHANNELS,
    "fpn_channels": CHANNELS, "bifpn_layers": Range(1, 16), "latent_channels": CHANNELS,
    "latent_global_channels": CHANNELS, "latent_flow_scale": Range(0.0, 1e6, lo_open=True),
    "decoder_channels": Range(2, 4096), "decoder_groups": CHANNELS, "decoder_dilations": Range(1, 64),
    "lstm_channels": CHANNELS, "head_channels": CHANNELS, "flow_output_scale": Range(0.0, 1e6, lo_open=True),
    "occ_weight": WEIGHT, "flow_weight": WEIGHT, "traced_weight": WEIGHT, "prob_weight": WEIGHT,
    "observed_weight": WEIGHT, "occluded_weight": WEIGHT, "traced_ce_weight": WEIGHT, "traced_focal_weight": WEIGHT,
    "traced_flow_floor": Range(0.0, 1.0, hi_open=True), "focal_alpha": Range(-1.0, 1.0),
    "focal_gamma": Range(0.0, 100.0),
}
_SHA256 = re.compile(r"[0-9a-fA-F]{64}")


def variant_name(use_swin: bool, use_3d: bool) -> str:
    """The name of the encoders beside the RegNet: "swin", "3d", "swin+3d", or "regnet" for the RegNet alone."""
    return "+".join(name for name, on in (("swin", use_swin), ("3d", use_3d)) if on) or "regnet"


@dataclass(frozen=True)
class HopeConfig:
    """Every option of a HOPE model: the Table-2 switches, the widths of each block and the loss weights.

    Build one with `hope_model.model.registry.model_config(variant, preset, grid, **overrides)`; `to_dict()` /
    `from_dict()` round-trip it through a checkpoint. Its `variant` is no field: the encoder switches `use_swin` /
    `use_3d` name it.
    """

    preset: str = "paper"
    grid: str = "paper"
    # Waypoints the decoder unrolls and the heads predict: the dataset's (metadata.json grid.num_waypoints, 8 for
    # WOMD, 6 for Argoverse 2). None: the grid preset's timeline (what a checkpoint from before this field holds).
    num_waypoints: int | None = None

    # Table 2 switches.
    focal: bool = True  # focal occupancy loss, else binary cross-entropy
    traced: bool = True  # the traced (flow-grounded) loss
    enriched_inputs: bool = True  # all 98 input channels, else only occupancy + road_all (others zeroed)
    latent: bool = True  # multi-scale latent Gaussians in the aggregator
    st_decoder: bool = True  # the spatial-temporal decoder, else one plain head for all waypoints from P1
    use_swin: bool = True  # + SwinV2 encoder (HOPE-Swin)
    use_3d: bool = False  # + sparse 3D encoder (HOPE-3D)
    tta: bool = False  # test-time augmentation (rotate by pi, flow only); applied by hope_model's predictor
    tta_weight: float = 0.25

    # Encoders. Weights are never downloaded: a *_pretrained_file is a local state-dict file.
    regnet: str = "regnetx_320"
    regnet_pretrained_file: str | None = None
    # RegNet width/depth rule (timm RegNetCfg); None: the timm model's own. The tiny preset shrinks it.
    regnet_depth: int | None = None
    regnet_w0: int | None = None
    regnet_wa: float | None = None
    regnet_wm: float | None = None
    regnet_group_size: int | None = None
    regnet_stem_width: int | None = None
    swin: str = "swinv2_tiny_window16_256"
    # timm's ImageNet-1K checkpoint of `swin` (HF hub timm/swinv2_tiny_window16_256.ms_in1k, model.safetensors);
    # timm resamples its patch embedding 4 -> swin_patch_size and adapts 3 -> 98 input channels (docs/MODEL.md).
    swin_pretrained_file: str | None = None
    swin_pretrained_sha256: str | None = None  # if set, the file must have this SHA-256 (checked before loading)
    swin_patch_size: int = 2
    swin_window_size: int = 16
    swin_embed_dim: int | None = None  # None: the timm model's own (96 for SwinV2-T)
    swin_depths: tuple[int, ...] | None = None
    swin_num_heads: tuple[int, ...] | None = None
    sparse_channels: tuple[int, ...] = (16, 32, 64, 128, 128)  # per stage, before folding T into channels
    sparse_backend: str = "auto"  # auto: spconv when importable and on CUDA, else the dense masked emulation

    # Aggregator.
    fpn_channels: int = 128
    bifpn_layers: int = 3
    latent_channels: int = 16  # per-pixel latent map channels, per scale
    latent_global_channels: int = 32  # global latent vector
    latent_flow_scale: float = 0.1  # GT flow (px) is multiplied by this before entering the future distribution
    # Distribution sampled in training: "present" (the report's "current distribution"; inference takes its mean)
    # or "future" (FIERY; the decoder then learns to read the ground truth through the latents).
    latent_sample: str = "present"

    # Decoder.
    decoder_channels: int = 128
    decoder_groups: int = 8
    decoder_dilations: tuple[int, ...] = (1, 2, 4)  # one bottleneck per dilation, per FPN level
    lstm_channels: int = 64
    head_channels: int = 64
    flow_output_scale: float = 1.0  # px per unit of the flow head's output (GT displacements are ~10 px a waypoint)

    # Losses (report §Losses / Experiment settings).
    occ_weight: float = 500.0
    flow_weight: float = 1.0
    traced_weight: float = 500.0
    prob_weight: float = 1.0
    observed_weight: float = 1.0
    occluded_weight: float = 1.0
    traced_ce_weight: float = 1.0
    traced_focal_weight: float = 1.0
    # The traced loss trains the flow too (report); its per-cell gradient into the flow is bounded by a floor on the
    # true-label probability (losses.bounded_flow_path; 0 = exact, unbounded). False detaches the flow.
    traced_flow_gradient: bool = True
    traced_flow_floor: float = 0.1
    # How the floor bounds it (losses.traced_loss): "probability" scales a cell by min(1, p_true / floor);
    # "clip" clips each cell's gradient at 1 / floor, min(1, p_true / (O floor)) (= min(1, W / floor) on objects).
    traced_flow_bound: str = "probability"
    focal_alpha: float = 0.25  # < 0 disables the alpha balancing
    focal_gamma: float = 2.0

    def __post_init__(self) -> None:
        from occflow_data.schema.grids import GRID_PRESETS

        check_values(self, "model option ", VALUE_RANGES)
        if self.grid not in GRID_PRESETS:
            raise ValueError(f"model option grid: {self.grid!r} is not one of {sorted(GRID_PRESETS)}")
        for name, family in (("regnet", "regnet"), ("swin", "swinv2_")):
            if not getattr(self, name).startswith(family):
                raise ValueError(f"model option {name}: {getattr(self, name)!r} is not a timm {family}* model")
        if self.regnet_w0 is not None and self.regnet_w0 % 8:
            raise ValueError(f"model option regnet_w0: {self.regnet_w0} is not a multiple of 8 (timm's RegNet rule)")
        for name in ("swin_depths", "swin_num_heads"):
            if getattr(self, name) is not None and len(getattr(self, name)) != 4:
                raise ValueError(f"model option {name}: {list(getattr(self, name))} does not have 4 stages")
        if self.swin_pretrained_sha256 is not None and not _SHA256.fullmatch(self.swin_pretrained_sha256):
            raise ValueError(f"model option swin_pretrained_sha256: {self.swin_pretrained_sha256!r} is not 64 hex "
                             "digits")
        self._resolve_num_waypoints()
        if self.latent_sample not in LATENT_SAMPLES:
            raise ValueError(f"unknown latent_sample {self.latent_sample!r}; choose one of {LATENT_SAMPLES}")
        if self.sparse_backend not in SPARSE_BACKENDS:
            raise ValueError(f"unknown sparse_backend {self.sparse_backend!r}; choose one of {SPARSE_BACKENDS}")
        if self.traced_flow_bound not in TRACED_FLOW_BOUNDS:
            raise ValueError(
                f"unknown traced_flow_bound {self.traced_flow_bound!r}; choose one of {TRACED_FLOW_BOUNDS}"
            )
        if not 0.0 <= self.traced_flow_floor < 1.0:
            raise ValueError(f"traced_flow_floor must be in [0, 1), got {self.traced_flow_floor}")
        if len(self.sparse_channels) != 5:
            raise ValueError(f"sparse_channels needs 5 stages, got {self.sparse_channels}")
        if self.decoder_channels % 2 or (self.decoder_channels // 2) % self.decoder_groups:
            raise ValueError(
                f"decoder_channels/2 ({self.decoder_channels // 2}) must be divisible by decoder_groups "
                f"({self.decoder_groups})"
            )

    def _resolve_num_waypoints(self) -> None:
        """num_waypoints from the grid preset's timeline when unset; ValueError when it contradicts the preset."""
        from occflow_data.schema.grids import GRID_PRESETS

        preset = GRID_PRESETS.get(self.grid)
        if self.num_waypoints is None:
            if preset is None:
                raise ValueError(f"unknown grid preset {self.grid!r}: give num_waypoints")
            object.__setattr__(self, "num_waypoints", preset.num_waypoints)
        n = self.num_waypoints
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"num_waypoints must be an integer >= 1, got {n!r}")
        if preset is not None and n != preset.num_waypoints:
            raise ValueError(f"num_waypoints={n}, but grid preset {self.grid!r} ({preset.timeline.dataset}) has "
                             f"{preset.num_waypoints} waypoints")

    @property
    def variant(self) -> str:
        """The variant the encoder switches make: "swin", "3d", "swin+3d" (both beside the RegNet) or "regnet"."""
        return variant_name(self.use_swin, self.use_3d)

    def regnet_arch(self) -> dict:
        """The RegNetCfg fields this config overrides (timm names), for `RegNetEncoder`."""
        arch = dict(
            depth=self.regnet_depth,
            w0=self.regnet_w0,
            wa=self.regnet_wa,
            wm=self.regnet_wm,
            group_size=self.regnet_group_size,
            stem_width=self.regnet_stem_width,
        )
        return {k: v for k, v in arch.items() if v is not None}

    def to_dict(self) -> dict:
        """Plain JSON-able dict of every field (not `variant`: the switches say it)."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v) for f in fields(self)}

    @classmethod
    def from_dict(cls, d: dict) -> HopeConfig:
        """Rebuild from `to_dict()` output (lists become tuples); unknown keys raise ValueError.

        A "variant" key (dicts written when it was a field) is accepted where it names what use_swin / use_3d
        make, and refused where it names something else.
        """
        d = dict(d)
        named = d.pop("variant", None)
        names = sorted({variant_name(s, t) for s in (False, True) for t in (False, True)})
        if named is not None and named not in names:
            raise ValueError(f"unknown variant {named!r} in a HopeConfig dict; the switches use_swin / use_3d make "
                             f"one of {names}")
        check_known_keys(cls, d, "HopeConfig")
        cfg = cls(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})
        if named is not None and named != cfg.variant:
            raise ValueError(f"a HopeConfig dict says variant {named!r}, but its switches use_swin={cfg.use_swin}, "
                             f"use_3d={cfg.use_3d} make {cfg.variant!r}; the variant is what the switches say")
        return cfg

    def replace(self, **changes) -> HopeConfig:
        """A copy with `changes`; unknown field names raise ValueError naming the valid ones."""
        check_known_keys(type(self), changes, "HopeConfig")
        if "grid" in changes and "num_waypoints" not in changes:  # another preset: its timeline's waypoints
            changes = {**changes, "num_waypoints": None}
        return dataclasses.replace(self, **changes)
