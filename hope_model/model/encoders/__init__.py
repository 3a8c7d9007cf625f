"""The three encoders of HOPE: RegNet (2D CNN), SwinV2 (patch 2) and the sparse spatial-temporal 3D encoder."""

from .regnet import RegNetEncoder
from .sparse3d import Sparse3DEncoder
from .swin import SwinEncoder

__all__ = ["RegNetEncoder", "Sparse3DEncoder", "SwinEncoder"]
