"""Agent (world) frame -> SDC frame (SPEC §2): origin at the SDC's current (x, y), rotated so the SDC faces +y'."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioValidationError
from ..scenario import Scenario
from .reference_trig import glibc_sincos_f32


@dataclass(frozen=True)
class SdcFrame:
    """The SDC pose at the current step and the rotation a = pi/2 - yaw that maps the world into its frame."""

    x: float
    y: float
    z: float
    yaw: float

    @property
    def angle(self) -> float:
        """Rotation a = pi/2 - sdc_yaw (float64)."""
        return float(np.pi / 2 - self.yaw)

    @property
    def angle_f32(self) -> np.float32:
        """The rotation as the reference computes it: float32(float32(pi/2) - float32(yaw))."""
        return np.float32(np.float32(np.pi / 2) - np.float32(self.yaw))


def sdc_frame(scenario: Scenario) -> SdcFrame:
    """The SDC frame of a scenario; raises if the SDC is missing or invalid at the current step."""
    i, t = scenario.sdc_index, scenario.current_time_index
    tr = scenario.tracks
    if not (0 <= i < tr.num_objects) or not tr.valid[i, t]:
        raise ScenarioValidationError(
            f"scenario {scenario.scenario_id}: no valid SDC at the current step (sdc_index={i})",
            *(scenario.source.location()[:2] if scenario.source else ()),
        )
    return SdcFrame(float(tr.x[i, t]), float(tr.y[i, t]), float(tr.z[i, t]), float(tr.heading[i, t]))


def world_to_sdc(frame: SdcFrame, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotate world points into the SDC frame in float64 (input rasters)."""
    a = frame.angle
    c, s = np.cos(a), np.sin(a)
    dx = np.asarray(x, np.float64) - frame.x
    dy = np.asarray(y, np.float64) - frame.y
    return c * dx - s * dy, s * dx + c * dy


def world_to_sdc_f32(frame: SdcFrame, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotate world points into the SDC frame in float32, in the reference's order of operations (ground truth).

    cos/sin of the one rotation angle are taken as TensorFlow takes them for a one-element tensor (glibc's
    cosf/sinf), which differ from numpy's float32 cos/sin by one ulp on about 15% of angles.
    """
    s, c = glibc_sincos_f32(frame.angle_f32)
    dx = np.asarray(x, np.float32) - np.float32(frame.x)
    dy = np.asarray(y, np.float32) - np.float32(frame.y)
    return c * dx - s * dy, s * dx + c * dy


def rotate_vectors(frame: SdcFrame, vx: np.ndarray, vy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotate world-frame vectors (velocities) into the SDC frame (float64)."""
    a = frame.angle
    c, s = np.cos(a), np.sin(a)
    vx = np.asarray(vx, np.float64)
    vy = np.asarray(vy, np.float64)
    return c * vx - s * vy, s * vx + c * vy
