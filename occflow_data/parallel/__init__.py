"""Generic process parallelism: worker start method, a bounded pool loop, chunking, and arrays handed over in shared
memory."""

from .pool import chunked, in_order, map_completed, worker_context
from .shared_arrays import SharedArrayRing, SharedArrays

__all__ = ["SharedArrayRing", "SharedArrays", "chunked", "in_order", "map_completed", "worker_context"]
