"""The aggregator: per-scale fusion of the encoders, stacked BiFPN, multi-scale latent variables, output crop."""

from .bifpn import BiFPN, BiFPNLayer, FastNormalizedFusion
from .crop import CentralCrop, level_crops
from .latent import MultiScaleLatent, future_target_channels, future_targets, gaussian_kl
from .scale_fusion import ScaleFusion

__all__ = [
    "BiFPN",
    "BiFPNLayer",
    "CentralCrop",
    "FastNormalizedFusion",
    "MultiScaleLatent",
    "ScaleFusion",
    "future_target_channels",
    "future_targets",
    "gaussian_kl",
    "level_crops",
]
