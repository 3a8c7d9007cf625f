"""The rasterizer's compact layers (compact.CompactSample) as `.ofb` blobs, without the dense input_2d.

The same layouts the format's own encoders give from SPEC §5 arrays (occflow_data.format.arrays: channel groups,
voxel planes), built straight from id maps, masks and tables (docs/ENCODING.md, "input_2d from compact layers").
What the encoders derive from a sample (its packed occupancy and road planes) is kept in the sample's `cache`, so
the 2D and the 3D input and the manifest's voxel count share one packing.
"""

from __future__ import annotations

import numpy as np

from ..format.arrays import INPUT_3D, encode_gt, voxel_planes_blob
from ..format.blob import compress, pack_blob, shuffle_bytes
from ..format.groups import Bits, Ids, packed_bytes
from ..format.members import EncodedSample
from ..schema import channels as ch
from ..schema.grids import NUM_HISTORY_STEPS


def _ids_part(ids: np.ndarray, delta: bool = False) -> bytes:
    if delta:  # ids along a drawn line count up: their differences are mostly 0 and 1
        ids = np.diff(ids, prepend=np.zeros(1, ids.dtype))
    return compress(shuffle_bytes(ids) if ids.dtype.itemsize > 1 else ids, 9)  # small input: level 9 is cheap


def _table_part(table: np.ndarray, delta: bool = False) -> bytes:
    u = np.ascontiguousarray(table, np.float32).view(np.uint32)
    if delta:  # successive entries of a smooth table (lane segments in drawing order) differ in few bits
        u = np.diff(u, axis=1, prepend=np.zeros((u.shape[0], 1), np.uint32))
    return compress(shuffle_bytes(u), 6)


def packed_occupancy(compact) -> np.ndarray:
    """uint8 [3, 11, packed] the occupancy masks of a CompactSample as bit planes (undrawn ones all zero)."""
    cached = compact.cache.get("packed_occupancy")
    if cached is not None:
        return cached
    a, p = compact.agents, compact.size * compact.size
    out = np.zeros((3, NUM_HISTORY_STEPS, packed_bytes(p)), np.uint8)
    for c, t in zip(*np.nonzero(a.occupancy_drawn)):
        out[c, t] = np.packbits(a.occupancy[c, t].reshape(-1))
    compact.cache["packed_occupancy"] = out
    return out


def _mask_and_stream(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(packed plane of ids != 0, the non-zero ids in raster order) of an id map."""
    mask = ids.reshape(-1) != 0
    return np.packbits(mask), ids.reshape(-1)[mask]


def encode_input_2d_compact(compact, occupancy: np.ndarray | None = None) -> bytes:
    """input_2d of a CompactSample: occupancy planes, per-step agent ids with their attribute table, box ids and
    sizes, road planes, lane segment ids and their cos/sin (docs/ENCODING.md, "input_2d from compact layers").

    Args:
        occupancy: packed_occupancy(compact), when the caller has it already.
    """
    a, r, size = compact.agents, compact.road, compact.size
    occ3 = packed_occupancy(compact) if occupancy is None else occupancy
    occ = np.concatenate([occ3[0], occ3[1] | occ3[2]])  # vehicle t0..t10, pedestrian or cyclist t0..t10
    n_planes = 2 * NUM_HISTORY_STEPS
    parts = [compress(occ, 1)]
    groups: list[dict] = [Bits(list(range(n_planes)), 0, list(range(n_planes)), n_planes).to_dict()]

    # Attribute channels: each step's agent ids at its occupied pixels (the union of its two occupancy planes).
    n_agents = len(a.classes)
    streams = [ids[ids != 0] for ids in a.ids]
    union_counts = np.bitwise_count(occ[:NUM_HISTORY_STEPS] | occ[NUM_HISTORY_STEPS:]).sum(axis=1, dtype=np.int64)
    if union_counts.tolist() != [len(s) for s in streams]:
        raise AssertionError("agent id maps and occupancy planes disagree")  # a rasterizer bug, never data
    stream = np.concatenate(streams)
    table = a.attributes.transpose(2, 1, 0).reshape(4 * NUM_HISTORY_STEPS, n_agents)  # row k * 11 + t
    parts += [_ids_part(stream), _table_part(table)]
    offset = 0
    for t, s in enumerate(streams):
        rows = [g.start + t for g in (ch.Z, ch.VELOCITY_X, ch.VELOCITY_Y, ch.SPEED)]
        groups.append(Ids(rows, mask=0, nplanes=n_planes, planes=[t, NUM_HISTORY_STEPS + t], ids=1, offset=offset,
                          count=len(s), total=len(stream), id_bytes=stream.dtype.itemsize, table=2, k=n_agents,
                          tn=len(table), trows=[k * NUM_HISTORY_STEPS + t for k in range(4)]).to_dict())
        offset += len(s)

    def id_group(rows: list[int], ids: np.ndarray, table: np.ndarray, delta: bool = False) -> dict:
        first = len(parts)
        mask, values = _mask_and_stream(ids)
        parts.extend([compress(mask, 1), _ids_part(values, delta), _table_part(table, delta)])
        return Ids(rows, mask=first, nplanes=1, planes=[0], ids=first + 1, offset=0, count=len(values),
                   total=len(values), id_bytes=values.dtype.itemsize, table=first + 2, k=table.shape[1], tn=len(table),
                   trows=list(range(len(rows))), table_delta=delta, ids_delta=delta).to_dict()

    groups.append(id_group([ch.WIDTH, ch.HEIGHT, ch.LENGTH], a.box_ids, a.sizes.T))
    drawn = np.flatnonzero(r.drawn)
    road = np.packbits(r.masks[drawn].reshape(len(drawn), -1), axis=1)
    road_rows = [ch.ROAD_ALL + int(k) for k in drawn]
    groups.append(Bits(road_rows, len(parts), list(range(len(drawn))), len(drawn)).to_dict())
    parts.append(compress(road, 3))
    if r.lane is not None:
        groups.append(
            id_group([ch.LANE_DIR_COS, ch.LANE_DIR_SIN], r.lane.ids, np.stack([r.lane.cos, r.lane.sin]), True)
        )
    header = {"kind": "raster", "dtype": "<f4", "shape": [len(ch.INPUT_2D_CHANNELS), size, size], "channel_axis": 0,
              "groups": groups}
    return pack_blob(header, parts)



def packed_road_groups(compact) -> np.ndarray:
    """uint8 [3, packed] the road groups of a CompactSample as bit planes (computed once per sample)."""
    got = compact.cache.get("packed_road_groups")
    if got is None:
        got = compact.cache["packed_road_groups"] = np.packbits(compact.road.groups.reshape(3, -1), axis=1)
    return got


def encode_input_3d_compact(compact, occupancy: np.ndarray | None = None) -> bytes:
    """The 3D input of a CompactSample: its occupancy masks (packed_occupancy) and road groups as bit planes."""
    occ = packed_occupancy(compact) if occupancy is None else occupancy
    road = packed_road_groups(compact)
    size = compact.size
    return voxel_planes_blob(occ.reshape(3 * NUM_HISTORY_STEPS, -1), road, NUM_HISTORY_STEPS, size, size)



def sample_counts(compact) -> dict[str, int]:
    """The manifest's num_agents (agents drawn at the current step) and num_voxels of a CompactSample (-1: none)."""
    if compact.agents is None:
        return {"num_agents": -1, "num_voxels": -1}
    voxels = -1
    if compact.with_input_3d:
        occ = packed_occupancy(compact)
        road = np.bitwise_or.reduce(packed_road_groups(compact), axis=0)
        voxels = int(np.bitwise_count(np.bitwise_or.reduce(occ, axis=0) | road).sum(dtype=np.int64))
    return {"num_agents": int(compact.agents.num_current), "num_voxels": voxels}


def encode_compact(compact) -> EncodedSample:
    """A CompactSample as stored values (member order: scenario id, sdc_pose, input_2d, the 3D input, gt_*), with
    its ground-truth flag and manifest counts: what a shard writer takes."""
    compact.check_current()
    out: dict[str, object] = {"scenario_id": compact.scenario_id, "sdc_pose": np.asarray(compact.sdc_pose, np.float64)}
    occupancy = packed_occupancy(compact) if compact.with_input_2d or compact.with_input_3d else None
    if compact.with_input_2d:
        out["input_2d"] = encode_input_2d_compact(compact, occupancy)
    if compact.with_input_3d:
        out[INPUT_3D] = encode_input_3d_compact(compact, occupancy)
    for key in sorted(compact.ground_truth):
        out[key] = encode_gt(key, compact.ground_truth[key], compact.flow_fractions.get(key))
    return EncodedSample(out, bool(compact.ground_truth), sample_counts(compact))
