"""Batch jobs over WOMD files: rasterizing datasets with local processes or Ray."""

from .executors import EXECUTORS, LocalExecutor, RayExecutor, make_executor
from .rasterize import JobConfigError, JobResult, RasterizeJobConfig, rasterize_dataset

__all__ = [
    "EXECUTORS",
    "JobConfigError",
    "JobResult",
    "LocalExecutor",
    "RasterizeJobConfig",
    "RayExecutor",
    "make_executor",
    "rasterize_dataset",
]
