"""The HOPE network: its config, the registry of variants, the encoders, aggregator, decoder and sparse 3D ops.

`create_model(variant, preset, grid)` builds one (timm style: one registry, `list_models()` the variant names);
`HopeConfig` is the one dataclass that describes it and its losses.
"""

from .config import HopeConfig
from .registry import create_model, list_models, model_config

__all__ = ["HopeConfig", "create_model", "list_models", "model_config"]
