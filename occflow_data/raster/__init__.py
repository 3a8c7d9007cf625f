"""Rasterizer: pure functions from a canonical scenario and a grid preset to the sample arrays of SPEC §5."""

from .config import RasterConfig
from .inputs_2d import rasterize_input_2d
from .inputs_3d import rasterize_input_3d
from .sample import raster_metadata, rasterize_sample

__all__ = ["RasterConfig", "raster_metadata", "rasterize_input_2d", "rasterize_input_3d", "rasterize_sample"]
