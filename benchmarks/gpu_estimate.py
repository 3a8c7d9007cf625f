"""Time and memory of the paper presets on a GPU, on paper: FLOPs, op counts and saved activations counted on the CPU.

    .venv/bin/python benchmarks/gpu_estimate.py [--json benchmarks/gpu_estimate.json]

For HOPE-Swin and HOPE-3D at the paper preset and grid, batch 1, train mode, bf16 autocast (what the paper configs'
`amp` runs on a GPU), one training step is counted without computing it: the model runs on fake tensors (shapes
and dtypes only, torch's FakeTensorMode) under

- torch.utils.flop_counter.FlopCounterMode: the FLOPs of the matmuls, convolutions and attention, forward and
  backward (elementwise ops are not counted);
- a dispatch-mode counter: the aten ops of the forward and the backward (each is one or more GPU kernels);
- saved_tensors_hooks: the bytes autograd keeps for the backward pass (tensors, not parameters) = the activation
  memory held when the backward starts;

and hope_loss runs for real on outputs of the paper shapes (its saved tensors and ops; float32, as it runs).
Memory: parameters in float32 with their gradients and AdamW's two moments (16 B per parameter) + per sample the
saved activations, plus 10% and twice the largest saved tensor for the backward's transients and allocator
slack. Time on an H100 SXM (989 TFLOPS dense bf16, 3.35 TB/s): the GPU's time is the counted FLOPs at 25-50% of
peak, plus the saved bytes moved four times (written, read back, their gradients written and read) at 50-80% of
the bandwidth, plus 1-3 us per op (the shortest a kernel takes); the host issues the ops at 5-10 us each
(eager PyTorch's dispatch and launch), asynchronously, so a step takes the longer of the two. The range runs from
the optimistic to the pessimistic end of every assumption.

HOPE-3D's sparse encoder runs spconv on a GPU, not the dense emulation a CPU runs, so it is counted apart from the
real input: its rulebook (the active (output, input) site pairs of every convolution, from the voxels of a
rasterized scene) gives FLOPs = 2 x pairs x c_in x c_out (backward twice that), and its saved features are the
active sites' (input of each convolution, the batch norm and ReLU outputs); the rest of the model is counted on
fake tensors as above, fed the encoder's output shapes.

The JSON this writes (`benchmarks/gpu_estimate.json`) is what docs/MODEL.md quotes and what gpu_check.py prints
beside its measured figures. These are estimates from counts, not measurements of a GPU.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

import torch
import torch.nn.functional as F
from torch.utils._python_dispatch import TorchDispatchMode

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # the repo's packages, also from a bare checkout

from hope_model import create_model  # noqa: E402
from hope_model.model.encoders.sparse3d import T_STRIDED_STAGES  # noqa: E402
from hope_model.training.losses import hope_loss  # noqa: E402
from occflow_data.raster.config import RasterConfig  # noqa: E402
from occflow_data.raster.sample import rasterize_sample  # noqa: E402
from occflow_data.schema.grids import get_grid  # noqa: E402
from occflow_data.synth import generate_scenarios  # noqa: E402
from occflow_data.torch_adapters import collate_samples  # noqa: E402

WOMD_DIR = REPO / ".." / "shared" / "data" / "womd"
H100 = {"name": "H100 SXM", "bf16_tflops": 989.4, "bandwidth_tb_s": 3.35, "usable_gib": 76.0}
FLOP_UTIL = (0.50, 0.25)  # optimistic, pessimistic share of the peak for the counted matmuls / convolutions
BW_UTIL = (0.80, 0.50)
US_PER_OP = (5.0, 10.0)  # host: dispatch + launch of one op
GPU_US_PER_OP = (1.0, 3.0)  # device: the shortest a kernel takes
TRAFFIC = 4  # saved activations: written, read back, their gradients written and read
ASSUMPTIONS = {"flop_utilization": FLOP_UTIL, "bandwidth_utilization": BW_UTIL, "host_us_per_op": US_PER_OP,
               "gpu_us_per_op": GPU_US_PER_OP, "activation_traffic": TRAFFIC, "static_bytes_per_parameter": 16,
               "activation_slack": "x1.10 + 2 x the largest saved tensor"}


class OpCounter(TorchDispatchMode):
    """Counts the aten ops dispatched while active."""

    def __init__(self) -> None:
        super().__init__()
        self.ops: Counter = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.ops[func.name()] += 1
        return func(*args, **(kwargs or {}))


class SavedBytes:
    """saved_tensors_hooks that total the bytes of the non-parameter tensors autograd saves (each storage once)."""

    def __init__(self) -> None:
        self.storages: dict[int, int] = {}

    def pack(self, t: torch.Tensor) -> torch.Tensor:
        if not (t.is_leaf and t.requires_grad):
            s = t.untyped_storage()
            self.storages[id(s) if isinstance(t, torch._subclasses.FakeTensor) else s.data_ptr()] = s.nbytes()
        return t

    def hooks(self):
        return torch.autograd.graph.saved_tensors_hooks(self.pack, lambda t: t)

    @property
    def total(self) -> int:
        return sum(self.storages.values())

    @property
    def largest(self) -> int:
        return max(self.storages.values(), default=0)


def scene_batch(grid_name: str) -> tuple[dict, str]:
    """One rasterized scene as a batch: the real WOMD Scenario record when ../shared has it, else a synthetic one."""
    grid = get_grid(grid_name)
    path = WOMD_DIR / "motion_data_one_scenario.tfrecord"
    if path.is_file():
        from occflow_data.readers.womd import read_scenarios

        scenario, source = next(iter(read_scenarios(path))), "real WOMD scene 637f20cafde22ff8"
    else:
        scenario, source = generate_scenarios(1, seed=0)[0], "synthetic scene (generate_scenarios seed 0)"
    b = collate_samples([rasterize_sample(scenario, grid, RasterConfig())])
    return {k: v for k, v in b.items() if isinstance(v, torch.Tensor) and k != "sdc_pose"}, source


def sparse_rulebook(coords: torch.Tensor, spatial_shape: tuple[int, int, int], in_feats: int,
                    channels: tuple[int, ...]) -> dict:
    """Active sites, rulebook pairs, FLOPs and saved bytes (bf16) of the sparse 3D encoder on these voxels."""
    t, h, w = spatial_shape
    mask = torch.zeros(1, 1, t, h, w)
    mask[0, 0, coords[:, 1].long(), coords[:, 2].long(), coords[:, 3].long()] = 1.0
    ones = torch.ones(1, 1, 3, 3, 3)
    layers = []

    def conv(m_in: torch.Tensor, cin: int, cout: int, stride) -> torch.Tensor:
        if stride == 1:  # submanifold: outputs at the active inputs, pairs with their active neighbours
            m_out = m_in
            pairs = float((F.conv3d(m_in, ones, padding=1) * m_out).sum())
        else:
            m_out = (F.max_pool3d(m_in, 3, stride, 1) > 0).float()
            pairs = float(F.conv3d(m_in, ones, stride=stride, padding=1).sum())
        a_in, a_out = float(m_in.sum()), float(m_out.sum())
        layers.append({"c_in": cin, "c_out": cout, "stride": stride, "active_in": int(a_in), "active_out": int(a_out),
                       "pairs": int(pairs), "fwd_flops": 2.0 * pairs * cin * cout,
                       "saved_bytes": 2.0 * (a_in * cin + 2 * a_out * cout)})
        return m_out

    m = conv(mask, in_feats, channels[0], 1)
    prev = channels[0]
    for i, c in enumerate(channels):
        m = conv(m, prev, c, (2 if i in T_STRIDED_STAGES else 1, 2, 2))
        m = conv(m, c, c, 1)
        m = conv(m, c, c, 1)
        prev = c
    fwd = sum(x["fwd_flops"] for x in layers)
    return {"voxels": int(coords.shape[0]), "layers": layers, "fwd_flops": fwd, "bwd_flops": 2 * fwd,
            "saved_bytes": sum(x["saved_bytes"] for x in layers), "ops": 3 * len(layers)}


def count_model(variant: str, batch: dict, preset: str = "paper", grid: str = "paper") -> dict:
    """FLOPs, ops and saved bytes of one training step (batch 1), on fake tensors."""
    from torch._subclasses.fake_tensor import FakeTensorMode
    from torch.utils.flop_counter import FlopCounterMode

    torch.manual_seed(0)
    model = create_model(variant, preset, grid).train()
    params = sum(p.numel() for p in model.parameters())
    sparse = None
    if model.sparse3d is not None:  # spconv on a GPU: counted from the rulebook; the rest is fed its output shapes
        enc = model.sparse3d
        sparse = sparse_rulebook(batch["input_3d_coords"], enc.spatial_shape, batch["input_3d_feats"].shape[1],
                                 model.cfg.sparse_channels)
        sizes = [model.grid.input_size // 2 ** (i + 1) for i in range(len(enc.stages))]
        shapes = [(1, c, s, s) for c, s in zip(enc.channels(), sizes)]
        enc.forward = lambda coords, feats, b: [torch.zeros(s, dtype=torch.bfloat16, requires_grad=True)
                                                for s in shapes]
    flops_fwd, flops_bwd = FlopCounterMode(display=False), FlopCounterMode(display=False)
    ops_fwd, ops_bwd, saved = OpCounter(), OpCounter(), SavedBytes()
    with FakeTensorMode(allow_non_fake_inputs=True):
        with flops_fwd, ops_fwd, saved.hooks(), torch.autocast("cpu", dtype=torch.bfloat16):
            out = model(batch)
        surrogate = sum(v.float().mean() for k, v in out.items() if k != "kl") + out["kl"].float()
        shapes_out = {k: tuple(v.shape) for k, v in out.items()}
        with flops_bwd, ops_bwd:
            surrogate.backward()
    by_module = {}
    for name, counts in flops_fwd.get_flop_counts().items():
        if name.count(".") == 1:
            by_module[name.split(".", 1)[1]] = sum(counts.values())

    # the loss, for real on outputs of the paper shapes (float32, outside autocast, as hope_loss runs)
    g = torch.Generator().manual_seed(0)
    outputs = {k: (torch.randn(s, generator=g) if s else torch.tensor(0.0)).requires_grad_() for k, s in
               shapes_out.items()}
    loss_saved, loss_ops = SavedBytes(), OpCounter()
    flops_loss = FlopCounterMode(display=False)
    with loss_saved.hooks(), loss_ops, flops_loss:
        total, _ = hope_loss(outputs, batch, model.cfg)
        total.backward()

    res = {
        "variant": variant, "parameters": params, "output_shapes": shapes_out,
        "fwd_flops": flops_fwd.get_total_flops(), "bwd_flops": flops_bwd.get_total_flops(),
        "fwd_flops_by_module": by_module,
        "fwd_ops": sum(ops_fwd.ops.values()), "bwd_ops": sum(ops_bwd.ops.values()),
        "saved_bytes": saved.total, "largest_saved_bytes": saved.largest,
        "loss_saved_bytes": loss_saved.total, "loss_ops": sum(loss_ops.ops.values()),
        "loss_flops": flops_loss.get_total_flops(),
    }
    if sparse is not None:
        res["sparse3d"] = sparse
    return res


def estimate(c: dict, gpu: dict = H100) -> dict:
    """Peak memory per sample, the static part, the batch that fits, and the step time per sample."""
    sparse = c.get("sparse3d") or {"fwd_flops": 0, "bwd_flops": 0, "saved_bytes": 0, "ops": 0}
    flops = c["fwd_flops"] + c["bwd_flops"] + sparse["fwd_flops"] + sparse["bwd_flops"] + c["loss_flops"]
    act = (c["saved_bytes"] + c["loss_saved_bytes"] + sparse["saved_bytes"]) * 1.10 + 2 * c["largest_saved_bytes"]
    static = 16 * c["parameters"]
    ops = c["fwd_ops"] + c["bwd_ops"] + c["loss_ops"] + 3 * sparse["ops"]
    moved = TRAFFIC * (c["saved_bytes"] + c["loss_saved_bytes"] + sparse["saved_bytes"])

    usable = gpu["usable_gib"] * 2**30
    est = {
        "gpu": gpu["name"], "step_flops_per_sample": flops, "ops_per_step": ops,
        "static_gib": round(static / 2**30, 2), "activations_gib_per_sample": round(act / 2**30, 2),
        "peak_gib_batch_1": round((static + act) / 2**30, 2),
        "batch_that_fits": int((usable - static) // act), "usable_gib": gpu["usable_gib"],
        # compute and traffic scale with the batch; the ops (kernels) per step do not
        "compute_s_per_sample": [round(flops / (u * gpu["bf16_tflops"] * 1e12), 4) for u in FLOP_UTIL],
        "traffic_s_per_sample": [round(moved / (u * gpu["bandwidth_tb_s"] * 1e12), 4) for u in BW_UTIL],
        "kernel_floor_s_per_step": [round(ops * u * 1e-6, 4) for u in GPU_US_PER_OP],
        "host_s_per_step": [round(ops * u * 1e-6, 4) for u in US_PER_OP],
    }
    est["step_s_batch_1"] = step_s_at(est, 1)
    return est


def step_s_at(est: dict, batch: int) -> list[float]:
    """[optimistic, pessimistic] step time at `batch`: the longer of the GPU's work and the host's issuing of it."""
    out = []
    for i in (0, 1):
        per_sample = est["compute_s_per_sample"][i] + est["traffic_s_per_sample"][i]
        gpu = batch * per_sample + est["kernel_floor_s_per_step"][i]
        out.append(round(max(gpu, est["host_s_per_step"][i]), 3))
    return out


def peak_gib_at(est: dict, batch: int) -> float:
    return round(est["static_gib"] + batch * est["activations_gib_per_sample"], 2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", default=["swin", "3d"])
    ap.add_argument("--json", type=Path, default=REPO / "benchmarks" / "gpu_estimate.json")
    ap.add_argument("--recompute", action="store_true",
                    help="only redo the estimates from the counts already in --json (after changing an assumption)")
    args = ap.parse_args()
    if args.recompute:
        res = json.loads(args.json.read_text())
        for v in res["variants"].values():
            v["estimate"] = estimate(v["counts"])
        res["assumptions"] = ASSUMPTIONS
        args.json.write_text(json.dumps(res, indent=1) + "\n")
        print(json.dumps({k: v["estimate"] for k, v in res["variants"].items()}))
        return
    t0, c0 = time.perf_counter(), time.process_time()
    batch, source = scene_batch("paper")
    res = {"what": "estimates from counts on the CPU, not GPU measurements (benchmarks/gpu_estimate.py)",
           "preset": "paper", "grid": "paper", "autocast": "bfloat16", "scene": source, "gpu": H100,
           "assumptions": ASSUMPTIONS,
           "loadavg_start": os.getloadavg(), "variants": {}}
    for variant in args.variants:
        counts = count_model(variant, batch)
        res["variants"][variant] = {"counts": counts, "estimate": estimate(counts)}
        print(json.dumps({variant: res["variants"][variant]["estimate"]}), flush=True)
    res["wall_s"], res["cpu_s"] = round(time.perf_counter() - t0, 1), round(time.process_time() - c0, 1)
    res["loadavg_end"] = os.getloadavg()
    args.json.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
