"""The committed proto modules: up to date with their .proto files and carrying the field numbers of SPEC §1/§4."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from occflow_data.readers.protos import example_pb2, feature_pb2, map_pb2, occupancy_flow_submission_pb2, scenario_pb2

REPO = Path(__file__).resolve().parents[3]


def _numbers(message) -> dict[str, int]:
    return {f.name: f.number for f in message.DESCRIPTOR.fields}


def test_generated_modules_are_up_to_date():
    pytest.importorskip("grpc_tools")
    res = subprocess.run([sys.executable, str(REPO / "scripts" / "generate_protos.py"), "--check"],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_scenario_field_numbers():
    assert scenario_pb2.Scenario.DESCRIPTOR.full_name == "occflow.protos.waymo.Scenario"  # private package name
    assert _numbers(scenario_pb2.Scenario) == {
        "scenario_id": 5, "timestamps_seconds": 1, "current_time_index": 10, "tracks": 2, "dynamic_map_states": 7,
        "map_features": 8, "sdc_track_index": 6, "objects_of_interest": 4, "tracks_to_predict": 11,
    }
    assert _numbers(scenario_pb2.Track) == {"id": 1, "object_type": 2, "states": 3}
    assert _numbers(scenario_pb2.ObjectState) == {
        "center_x": 2, "center_y": 3, "center_z": 4, "length": 5, "width": 6, "height": 7, "heading": 8,
        "velocity_x": 9, "velocity_y": 10, "valid": 11,
    }
    assert _numbers(scenario_pb2.RequiredPrediction) == {"track_index": 1, "difficulty": 2}
    assert _numbers(map_pb2.MapFeature) == {
        "id": 1, "lane": 3, "road_line": 4, "road_edge": 5, "stop_sign": 7, "crosswalk": 8, "speed_bump": 9,
        "driveway": 10,
    }
    assert _numbers(map_pb2.TrafficSignalLaneState) == {"lane": 1, "state": 2, "stop_point": 3}
    assert _numbers(map_pb2.LaneCenter) == {
        "speed_limit_mph": 1, "type": 2, "interpolating": 3, "polyline": 8, "entry_lanes": 9, "exit_lanes": 10,
        "left_boundaries": 13, "right_boundaries": 14, "left_neighbors": 11, "right_neighbors": 12,
    }
    assert map_pb2.TrafficSignalLaneState.State.Value("LANE_STATE_FLASHING_CAUTION") == 8
    assert map_pb2.RoadLine.RoadLineType.Value("TYPE_PASSING_DOUBLE_YELLOW") == 8


def test_example_and_submission_field_numbers():
    assert example_pb2.Example.DESCRIPTOR.full_name == "occflow.protos.tensorflow.Example"
    assert _numbers(example_pb2.Example) == {"features": 1}
    assert _numbers(feature_pb2.Feature) == {"bytes_list": 1, "float_list": 2, "int64_list": 3}
    sub = occupancy_flow_submission_pb2
    assert sub.ChallengeSubmission.DESCRIPTOR.full_name == "occflow.protos.waymo.occupancy_flow.ChallengeSubmission"
    assert _numbers(sub.ChallengeSubmission) == {
        "account_name": 1, "unique_method_name": 2, "authors": 3, "affiliation": 4, "description": 5,
        "method_link": 6, "scenario_predictions": 7, "uses_lidar_data": 8, "uses_camera_data": 9,
        "uses_public_model_pretraining": 10, "public_model_names": 11, "num_model_parameters": 12,
    }
    assert _numbers(sub.ScenarioPrediction) == {"scenario_id": 1, "waypoints": 2}
    assert _numbers(sub.Waypoint) == {
        "observed_vehicles_occupancy": 1, "occluded_vehicles_occupancy": 2, "all_vehicles_flow": 3
    }


def test_readers_do_not_import_torch():
    code = "import sys, occflow_data.readers, occflow_data.synth; print('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "False"
