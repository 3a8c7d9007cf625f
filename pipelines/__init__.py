"""The end-to-end demo (`make demo`); not installed, run from the repository root. The rasterize job lives in
occflow_data.jobs."""
