"""benchmarks/gpu_check.py's CPU rehearsal: the parts that do not need CUDA run and report."""

from __future__ import annotations

import json

import torch


def test_cpu_rehearsal_trains_both_variants_in_bf16_runs_ddp_and_predicts_with_tta(tmp_path, capsys):
    """One torch thread: 2 OpenMP threads on a busy 2-core VM mostly spin (10x the CPU time of one, measured)."""
    from benchmarks import gpu_check as mod

    out = tmp_path / "report.json"
    code = mod.main(["--device", "cpu", "--tiny", "--steps", "1", "--warmup", "0", "--amp", "--batch", "1",
                     "--predict-scenes", "1", "--threads", "1", "--json", str(out)])
    report = json.loads(out.read_text())
    parts = report["parts"]
    assert code == 0 and report["ok"], {k: v.get("error") for k, v in parts.items()}
    assert set(parts) == {"env", "train_swin", "train_3d", "spconv_vs_dense", "ddp", "predict_tta"}
    for v in ("swin", "3d"):
        t = parts[f"train_{v}"]
        assert (t["preset"], t["grid"], t["amp"], t["batch"]) == ("tiny", "challenge", "bfloat16", 1)
        # the CPU steps run in the default layout; channels_last is checked by a forward against it
        assert t["channels_last"] == "forward" and 0 <= t["channels_last_rel_diff"] <= t["loss_rtol"]
        assert 0 < t["loss_fp32"] and 0 <= t["loss_rel_diff"] <= t["loss_rtol"] == 0.02
        assert t["losses_finite"] and t["step_s_median"] > 0 and t["samples_per_s"] > 0
        assert t["memory_measure"] == "cpu_peak_rss" and t["peak_memory_mb"] > 100
        assert t["estimate"] is None  # estimates exist for the paper presets only
    assert parts["train_3d"]["sparse_backend"] == "dense"
    if not parts["env"]["spconv"]:
        assert "spconv is not importable" in parts["spconv_vs_dense"]["skipped"]
    assert parts["ddp"]["backend"] == "gloo" and parts["ddp"]["equal_weights"] and parts["ddp"]["steps"] == 1
    assert parts["predict_tta"]["files"] == ["occupancy_flow_submission.binproto-00000-of-00001", "submission.tar.gz"]
    assert not torch.cuda.is_available() or parts["env"]["gpu"]
    # one summary table, printed and in the JSON
    rows = report["summary"]
    assert [r[0] for r in rows] == ["part", *parts, "total"] and rows[-1][1] == "ok"
    printed = capsys.readouterr().out
    assert all(r[0] in printed for r in rows) and "loss vs fp32" in printed and "budget 480.0 s" in printed
