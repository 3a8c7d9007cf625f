"""Greedy SWA: the running mean takes a snapshot only when the validation score does not drop."""

from __future__ import annotations

import torch
from torch import nn

from hope_model.training.swa import GreedySwa, swapped_weights


def _state(w: float, n: int) -> dict:
    return {"w": torch.full((2,), w), "bn.running_mean": torch.full((1,), w), "bn.num_batches_tracked": torch.tensor(n)}


def test_greedy_average_accepts_only_non_decreasing_scores():
    swa = GreedySwa(_state(1.0, 10), score=0.5)
    c = swa.candidate(_state(3.0, 20))
    assert c["w"].tolist() == [2.0, 2.0] and c["bn.num_batches_tracked"].item() == 20
    assert swa.average["w"].tolist() == [1.0, 1.0]  # candidate() leaves the average alone
    assert swa.offer(c, 0.5)  # equal: accepted
    assert swa.count == 2
    c = swa.candidate(_state(8.0, 30))  # (2*2 + 8) / 3 = 4
    assert c["w"].tolist() == [4.0, 4.0]
    assert not swa.offer(c, 0.49)  # validation dropped: rejected
    assert swa.count == 2 and swa.average["w"].tolist() == [2.0, 2.0] and swa.best == 0.5
    c = swa.candidate(_state(5.0, 40))  # (2*2 + 5) / 3 = 3
    assert swa.offer(c, 0.7)
    assert swa.average["w"].tolist() == [3.0, 3.0] and swa.average["bn.running_mean"].item() == 3.0
    again = GreedySwa.from_state_dict(swa.state_dict())
    assert again.count == 3 and again.best == 0.7 and torch.equal(again.average["w"], swa.average["w"])


def test_swapped_weights_restores_the_model():
    m = nn.Linear(2, 1)
    before = {k: v.clone() for k, v in m.state_dict().items()}
    other = {k: torch.zeros_like(v) for k, v in before.items()}
    with swapped_weights(m, other):
        assert torch.count_nonzero(m.weight) == 0
    assert all(torch.equal(m.state_dict()[k], v) for k, v in before.items())


def test_swa_phase_of_a_real_run_averages_greedily(tmp_path):
    """hope-train --swa-epochs 1: snapshots after the main phase join the average only if validation holds."""
    import json
    import shutil

    from hope_model.checkpoint import load_checkpoint
    from hope_model.training.train import train
    from hope_model.training.train_config import config_from_dict

    from occflow_testing import train_data as h

    shards = h.write_dataset(tmp_path / "train", h.rasterized_samples(2, seed=31), "zarr", per_shard=2)
    val = h.write_dataset(tmp_path / "val", h.rasterized_samples(2, seed=32), "webdataset", per_shard=1)
    run = tmp_path / "run"

    def cfg(resume: bool):
        return config_from_dict({
            "out": str(run), "max_steps": 1, "seed": 0, "log_every": 1, "ckpt_every": 1, "resume": resume,
            "progress": False, "deterministic": True,
            "data": {"shards": str(shards), "val_shards": str(val), "batch_size": 1},
            "swa": {"epochs": 1, "lr": 1e-3, "snapshots_per_epoch": 2},
        })

    # main phase (1 step), then each SWA step (2 steps, a snapshot after each), keeping every step's weights
    weights = []
    for k in range(3):
        result = train(cfg(resume=k > 0), halt_after=1 if k < 2 else None)
        assert result.step == k + 1
        weights.append(load_checkpoint(run / "last.pt")["model"])
        shutil.copy(run / "last.pt", tmp_path / f"step{k + 1}.pt")

    events = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    start = [e for e in events if e.get("event") == "swa_start"]
    snaps = [e for e in events if e.get("event") == "swa_snapshot"]
    assert len(start) == 1 and start[0]["step"] == 1
    assert [s["step"] for s in snaps] == [2, 3]
    best = start[0]["score"]
    members = [weights[0]]
    for s, w in zip(snaps, weights[1:]):
        assert s["accepted"] == (s["score"] >= best)
        if s["accepted"]:
            best = s["score"]
            members.append(w)
        assert s["count"] == len(members) and s["best"] == best
    swa = load_checkpoint(run / "swa.pt")
    assert swa["swa"] == {"count": len(members), "best": best}
    assert swa["model_args"] == load_checkpoint(run / "last.pt")["model_args"]
    for key, value in swa["model"].items():
        if value.is_floating_point():
            expected = sum(m[key] for m in members) / len(members)
            torch.testing.assert_close(value, expected, rtol=0, atol=1e-6)
        else:
            assert torch.equal(value, members[-1][key])
    # the SWA phase trained at the SWA rate, and the weights did move
    assert [e["lr"] for e in events if "loss" in e] == [2.5e-4, 1e-3, 1e-3]
    assert any(not torch.equal(weights[0][k], weights[2][k]) for k in weights[0])
