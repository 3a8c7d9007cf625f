"""Ground truth: cell-exact parity with Waymo's renderer on the real samples, exact cells on hand-built scenes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from occflow_data.errors import ScenarioValidationError
from occflow_data.raster.ground_truth import (
    RENDER_STEPS,
    box_point_cells,
    compute_ground_truth,
    may_touch_grid,
    resolve_gt_classes,
)
from occflow_data.raster.reference_trig import eigen_sincos_f32, glibc_sincos_f32
from occflow_data.scenario import ObjectType
from occflow_data.schema import GT_CLASSES, GT_FIELDS, gt_key
from occflow_testing import gt_builders as B


FIXTURES = Path(__file__).resolve().parents[2] / "fixtures" / "gt"
ALL_CLASSES = ("vehicles", "pedestrians", "cyclists")
ZERO = np.zeros((256, 256), np.float32)


def _waypoints(f) -> np.ndarray:
    """[8, 256, 256] stack of f(k) for k = 0..7."""
    return np.stack([f(k) for k in range(8)])


# --- parity with the official code (fixtures made by scripts/official/make_gt_fixtures.py) ---------------------


@pytest.mark.parametrize(
    "file_name, scenario_id",
    [
        ("motion_data_one_example.tfrecord", "a3bb37c25ce56418"),
        ("motion_data_one_scenario.tfrecord", "637f20cafde22ff8"),
    ],
)
def test_matches_official_ground_truth_on_real_scenes(womd_dir: Path, file_name: str, scenario_id: str) -> None:
    from occflow_data.readers.womd import read_scenarios

    (scenario,) = read_scenarios(womd_dir / file_name)
    assert scenario.scenario_id == scenario_id
    expected = np.load(FIXTURES / f"{scenario_id}.npz")
    gt = compute_ground_truth(scenario, ALL_CLASSES)
    assert set(gt) == set(expected.files) == {gt_key(c, f) for c in ALL_CLASSES for f in GT_FIELDS}
    for key in expected.files:
        want, got = expected[key], gt[key]
        assert got.dtype == np.float32 and got.shape == want.shape, key
        if key.endswith("_flow"):
            assert np.abs(got - want).max() <= 1e-4, key
        else:
            mismatched = np.argwhere(got != want)
            assert mismatched.size == 0, f"{key}: {len(mismatched)} cells differ, first (k, row, col) {mismatched[:5]}"
    # The scenes are busy: a vacuous match is impossible.
    assert expected["gt_vehicles_observed_occupancy"].sum() > 10_000
    assert np.count_nonzero(expected["gt_vehicles_flow"]) > 10_000


def _scene_from_tracks(tracks: dict[str, np.ndarray], scenario_id: str):
    """A map-less Scenario from the stored tracks of one synthetic scene (see tests/fixtures/gt/README.md)."""
    from occflow_data.scenario import MapElements, Scenario, TrafficLights, Tracks

    f = {k.split("/", 1)[1]: v for k, v in tracks.items() if k.startswith(scenario_id + "/")}
    a, t = f["valid"].shape
    zeros = np.zeros((a, t), np.float32)
    tr = Tracks(
        ids=np.arange(a, dtype=np.int64),
        object_types=f["object_types"],
        x=f["x"].astype(np.float64),
        y=f["y"].astype(np.float64),
        z=np.zeros((a, t)),
        length=f["length"],
        width=f["width"],
        height=zeros,
        heading=f["heading"],
        velocity_x=zeros,
        velocity_y=zeros,
        valid=f["valid"],
    )
    return Scenario(scenario_id, np.arange(t) * 0.1, 10, int(f["sdc_index"]), tr, np.zeros(0, np.int64),
                    np.zeros(0, np.int8), np.zeros(0, np.int64), MapElements.empty(), TrafficLights.empty(t))


def test_matches_official_ground_truth_on_synthetic_scenes() -> None:
    with np.load(FIXTURES / "synthetic_tracks.npz") as f:
        tracks = {k: f[k] for k in f.files}
    scene_ids = sorted({k.split("/")[0] for k in tracks})
    assert len(scene_ids) == 3
    for sid in scene_ids:
        scene = _scene_from_tracks(tracks, sid)
        scene.validate()
        gt = compute_ground_truth(scene, ALL_CLASSES)
        with np.load(FIXTURES / "synthetic" / f"{sid}.npz") as expected:
            assert set(expected.files) == set(gt)
            for key in expected.files:
                assert np.abs(gt[key] - expected[key]).max() <= (1e-4 if key.endswith("_flow") else 0), (sid, key)
            assert expected["gt_vehicles_occluded_occupancy"].sum() > 1000
            assert expected["gt_pedestrians_observed_occupancy"].sum() > 100


def test_same_scene_from_either_record_format_gives_identical_ground_truth(tmp_path: Path) -> None:
    from occflow_data.readers.womd import read_scenarios
    from occflow_data.synth import generate_scenarios, write_example_tfrecord, write_scenario_tfrecord

    scenes = generate_scenarios(2, seed=5)
    write_scenario_tfrecord(tmp_path / "s.tfrecord", scenes)
    write_example_tfrecord(tmp_path / "e.tfrecord", scenes)
    for a, b in zip(read_scenarios(tmp_path / "s.tfrecord"), read_scenarios(tmp_path / "e.tfrecord")):
        assert a.scenario_id == b.scenario_id
        ga, gb = compute_ground_truth(a, ALL_CLASSES), compute_ground_truth(b, ALL_CLASSES)
        assert ga["gt_vehicles_observed_occupancy"].sum() > 1000
        for key in ga:
            np.testing.assert_array_equal(ga[key], gb[key], err_msg=key)


# --- hand-built scenes -----------------------------------------------------------------------------------------


def test_single_axis_aligned_box_covers_exact_cells() -> None:
    gt = compute_ground_truth(B.gt_scene([B.Box(row=100, col=160)]))
    box = B.rect(100, 160)
    assert box.sum() == 5 * 11
    np.testing.assert_array_equal(gt["gt_vehicles_observed_occupancy"], _waypoints(lambda k: box))
    np.testing.assert_array_equal(gt["gt_vehicles_occluded_occupancy"], _waypoints(lambda k: ZERO))
    np.testing.assert_array_equal(gt["gt_vehicles_flow_origin_occupancy"], _waypoints(lambda k: box))
    assert not gt["gt_vehicles_flow"].any()
    assert set(gt) == {gt_key("vehicles", f) for f in GT_FIELDS}
    for key, arr in gt.items():
        assert arr.dtype == np.float32 and arr.shape == ((8, 256, 256, 2) if key.endswith("_flow") else (8, 256, 256))


def test_sdc_is_a_vehicle_like_any_other() -> None:
    # It faces up, so its 10 px length runs along rows, centred on the SDC cell (192, 128).
    gt = compute_ground_truth(B.gt_scene([], sdc_type=ObjectType.VEHICLE))
    upright = B.rect(192, 128, half_rows=B.HALF_LENGTH_PX, half_cols=B.HALF_WIDTH_PX)
    np.testing.assert_array_equal(gt["gt_vehicles_observed_occupancy"], _waypoints(lambda k: upright))


def test_rotated_sdc_frame_puts_a_parallel_car_upright() -> None:
    # SDC faces world +x: SDC-frame x' = -y, y' = x; a car heading world +x points up in the raster.
    row, col = 150, 170  # wanted SDC-frame cell: 42 px ahead, 42 px right
    world = B.Box(row=192 + (col - 128), col=128 + (192 - row), yaw=0.0)  # gt_scene's (row, col) -> world (x, y)
    gt = compute_ground_truth(B.gt_scene([world], sdc_yaw=0.0))
    upright = B.rect(row, col, half_rows=B.HALF_LENGTH_PX, half_cols=B.HALF_WIDTH_PX)
    np.testing.assert_array_equal(gt["gt_vehicles_observed_occupancy"][0], upright)


def test_observed_and_occluded_agents() -> None:
    seen = B.Box(row=60, col=60)  # valid throughout
    hidden = B.Box(row=120, col=B.moving(40, 5), valid=~B.valid_steps(range(11)))  # appears at step 11, moves right
    glimpsed = B.Box(row=200, col=200, valid=B.valid_steps([3, *range(40, 91)]))  # one history step, back at 40
    gone = B.Box(row=30, col=220, valid=B.valid_steps(range(6)))  # seen early, never again
    gt = compute_ground_truth(B.gt_scene([seen, hidden, glimpsed, gone]))

    hidden_at = lambda k: B.rect(120, 40 + 5 * (k + 1))  # noqa: E731  (waypoint k ends at step 10 + 10(k+1))
    glimpsed_at = lambda k: B.rect(200, 200) if k >= 2 else ZERO  # noqa: E731  (back at step 40, waypoint 2's end)
    np.testing.assert_array_equal(
        gt["gt_vehicles_observed_occupancy"], _waypoints(lambda k: B.rect(60, 60) + glimpsed_at(k))
    )
    np.testing.assert_array_equal(gt["gt_vehicles_occluded_occupancy"], _waypoints(hidden_at))
    # Flow origin: everyone valid at step 10 + 10k, observed or not.
    origin = _waypoints(
        lambda k: B.rect(60, 60)
        + (B.rect(120, 40 + 5 * k) if k >= 1 else ZERO)
        + (B.rect(200, 200) if k >= 3 else ZERO)
    )
    np.testing.assert_array_equal(gt["gt_vehicles_flow_origin_occupancy"], origin)
    # Flow needs both ends valid: the hidden car has none at waypoint 0 (invalid at step 10), (-5, 0) after.
    flow = gt["gt_vehicles_flow"]
    assert not flow[0].any()
    for k in range(1, 8):
        np.testing.assert_array_equal(flow[k, ..., 0], -5 * hidden_at(k))
        assert not flow[k, ..., 1].any()


def test_observed_means_valid_at_any_history_step_including_the_current_one() -> None:
    now = B.Box(row=60, col=60, valid=B.valid_steps(range(10, 91)))  # first seen at the current step
    first = B.Box(row=90, col=90, valid=B.valid_steps([0, *range(20, 91)]))  # only at step 0 in the history
    late = B.Box(row=120, col=120, valid=B.valid_steps(range(11, 91)))  # one step too late
    gt = compute_ground_truth(B.gt_scene([now, first, late]))
    both = B.rect(60, 60) + B.rect(90, 90)
    np.testing.assert_array_equal(gt["gt_vehicles_observed_occupancy"], _waypoints(lambda k: both))
    np.testing.assert_array_equal(gt["gt_vehicles_occluded_occupancy"], _waypoints(lambda k: B.rect(120, 120)))


def test_rounds_half_to_even_in_float32() -> None:
    # Zero-size boxes put all 768 points on the centre. float32(x * float32(3.2)) is exactly k + 0.5 for these x.
    ties = {0.15625: 0.5, -0.15625: -0.5, 0.46875: 1.5, -0.46875: -1.5}
    for x_m, pixels in ties.items():
        assert np.float32(x_m) * np.float32(3.2) == np.float32(pixels)
    boxes = [
        B.Box(row=B.SDC_ROW - 3.2 * y, col=B.SDC_COL + 3.2 * x, length_px=0.0, width_px=0.0)
        for x, y in [(0.15625, 10), (-0.15625, 20), (0.46875, 30), (-0.46875, 40), (10, 0.15625), (20, 0.46875)]
    ]
    occ = compute_ground_truth(B.gt_scene(boxes))["gt_vehicles_observed_occupancy"][0]
    # col = round(x * 3.2) + 128 and row = round(-y * 3.2) + 192, ties to even.
    want = [(160, 128), (128, 128), (96, 130), (64, 126), (192, 160), (190, 192)]
    assert sorted(map(tuple, np.argwhere(occ).tolist())) == sorted(want)


def test_flow_of_a_translating_box() -> None:
    # 5 px right and 2 px up per second: backward flow (earlier - later) is (-5, +2) on the box at the later step.
    car = B.Box(row=B.moving(150, -2), col=B.moving(50, 5))
    gt = compute_ground_truth(B.gt_scene([car]))
    for k in range(8):
        at = B.rect(150 - 2 * (k + 1), 50 + 5 * (k + 1))
        np.testing.assert_array_equal(gt["gt_vehicles_observed_occupancy"][k], at)
        np.testing.assert_array_equal(gt["gt_vehicles_flow_origin_occupancy"][k], B.rect(150 - 2 * k, 50 + 5 * k))
        np.testing.assert_array_equal(gt["gt_vehicles_flow"][k, ..., 0], -5 * at)
        np.testing.assert_array_equal(gt["gt_vehicles_flow"][k, ..., 1], 2 * at)


def test_flow_is_the_mean_over_all_points_in_a_cell() -> None:
    # A parked car and one passing it at 5 px/s overlap; each shared cell averages all their points' flows.
    parked = B.Box(row=100, col=100)
    passing = B.Box(row=101, col=B.moving(103, 5, at_step=20))
    gt = compute_ground_truth(B.gt_scene([parked, passing]))
    for k in range(8):
        n_parked = B.points_per_cell(100, 100)
        n_passing = B.points_per_cell(101, 103 + 5 * k)
        count = n_parked + n_passing
        want_dx = np.zeros((256, 256), np.float32)
        hit = count > 0
        want_dx[hit] = np.float32(-5 * n_passing[hit]) / np.float32(count[hit])
        np.testing.assert_array_equal(gt["gt_vehicles_flow"][k, ..., 0], want_dx)
        assert not gt["gt_vehicles_flow"][k, ..., 1].any()
    overlap = gt["gt_vehicles_flow"][0, ..., 0]
    assert len(np.unique(overlap[(overlap != 0) & (overlap != -5)])) >= 2  # genuinely mixed cells


def test_points_leaving_and_entering_the_grid() -> None:
    # Enters from the left: 20 px right per second, fully outside at step 10; its earlier end may lie off the grid.
    entering = B.Box(row=50, col=B.moving(-15, 20))
    # Leaves at the bottom: 4 px down per second, straddling row 255 at step 20, gone at step 30.
    leaving = B.Box(row=B.moving(250, 4), col=128)
    gt = compute_ground_truth(B.gt_scene([entering, leaving]))
    obs, origin, flow = (gt[gt_key("vehicles", f)] for f in ("observed_occupancy", "flow_origin_occupancy", "flow"))

    assert B.rect(50, -15).sum() == 0 and B.rect(50, 5)[:, :11].sum() == 55 and B.rect(254, 128).sum() == 4 * 11
    np.testing.assert_array_equal(obs[0], B.rect(50, 5) + B.rect(254, 128))
    np.testing.assert_array_equal(origin[0], B.rect(250, 128))  # the entering car is off the grid at step 10
    np.testing.assert_array_equal(flow[0, ..., 0], -20 * B.rect(50, 5))
    np.testing.assert_array_equal(flow[0, ..., 1], -4 * B.rect(254, 128))
    np.testing.assert_array_equal(obs[1], B.rect(50, 25))
    np.testing.assert_array_equal(flow[1, ..., 0], -20 * B.rect(50, 25))
    assert not flow[1, ..., 1].any()


def _with_track_position(scene, row: int, x: np.ndarray, y: np.ndarray):
    """`scene` with track `row` moved to world (x, y) at every step (float32 values kept exactly)."""
    tracks = scene.tracks
    xs, ys = tracks.x.copy(), tracks.y.copy()
    xs[row], ys[row] = np.float64(x), np.float64(y)
    return replace(scene, tracks=replace(tracks, x=xs, y=ys))


def _cells(px: np.ndarray, py: np.ndarray) -> set[tuple[int, int]]:
    """In-grid (row, col) of SDC-frame float32 points, rounded as the reference does."""
    ppm = np.float32(3.2)
    col = (np.rint(px * ppm) + np.float32(128)).astype(int)
    row = (np.rint(py * -ppm) + np.float32(192)).astype(int)
    keep = (col >= 0) & (col < 256) & (row >= 0) & (row < 256)
    return set(zip(row[keep].tolist(), col[keep].tolist()))


def _occupied(gt: dict) -> set[tuple[int, int]]:
    return set(map(tuple, np.argwhere(gt["gt_vehicles_observed_occupancy"][0]).tolist()))


def test_box_yaw_sin_cos_are_tensorflows_not_numpys() -> None:
    # Find a yaw where numpy's float32 sin differs from TF's (Eigen's), and a box whose cells depend on it.
    yaws = np.linspace(0.3, 1.2, 4000, dtype=np.float32)
    s_tf, c_tf = eigen_sincos_f32(yaws)
    differs = np.flatnonzero((np.sin(yaws) != s_tf) | (np.cos(yaws) != c_tf))
    if differs.size == 0:
        pytest.skip("numpy's float32 sin/cos equal Eigen's on this machine")
    width = np.float32(2.0)  # a zero-length box: 16 distinct points x - (sin W) v, y + (cos W) v
    v = (np.arange(16) / 15 - 0.5).astype(np.float32)
    y = np.float32(10.0)
    for i in differs[:50]:
        yaw = yaws[i]
        variants = [(s_tf[i], c_tf[i]), (np.sin(yaw), np.cos(yaw))]
        x0 = np.float32(0.15625) - s_tf[i]  # puts the v = -0.5 point next to the half-pixel tie at 0.5 px
        for x in (x0.view(np.int32) + np.arange(-300, 300, dtype=np.int32)).view(np.float32):
            tf_cells, np_cells = (_cells(-(s * width) * v + x, (c * width) * v + y) for s, c in variants)
            if tf_cells != np_cells:
                break
        else:
            continue
        break
    else:
        pytest.skip("no box found whose cells tell numpy's sin/cos from TF's")
    scene = B.gt_scene([B.Box(row=0, col=0, yaw=float(yaw), length_px=0.0, width_px=3.2 * 2.0)])
    gt = compute_ground_truth(_with_track_position(scene, 1, x, y))
    assert _occupied(gt) == tf_cells != np_cells


def test_sdc_rotation_sin_cos_are_tensorflows_not_numpys() -> None:
    # Find an SDC heading where numpy's cos/sin of the rotation differ from glibc's (TF's one-element kernel), and a
    # zero-size box whose cell depends on it.
    headings = np.linspace(0.5, 1.0, 2000, dtype=np.float32)
    angles = (np.float32(np.pi / 2) - headings).astype(np.float32)
    found = None
    for h, a in zip(headings, angles):
        sg, cg = glibc_sincos_f32(a)
        sn, cn = np.sin(a), np.cos(a)
        if (sg, cg) == (sn, cn):
            continue
        # Points (dx, 0) rotate to (c dx, s dx); try dx next to every half-pixel tie of c dx along the row.
        ties = (np.arange(20, 110) + 0.5) / (3.2 * float(cg))
        base = ties.astype(np.float32).view(np.int32)
        dx = (base[:, None] + np.arange(-40, 40, dtype=np.int32)).ravel().view(np.float32)
        zero = np.float32(0)
        glibc_pts = (cg * dx - sg * zero, sg * dx + cg * zero)
        numpy_pts = (cn * dx - sn * zero, sn * dx + cn * zero)
        ppm = np.float32(3.2)
        key = lambda p: (np.rint(p[0] * ppm), np.rint(p[1] * -ppm))  # noqa: E731
        (gc, gr), (nc, nr) = key(glibc_pts), key(numpy_pts)
        hit = np.flatnonzero(((gc != nc) | (gr != nr)) & (np.abs(gc) < 120) & (np.abs(gr) < 180))
        if hit.size:
            found = h, dx[hit[0]]
            break
    if found is None:
        pytest.skip("numpy's float32 sin/cos equal glibc's on every heading tried")
    h, x = found
    a = np.float32(np.float32(np.pi / 2) - h)
    (sg, cg), (sn, cn) = glibc_sincos_f32(a), (np.sin(a), np.cos(a))
    tf_cells = _cells(np.array([cg * x]), np.array([sg * x]))
    np_cells = _cells(np.array([cn * x]), np.array([sn * x]))
    scene = B.gt_scene([B.Box(row=0, col=0, length_px=0.0, width_px=0.0)], sdc_yaw=float(h))
    gt = compute_ground_truth(_with_track_position(scene, 1, x, np.float32(0)))
    assert _occupied(gt) == tf_cells != np_cells


def test_far_away_boxes_are_culled_only_when_no_point_can_reach_the_grid() -> None:
    rng = np.random.default_rng(7)
    n = 3000
    edge = rng.integers(0, 4, n)
    along = rng.uniform(-30, 286, n)
    across = rng.uniform(-40, 30, n)  # from 40 px outside to 30 px inside an edge
    row = np.choose(edge, [across, 255 - across, along, along])
    col = np.choose(edge, [along, along, across, 255 - across])
    boxes = [
        B.Box(row=r, col=c, yaw=y, length_px=l, width_px=w)
        for r, c, y, l, w in zip(row, col, rng.uniform(-4, 4, n), rng.uniform(1, 60, n), rng.uniform(1, 12, n))
    ]
    scene = B.gt_scene(boxes)
    agents = np.arange(1, n + 1)
    steps = np.full(n, 10)
    near = may_touch_grid(scene, agents, steps)
    c, r = box_point_cells(scene, agents, steps)
    touches = ((c >= 0) & (c < 256) & (r >= 0) & (r < 256)).any(axis=1)
    assert not np.any(touches & ~near)  # never culls a box with a point on the grid
    assert (~near).sum() > n // 4 and near.sum() > n // 4
    assert (near & ~touches).sum() < n // 5  # and the bound is not loose


def test_classes_are_rendered_separately_and_only_when_asked() -> None:
    scene = B.gt_scene(
        [
            B.Box(row=60, col=60),
            B.Box(row=90, col=90, length_px=10, width_px=4, object_type=ObjectType.PEDESTRIAN),
            B.Box(row=120, col=120, object_type=ObjectType.CYCLIST),
            B.Box(row=150, col=150, object_type=ObjectType.OTHER),
        ]
    )
    gt = compute_ground_truth(scene, ("vehicles", "pedestrians", "cyclists"))
    for cls, (r, c) in {"vehicles": (60, 60), "pedestrians": (90, 90), "cyclists": (120, 120)}.items():
        np.testing.assert_array_equal(gt[gt_key(cls, "observed_occupancy")], _waypoints(lambda k: B.rect(r, c)))
    only_peds = compute_ground_truth(scene, ("pedestrians",))
    assert set(only_peds) == {gt_key(c, f) for c in ("vehicles", "pedestrians") for f in GT_FIELDS}
    peds = only_peds[gt_key("pedestrians", "flow_origin_occupancy")]
    np.testing.assert_array_equal(peds, _waypoints(lambda k: B.rect(90, 90)))
    assert resolve_gt_classes(()) == ("vehicles",)
    assert resolve_gt_classes(("cyclists", "vehicles")) == ("vehicles", "cyclists")
    assert resolve_gt_classes(GT_CLASSES[::-1]) == GT_CLASSES
    with pytest.raises(ValueError, match="trucks"):
        compute_ground_truth(scene, ("trucks",))


def test_renders_only_the_waypoint_steps() -> None:
    assert RENDER_STEPS.tolist() == [10, 20, 30, 40, 50, 60, 70, 80, 90]
    # A car valid only between waypoint steps leaves no trace.
    blink = B.Box(row=60, col=60, valid=~B.valid_steps(RENDER_STEPS))
    gt = compute_ground_truth(B.gt_scene([blink]))
    assert not any(v.any() for v in gt.values())


def test_bad_scenes_raise_with_the_reason() -> None:
    scene = B.gt_scene([B.Box(row=60, col=60)])
    no_sdc = replace(scene, tracks=replace(scene.tracks, valid=scene.tracks.valid & (np.arange(91) != 10)))
    with pytest.raises(ScenarioValidationError, match="no valid SDC"):
        compute_ground_truth(no_sdc)
    short = replace(
        scene,
        timestamps=scene.timestamps[:50],
        tracks=replace(scene.tracks, **{f: getattr(scene.tracks, f)[:, :50] for f in ("x", "y", "z", "length",
                       "width", "height", "heading", "velocity_x", "velocity_y", "valid")}),
    )
    with pytest.raises(ScenarioValidationError, match="91 steps"):
        compute_ground_truth(short)
