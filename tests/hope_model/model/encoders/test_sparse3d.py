from __future__ import annotations

import torch

from hope_model.model.encoders import Sparse3DEncoder
from hope_model.model.sparse import dense_volume_from_coords


def test_stage_shapes_time_folding_and_sparsity():
    enc = Sparse3DEncoder(6, (2, 3, 4, 5, 6), (11, 64, 64), backend="dense").eval()
    assert enc.stage_times == [11, 6, 6, 3, 3]  # T halved at stages 2 and 4
    assert enc.channels() == [22, 18, 24, 15, 18] and enc.reduction() == [2, 4, 8, 16, 32]
    coords = torch.tensor([[0, 0, 0, 0], [0, 10, 63, 63], [1, 5, 32, 32]])
    feats = torch.rand(3, 6)
    outs = enc(coords, feats, 2)
    assert [tuple(o.shape) for o in outs] == [(2, c, 64 // r, 64 // r) for c, r in zip(enc.channels(), enc.reduction())]
    # stage 1 output of sample 1 is non-zero only near its one voxel (row, col 32 -> 16 at stride 2)
    s1 = outs[0][1].abs().sum(0)
    nz = s1.nonzero()
    assert len(nz) > 0 and int(nz.min()) >= 14 and int(nz.max()) <= 18
    # folding: channel c * T + t of the output is stage-1 feature c at time t
    x = enc.stages[0](enc.stem(dense_volume_from_coords(coords, feats, 2, (11, 64, 64)))).dense()
    assert torch.equal(outs[0][1, 1 * 11 + 5], x[1, 1, 5])
