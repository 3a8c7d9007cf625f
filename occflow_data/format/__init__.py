"""The `.ofb` sample format, below the rasterizer and the shard containers (docs/ENCODING.md, "Code map").

blob (the container and zstd with sizes checked first), checks (header fields), budget (what a decoder may build:
expected shapes, part budgets, the dataset metadata that sizes arrays), groups (the channel-group codecs of a
raster), arrays (the array kinds: raster, voxel planes, voxel table, raw; one array key <-> one blob),
packed_arrays (decoded rasters and voxels as their entries), members (a sample's members in a tar and in zarr),
zarr_codec (the `occflow` zarr v3 codec, the `zarr.codecs` entry point) and wds (the webdataset handler).

It needs only numpy, numcodecs (zstd), zarr (for the codec's base class) and occflow_data.schema / errors: a plain
zarr or webdataset reader never loads the rasterizer, OpenCV or pyarrow.
"""
