"""What each key means, as data: every sample key, GT field and manifest column is documented with units."""

import pytest

from occflow_data.schema import CHALLENGE, GROUND_TRUTH, MANIFEST_FIELDS, PAPER, describe_dataset, sample_field
from occflow_data.schema.grids import CURRENT_STEP, OUTPUT_PIXELS_PER_METER, SDC_COL, SDC_ROW
from occflow_data.dataset.manifest import MANIFEST_COLUMNS


@pytest.mark.parametrize("grid", [PAPER, CHALLENGE])
def test_every_sample_key_has_units_and_meaning(grid):
    keys = describe_dataset(grid, ("vehicles", "cyclists"))["sample_keys"]
    assert "gt_cyclists_flow" in keys and keys["input_2d"]["shape"] == [98, grid.input_size, grid.input_size]
    for name, doc in keys.items():
        assert doc["meaning"] and "units" in doc, name
    assert keys["gt_vehicles_flow"]["units"] == "output cells"
    assert keys["gt_vehicles_flow"]["axes"] == ["waypoint", "row", "col", "dx|dy"]
    assert keys["gt_vehicles_observed_occupancy"]["values"] == "{0, 1}"


def test_ground_truth_semantics_are_structured():
    wp = GROUND_TRUTH["waypoints"]
    assert wp["seconds_after_current"] == [1, 2, 3, 4, 5, 6, 7, 8]
    assert wp["step"] == [CURRENT_STEP + 10 * k for k in range(1, 9)] == [20, 30, 40, 50, 60, 70, 80, 90]
    flow = GROUND_TRUTH["flow"]
    assert flow["components"] == ["dx", "dy"] and flow["direction"].startswith("backward")
    assert flow["meters_per_unit"] == pytest.approx(1 / OUTPUT_PIXELS_PER_METER)
    assert GROUND_TRUTH["grid"]["sdc_cell"] == {"row": SDC_ROW, "col": SDC_COL}


def test_every_manifest_column_is_documented():
    assert [f.name for f in MANIFEST_COLUMNS] == list(MANIFEST_FIELDS)
    assert MANIFEST_FIELDS["num_agents"].units == "count" and MANIFEST_FIELDS["byte_size"].units == "bytes"


def test_unknown_key_raises():
    with pytest.raises(KeyError, match="no documentation"):
        sample_field("input_4d")
