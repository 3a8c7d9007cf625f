"""hope_model: HOPE-Swin and HOPE-3D occupancy-and-flow models (HOPE report, SPEC §8) and their losses.

Three rooms: `hope_model.model` (the network and its registry), `hope_model.training` (hope-train) and
`hope_model.inference` (hope-predict); `hope_model.cli` is both commands, `hope_model.checkpoint` the file between them.
"""

from .model import HopeConfig, create_model, list_models, model_config

__all__ = ["HopeConfig", "create_model", "list_models", "model_config"]
