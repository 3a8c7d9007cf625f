"""occflow_data: WOMD readers, rasterizer, shards and metrics for occupancy-and-flow prediction (no torch)."""

from ._version import __version__

__all__ = ["__version__", "open_dataset"]


def open_dataset(path, columns=None):
    """Open a rasterized dataset directory (zarr or webdataset, detected) as a sequence of samples."""
    from .storage.dataset import open_dataset as _open

    return _open(path, columns=columns)
