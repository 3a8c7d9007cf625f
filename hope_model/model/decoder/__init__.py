"""The spatial-temporal decoder: 3D bottleneck FPN over P2..P6, a ConvLSTM on P1, shared heads."""

from .bottleneck3d import Bottleneck3d, BottleneckStack
from .convlstm import ConvLSTMCell, ConvLSTMRefiner
from .fpn3d import FPN3d
from .heads import PlainHead, SharedHeads

__all__ = ["Bottleneck3d", "BottleneckStack", "ConvLSTMCell", "ConvLSTMRefiner", "FPN3d", "PlainHead", "SharedHeads"]
