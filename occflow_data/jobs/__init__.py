"""Batch jobs over WOMD files: rasterizing a dataset directory with local processes or Ray.

config (RasterizeJobConfig) -> driver (rasterize_dataset: plan, run, merge) -> task (one input file, run by an
executor) -> parts (the job's files in the dataset directory); inputs, progress and executors beside them.
"""

from .config import JobConfigError, RasterizeJobConfig, raster_config_from_dict
from .driver import EmptyDatasetError, JobResult, rasterize_dataset
from .executors import EXECUTORS, LocalExecutor, RayExecutor, make_executor

__all__ = [
    "EXECUTORS",
    "EmptyDatasetError",
    "JobConfigError",
    "JobResult",
    "LocalExecutor",
    "RasterizeJobConfig",
    "RayExecutor",
    "make_executor",
    "raster_config_from_dict",
    "rasterize_dataset",
]
