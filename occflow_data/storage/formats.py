"""The two shard formats and the suffix of each one's shards, defined once."""

FORMAT_SUFFIXES = {"zarr": ".zarr", "webdataset": ".tar"}  # shards/<name>.zarr (a zarr group), <name>.tar
FORMATS = tuple(FORMAT_SUFFIXES)
SHARD_SUFFIXES = tuple(FORMAT_SUFFIXES.values())
