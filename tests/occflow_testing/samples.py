"""Named builders of realistic SPEC §5 samples for storage tests (until/besides real rasterized ones).

They draw what the rasterizer draws: agents as oriented boxes moving over 11 history steps (binary occupancy,
attribute values constant inside each footprint), road polylines and polygons, lane-direction floats on centre
lines, a sparse 3D layout with the road repeated at every t, and ground truth with mean integer flow.
"""

from __future__ import annotations

import cv2
import numpy as np

from occflow_data.schema import GridPreset, gt_key
from occflow_data.schema import channels as ch

NUM_T = 11


def _box(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    u = np.array([-0.5, 0.5, 0.5, -0.5]) * length
    v = np.array([-0.5, -0.5, 0.5, 0.5]) * width
    return np.stack([cx + c * u - s * v, cy + s * u + c * v], axis=1)


def _fill(img: np.ndarray, poly_px: np.ndarray, value: float) -> None:
    cv2.fillPoly(img, [np.round(poly_px * 16).astype(np.int32)], value, lineType=cv2.LINE_8, shift=4)


DRAWN_AGENTS: dict[str, int] = {}  # scenario id -> agents a builder drew (what a rasterizer reports with its sample)


def realistic_sample(
    grid: GridPreset, seed: int = 0, num_agents: int = 40, gt_classes: tuple[str, ...] = ("vehicles",)
) -> dict:
    """A sample of `grid` with `num_agents` moving agents on a small road network (deterministic in `seed`)."""
    rng = np.random.default_rng(seed)
    size = grid.input_size
    ppm = grid.pixels_per_meter
    x2d = np.zeros((98, size, size), np.float32)

    # Road: a few straight and curved lanes with lines and edges, crosswalk polygons, traffic lights.
    road_center = np.zeros((size, size), np.uint8)
    road_edge = np.zeros((size, size), np.uint8)
    road_other = np.zeros((size, size), np.uint8)
    thick = max(1, int(round(0.3 * ppm)))
    for k in range(12):
        x0, y0 = rng.uniform(0, size, 2)
        ang = rng.uniform(0, np.pi)
        curv = rng.uniform(-0.002, 0.002)
        s = np.linspace(-size, size, 200)
        a = ang + curv * s
        pts = np.stack([x0 + np.cumsum(np.cos(a)) * (2 * size / 200), y0 + np.cumsum(np.sin(a)) * (2 * size / 200)], 1)
        pts_i = np.round(pts).astype(np.int32)
        lane_type = ch.ROAD_TYPES.start + int(rng.integers(0, 3))
        cv2.polylines(x2d[lane_type], [pts_i], False, 1.0, thick)
        cv2.polylines(road_center, [pts_i], False, 1, thick)
        for seg in range(len(pts_i) - 1):  # lane direction piecewise constant per segment
            d = pts[seg + 1] - pts[seg]
            th = np.arctan2(-d[1], d[0])
            m = np.zeros((size, size), np.uint8)
            cv2.line(m, tuple(pts_i[seg]), tuple(pts_i[seg + 1]), 1, thick)
            x2d[ch.LANE_DIR_COS][m > 0] = np.float32(np.cos(th))
            x2d[ch.LANE_DIR_SIN][m > 0] = np.float32(np.sin(th))
        normal = np.stack([-np.sin(a), np.cos(a)], 1) * 1.8 * ppm
        for side, typ in ((1, ch.ROAD_TYPES.start + 3 + k % 8), (-1, ch.ROAD_TYPES.start + 11 + k % 2)):
            line = np.round(pts + side * normal).astype(np.int32)
            cv2.polylines(x2d[typ], [line], False, 1.0, thick)
            cv2.polylines(road_edge if typ >= ch.ROAD_TYPES.start + 11 else road_other, [line], False, 1, thick)
        if k % 4 == 0:
            light = ch.TRAFFIC_LIGHTS.start + int(rng.integers(0, 9))
            cv2.polylines(x2d[light], [pts_i[90:110]], False, 1.0, thick)
    for _ in range(3):
        poly = _box(*rng.uniform(0.2 * size, 0.8 * size, 2), rng.uniform(0, np.pi), 4 * ppm, 12 * ppm)
        _fill(x2d[ch.ROAD_TYPES.start + 14], poly, 1.0)
        m = np.zeros((size, size), np.uint8)
        _fill(m, poly, 1)
        road_other |= m
    x2d[ch.ROAD_ALL] = (x2d[ch.ROAD_TYPES].max(0) > 0) | (road_center > 0)

    # Agents: oriented boxes moving at constant velocity; attributes constant over each footprint.
    occ3 = np.zeros((NUM_T, 3, size, size), np.uint8)  # vehicle, pedestrian, cyclist
    kinds = rng.choice(3, num_agents, p=[0.7, 0.2, 0.1])
    for i in range(num_agents):
        cx, cy = rng.uniform(0.1 * size, 0.9 * size, 2)
        yaw = rng.uniform(-np.pi, np.pi)
        speed = float(rng.uniform(0, 15)) * (rng.random() > 0.2)
        length, width = ((4.5, 2.0), (0.8, 0.8), (1.8, 0.7))[kinds[i]]
        length, width, height = length * rng.uniform(0.9, 1.3), width * rng.uniform(0.9, 1.1), rng.uniform(1.2, 2.5)
        first = int(rng.integers(0, 6)) if rng.random() < 0.3 else 0
        z = rng.uniform(-1, 1)
        for t in range(first, NUM_T):
            px = cx + np.cos(yaw) * speed * (t - 10) * 0.1 * ppm
            py = cy - np.sin(yaw) * speed * (t - 10) * 0.1 * ppm
            poly = _box(px, py, -yaw, length * ppm, width * ppm)
            occ_ch = ch.VEHICLE_OCCUPANCY.start if kinds[i] == 0 else ch.PED_CYCLIST_OCCUPANCY.start
            _fill(x2d[occ_ch + t], poly, 1.0)
            for attr, val in ((ch.Z, z), (ch.VELOCITY_X, np.cos(yaw) * speed), (ch.VELOCITY_Y, np.sin(yaw) * speed),
                              (ch.SPEED, speed)):
                _fill(x2d[attr.start + t], poly, float(np.float32(val)))
            m = np.zeros((size, size), np.uint8)
            _fill(m, poly, 1)
            occ3[t, kinds[i]] |= m
            if t == NUM_T - 1:
                for c, val in ((ch.WIDTH, width), (ch.HEIGHT, height), (ch.LENGTH, length)):
                    _fill(x2d[c], poly, float(np.float32(val)))

    # Sparse 3D: agent features per t, road features repeated at every t, sorted by (t, row, col).
    road3 = np.stack([road_center, road_edge, road_other], 0)
    dense = np.concatenate([occ3, np.broadcast_to(road3, (NUM_T, 3, size, size))], axis=1)  # [T, 6, H, W]
    t_idx, r_idx, c_idx = np.nonzero(dense.any(axis=1))
    coords = np.stack([t_idx, r_idx, c_idx], 1).astype(np.int32)
    feats = dense[t_idx, :, r_idx, c_idx].astype(np.float32)

    sample = {
        "scenario_id": f"{rng.integers(0, 2**63):016x}",
        "sdc_pose": rng.normal(0, 1000, 4).astype(np.float64),
        "input_2d": x2d,
        "input_3d_coords": coords,
        "input_3d_feats": feats,
    }
    sample.update(realistic_ground_truth(seed, gt_classes))
    DRAWN_AGENTS[sample["scenario_id"]] = num_agents  # every agent is inside the grid at the current step
    return sample


def realistic_ground_truth(seed: int, gt_classes: tuple[str, ...] = ("vehicles",)) -> dict:
    """Ground truth on the 256x256 output grid: boxes per waypoint and mean integer flow inside them."""
    rng = np.random.default_rng(seed + 1000)
    out = {}
    for cls in gt_classes:
        obs = np.zeros((8, 256, 256), np.float32)
        occl = np.zeros((8, 256, 256), np.float32)
        origin = np.zeros((8, 256, 256), np.float32)
        flow = np.zeros((8, 256, 256, 2), np.float32)
        for i in range(30):
            cx, cy = rng.uniform(20, 236, 2)
            yaw = rng.uniform(-np.pi, np.pi)
            v = rng.uniform(0, 12) * 3.2  # px per second
            target = occl if i % 6 == 5 else obs
            for k in range(8):
                for grid_k, kk in ((target, k + 1), (origin, k)):
                    poly = _box(cx + np.cos(yaw) * v * kk, cy - np.sin(yaw) * v * kk, -yaw, 14.4, 6.4)
                    _fill(grid_k[k], poly, 1.0)
                poly = _box(cx + np.cos(yaw) * v * (k + 1), cy - np.sin(yaw) * v * (k + 1), -yaw, 14.4, 6.4)
                m = np.zeros((256, 256), np.uint8)
                _fill(m, poly, 1)
                dx, dy = -round(np.cos(yaw) * v), round(np.sin(yaw) * v)
                flow[k][m > 0] = (dx, dy)
        # Overlaps get a mean of integers, like the real ground truth.
        overlap = (rng.random((8, 256, 256)) < 0.002) & (flow[..., 0] != 0)
        flow[overlap] = flow[overlap] * np.float32(2 / 3) + np.float32(1 / 3)
        out[gt_key(cls, "observed_occupancy")] = obs
        out[gt_key(cls, "occluded_occupancy")] = occl
        out[gt_key(cls, "flow_origin_occupancy")] = origin
        out[gt_key(cls, "flow")] = flow
    return out


def arbitrary_float_sample(grid: GridPreset, seed: int = 0, arbitrary_3d: bool = False) -> dict:
    """A sample whose rasters hold values no piecewise-constant or binary codec can assume (antialiased, noise);
    with `arbitrary_3d` its 3D features too (then only a webdataset shard can hold it: zarr stores voxel codes)."""
    rng = np.random.default_rng(seed)
    s = realistic_sample(grid, seed=seed, num_agents=10)
    x = s["input_2d"]
    blur = cv2.GaussianBlur(x[:22].transpose(1, 2, 0).copy(), (5, 5), 1.0).transpose(2, 0, 1)
    x[:22] = blur  # antialiased occupancy
    x[22:33] += rng.normal(0, 1e-3, x[22:33].shape).astype(np.float32) * (x[22:33] != 0)
    x[40, 5, 7] = np.float32(-0.0)
    x[70, 0, 0] = np.nan
    x[80, 1, 1] = np.inf
    x[90, 2, :] = rng.normal(size=x.shape[-1]).astype(np.float32)
    if arbitrary_3d:
        s["input_3d_feats"] = s["input_3d_feats"] * rng.uniform(0.5, 1.5, s["input_3d_feats"].shape).astype(np.float32)
    gt = s["gt_vehicles_observed_occupancy"]
    gt[gt > 0] = rng.uniform(0.1, 1.0, int((gt > 0).sum())).astype(np.float32)
    s["gt_vehicles_flow"][0, 0, 0] = (np.float32(-0.0), np.float32(0.5))
    return s


def tiny_edge_sample(grid: GridPreset) -> dict:
    """A sample with no agents, no road and no voxels at all."""
    size = grid.input_size
    out = {
        "scenario_id": "empty",
        "sdc_pose": np.zeros(4, np.float64),
        "input_2d": np.zeros((98, size, size), np.float32),
        "input_3d_coords": np.zeros((0, 3), np.int32),
        "input_3d_feats": np.zeros((0, 6), np.float32),
    }
    for f in ("observed_occupancy", "occluded_occupancy", "flow_origin_occupancy"):
        out[gt_key("vehicles", f)] = np.zeros((8, 256, 256), np.float32)
    out[gt_key("vehicles", "flow")] = np.zeros((8, 256, 256, 2), np.float32)
    DRAWN_AGENTS[out["scenario_id"]] = 0
    return out


def write_dataset(root, fmt: str, samples: list[dict], per_shard: int = 2, grid: GridPreset | None = None):
    """A dataset directory as the pipeline lays it out: shards/t-<k>.<suffix>, manifest.parquet, metadata.json."""
    from pathlib import Path

    from occflow_data.schema import CHALLENGE
    from occflow_data.dataset import write_dataset as _write_dataset

    sources = [
        {"source_file": "synthetic.tfrecord", "source_record": i, "source_offset": 100 * i} for i in range(len(samples))
    ]
    for src, s in zip(sources, samples):
        if isinstance(s, dict) and s.get("scenario_id") in DRAWN_AGENTS:  # a compact sample reports its own
            src["num_agents"] = DRAWN_AGENTS[s["scenario_id"]]
    return _write_dataset(
        Path(root), fmt, samples, grid or CHALLENGE, {"gt_classes": ["vehicles"]}, per_shard, "t", sources
    )


def assert_same_sample(expected: dict, got: dict) -> None:
    """Same keys, and every value equal bit for bit with the same dtype and shape (NaN, -0.0 included)."""
    assert sorted(got) == sorted(expected)
    for k, a in expected.items():
        b = got[k]
        if isinstance(a, str):
            assert isinstance(b, str) and a == b, k
            continue
        assert isinstance(b, np.ndarray), k
        assert b.dtype == a.dtype and b.shape == a.shape, (k, b.dtype, a.dtype, b.shape, a.shape)
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), k
        assert a.tobytes() == b.tobytes(), k
