"""The rasterizer's frozen configuration: everything a sample depends on besides the scenario and the grid."""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class RasterConfig:
    """Options of rasterize_sample.

    Fields:
        gt_classes: agent classes that get ground truth ("vehicles" always scored; "pedestrians", "cyclists" optional).
        line_width_m: width of drawn polylines (lanes, road lines, edges) in metres.
        stop_sign_radius_m: radius of the disc drawn for a stop sign.
        with_input_2d, with_input_3d: which inputs to render (ground truth is always computed).
    """

    gt_classes: tuple[str, ...] = ("vehicles",)
    line_width_m: float = 0.3
    stop_sign_radius_m: float = 1.0
    with_input_2d: bool = True
    with_input_3d: bool = True

    def to_metadata(self) -> dict:
        d = asdict(self)
        d["gt_classes"] = list(self.gt_classes)
        return d
