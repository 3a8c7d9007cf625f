"""Pictures of samples and of any model's predictions: sample sheets, overlays, truth-vs-prediction frames, GIFs.

Every picture draws the same things the same way (colours in `style`): road light grey, history a grey ramp,
observed occupancy blue, occluded vermillion, speed and flow magnitude a yellow-green ramp with motion arrows, the
SDC a white triangle, the 80 m output region dashed on 120 m inputs, and all panels of a figure at one scale.
"""

from .figure import Panel, compose, save_gif, save_png
from .panels import PANELS
from .scene import CONTEXT_CHANNELS, Scene, context_planes
from .sheet import DEFAULT_PANELS, render_channels, render_sample, save_sample_sheet
from .waypoints import compare_frame, filmstrip, overlay_frames, overlay_image, save_prediction_pictures

__all__ = [
    "CONTEXT_CHANNELS",
    "DEFAULT_PANELS",
    "PANELS",
    "Panel",
    "Scene",
    "compare_frame",
    "compose",
    "context_planes",
    "filmstrip",
    "overlay_frames",
    "overlay_image",
    "render_channels",
    "render_sample",
    "save_gif",
    "save_png",
    "save_prediction_pictures",
    "save_sample_sheet",
]
