"""benchmarks/gpu_check.py's CPU rehearsal: the parts that do not need CUDA run and report."""

from __future__ import annotations

import json

import torch



def test_cpu_rehearsal_trains_both_variants_in_bf16_runs_ddp_and_predicts_with_tta(tmp_path):
    from benchmarks import gpu_check as mod

    out = tmp_path / "report.json"
    code = mod.main(["--device", "cpu", "--tiny", "--steps", "1", "--warmup", "0", "--amp", "--json", str(out)])
    report = json.loads(out.read_text())
    parts = report["parts"]
    assert code == 0 and report["ok"], {k: v.get("error") for k, v in parts.items()}
    assert set(parts) == {"env", "train_swin", "train_3d", "spconv_vs_dense", "ddp", "predict_tta"}
    for v in ("swin", "3d"):
        t = parts[f"train_{v}"]
        assert (t["preset"], t["grid"], t["amp"], t["channels_last"]) == ("tiny", "challenge", "bfloat16", True)
        assert t["losses_finite"] and t["step_s_median"] > 0 and t["samples_per_s"] > 0
        assert t["memory_measure"] == "cpu_peak_rss" and t["peak_memory_mb"] > 100
    assert parts["train_3d"]["sparse_backend"] == "dense"
    if not parts["env"]["spconv"]:
        assert "spconv is not importable" in parts["spconv_vs_dense"]["skipped"]
    assert parts["ddp"]["backend"] == "gloo" and parts["ddp"]["equal_weights"] and parts["ddp"]["steps"] == 2
    assert parts["predict_tta"]["files"] == ["occupancy_flow_submission.binproto-00000-of-00001", "submission.tar.gz"]
    assert not torch.cuda.is_available() or parts["env"]["gpu"]
