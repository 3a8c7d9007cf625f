"""Generic process parallelism: worker start method, a bounded pool loop, chunking, arrays handed over in shared
memory, and child processes that end with the command that started them."""

from .lifetime import Terminated, child_start, end_with_parent, stop_signals_raise, stopping
from .pool import chunked, in_order, map_completed, start_manager, worker_context
from .shared_arrays import SharedArrayRing, SharedArrays

__all__ = ["SharedArrayRing", "SharedArrays", "Terminated", "child_start", "chunked", "end_with_parent", "in_order",
           "map_completed", "start_manager", "stop_signals_raise", "stopping", "worker_context"]
