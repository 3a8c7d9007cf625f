"""Generic process parallelism: worker start method, chunking, and arrays handed over in shared memory."""

from .pool import chunked, worker_context
from .shared_arrays import SharedArrayRing, SharedArrays

__all__ = ["SharedArrayRing", "SharedArrays", "chunked", "worker_context"]
