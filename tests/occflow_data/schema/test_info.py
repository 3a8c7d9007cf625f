"""DatasetInfo: channel indices by name from a dataset's metadata (the public way, no hard-coded offsets)."""

import pytest

from occflow_data.schema import CHALLENGE, INPUT_2D_CHANNELS, PAPER, DatasetInfo
from occflow_data.dataset import dataset_metadata


def test_from_metadata_and_channels_by_name_or_glob():
    info = DatasetInfo.from_metadata(dataset_metadata("zarr", PAPER, {"gt_classes": ["vehicles", "cyclists"]}))
    assert info.grid == PAPER and info.gt_classes == ("vehicles", "cyclists") and info.format == "zarr"
    assert info.channels("road_all") == [69]
    assert info.channels("vehicle_occupancy_t*", "speed_t10") == list(range(11)) + [65]
    assert [INPUT_2D_CHANNELS[i] for i in info.channels("lane_direction_*")] == ["lane_direction_cos",
                                                                                 "lane_direction_sin"]
    assert info.gt_keys("cyclists")[-1] == "gt_cyclists_flow"
    with pytest.raises(KeyError, match="did you mean"):
        info.channels("road_al")
    with pytest.raises(KeyError, match="not 'pedestrians'"):
        info.gt_keys("pedestrians")


def test_dataset_info_reads_a_dataset_directory(tmp_path):
    import occflow_data
    from occflow_data.dataset import write_dataset_metadata

    write_dataset_metadata(tmp_path, dataset_metadata("webdataset", CHALLENGE))
    info = occflow_data.dataset_info(tmp_path)
    assert info.grid == CHALLENGE and info.channels("traffic_light_stop") == [91]
