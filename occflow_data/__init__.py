"""occflow_data: WOMD readers, rasterizer, shards and metrics for occupancy-and-flow prediction (no torch).

The two entry points a user starts from are forwarded, not re-declared, so they cannot drift from the functions
they name (and `import occflow_data` stays light: a zarr reader loading the codec pays for nothing else):

- `open_dataset(path, columns=None, channels=None, zero_others=False, reuse_outputs=False)`: a rasterized dataset
  directory (zarr or webdataset, detected) as a sequence of samples (occflow_data.dataset.open_dataset).
- `dataset_info(path)`: its grid, input_2d channel names and ground-truth classes (occflow_data.schema.DatasetInfo;
  occflow_data.dataset.dataset_info).
"""

from importlib import import_module

from ._version import __version__

__all__ = ["__version__", "dataset_info", "open_dataset"]

_FORWARDED = {"open_dataset": "occflow_data.dataset.reader", "dataset_info": "occflow_data.dataset.metadata"}


def __getattr__(name: str):
    """The forwarded functions, imported on first use (PEP 562)."""
    module = _FORWARDED.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = globals()[name] = getattr(import_module(module), name)
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_FORWARDED})
