"""hope_model: HOPE-Swin and HOPE-3D occupancy-and-flow models (HOPE report, SPEC §8) and their losses."""

from .config import HopeConfig
from .registry import create_model, list_models, model_config

__all__ = ["HopeConfig", "create_model", "list_models", "model_config"]
