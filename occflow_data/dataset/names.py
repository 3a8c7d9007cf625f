"""The names of a dataset directory's entries, defined once (docs/ENCODING.md, "Dataset directory").

    DIR/metadata.json, DIR/manifest.parquet, DIR/checksums.json   the dataset's description, index and checksums
    DIR/shards/                                                    the shards (zarr groups or tar files: the
                                                                   formats and their suffixes are storage.formats)
    DIR/resolved_config.json, DIR/rejects.jsonl, DIR/_parts/       what `occflow-data rasterize` keeps beside them
"""

from ..format.budget import METADATA_NAME as METADATA_NAME  # (the format's readers find a dataset's metadata by it too)
MANIFEST_NAME = "manifest.parquet"
CHECKSUMS_NAME = "checksums.json"
SHARDS_DIR = "shards"
PARTS_DIR = "_parts"
REJECTS_NAME = "rejects.jsonl"
RESOLVED_CONFIG_NAME = "resolved_config.json"
LOCK_NAME = ".rasterize.lock"
