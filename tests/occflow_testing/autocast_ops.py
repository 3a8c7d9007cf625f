"""Recording the aten ops of a training step under CPU autocast, to catch what only CUDA autocast would refuse.

CPU autocast runs ops that CUDA autocast refuses (aten::binary_cross_entropy: "unsafe to autocast"), so a CPU run
cannot fail where the first GPU run would. `OpRecorder` sees every aten op (a TorchDispatchMode) and, through a
TorchFunctionMode on the Python calls they come from, whether that call ran inside an autocast region. For every
op recorded inside one, it asks CUDA autocast's own kernel (a redispatch to the AutocastCUDA key on meta copies of
the arguments: no GPU needed, CPU tensors are never cast by it) whether it refuses the op. Regions named by the
caller (`region("loss")`, or `wrap(module, name, label)` around a function) label the ops run inside them, so a
test can require float32 there.
"""

from __future__ import annotations

import contextlib
import functools
from dataclasses import dataclass, field

import torch
from torch._C import DispatchKey, DispatchKeySet
from torch.overrides import TorchFunctionMode
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_leaves, tree_map

REDUCED = (torch.bfloat16, torch.float16)
# Ops that only convert: a cast of a reduced-precision tensor into float32 is how a loss leaves autocast's dtypes.
CASTS = {"aten::_to_copy", "aten::to.dtype", "aten::to.dtype_layout", "aten::copy_"}


@dataclass
class Op:
    """One recorded aten op."""

    name: str  # "aten::mm", "aten::add.Tensor"
    in_autocast: bool  # the Python call it came from ran inside an autocast region
    region: str | None  # the innermost labelled region, e.g. "loss"
    phase: str | None  # the outermost labelled region, e.g. "train" or "validation"
    inputs: tuple[torch.dtype, ...]  # dtypes of the floating-point tensor arguments
    outputs: tuple[torch.dtype, ...]

    def reduced(self) -> bool:
        """Runs in reduced precision: a bf16/fp16 output, or a bf16/fp16 input to anything but a cast to float32."""
        if any(d in REDUCED for d in self.outputs):
            return True
        return any(d in REDUCED for d in self.inputs) and self.name not in CASTS


@dataclass(repr=False)
class OpRecorder:
    """Record aten ops while active (`with recorder:`); `refused` lists the ops CUDA autocast would refuse."""

    device_type: str = "cpu"
    ops: list[Op] = field(default_factory=list)
    refused: dict[str, str] = field(default_factory=dict)  # op name -> CUDA autocast's message (first line)
    _labels: list[str] = field(default_factory=list)
    _in_autocast: bool = False
    _probed: dict[str, str | None] = field(default_factory=dict)

    def __repr__(self) -> str:
        return f"OpRecorder({len(self.ops)} ops, refused={self.refused})"

    def __enter__(self) -> OpRecorder:
        self._stack = contextlib.ExitStack()
        self._stack.enter_context(_Ops(self))  # below: sees the aten ops
        self._stack.enter_context(_Calls(self))  # above: sees the Python calls and their autocast state
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    @contextlib.contextmanager
    def region(self, label: str):
        """Label the ops run inside (regions nest: `phase` is the outermost label, `region` the innermost)."""
        self._labels.append(label)
        try:
            yield
        finally:
            self._labels.pop()

    def wrap(self, monkeypatch, owner, name: str, label: str) -> None:
        """Replace `owner.name` (a function, looked up at call time) by one that runs it in `region(label)`."""
        fn = getattr(owner, name)

        @functools.wraps(fn)
        def labelled(*args, **kwargs):
            with self.region(label):
                return fn(*args, **kwargs)

        monkeypatch.setattr(owner, name, labelled)

    def where(self, *, phase: str | None = None, region: str | None = None) -> list[Op]:
        """The ops of a phase and/or region."""
        return [o for o in self.ops if (phase is None or o.phase == phase) and (region is None or o.region == region)]

    def _record(self, func, args, kwargs, out) -> None:
        name = func.name()
        floats = lambda tree: tuple(  # noqa: E731
            t.dtype for t in tree_leaves(tree) if isinstance(t, torch.Tensor) and t.is_floating_point()
        )
        self.ops.append(Op(name, self._in_autocast, self._labels[-1] if self._labels else None,
                           self._labels[0] if self._labels else None, floats((args, kwargs)), floats(out)))
        if self._in_autocast:
            message = self._cuda_refusal(func, args, kwargs)
            if message is not None:
                self.refused.setdefault(name, message)

    def _cuda_refusal(self, func, args, kwargs) -> str | None:
        """CUDA autocast's error for this op (None: it runs it), asked of its AutocastCUDA kernel on meta tensors."""
        name = func.name()
        if name not in self._probed:
            message = None
            if torch._C._dispatch_has_kernel_for_dispatch_key(name, "AutocastCUDA"):
                meta = lambda t: (  # noqa: E731
                    torch.empty_strided(t.shape, t.stride(), dtype=t.dtype, device="meta")
                    if isinstance(t, torch.Tensor) else t
                )
                try:
                    func.redispatch(DispatchKeySet(DispatchKey.AutocastCUDA), *tree_map(meta, args),
                                    **tree_map(meta, kwargs))
                except Exception as e:  # a refusal names autocast; anything else (no meta kernel) is no refusal
                    if "autocast" in str(e):
                        message = str(e).splitlines()[0]
            self._probed[name] = message
        return self._probed[name]


class _Ops(TorchDispatchMode):
    def __init__(self, rec: OpRecorder) -> None:
        super().__init__()
        self.rec = rec

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        out = func(*args, **kwargs)
        self.rec._record(func, args, kwargs, out)
        return out


class _Calls(TorchFunctionMode):
    def __init__(self, rec: OpRecorder) -> None:
        super().__init__()
        self.rec = rec

    def __torch_function__(self, func, types, args=(), kwargs=None):
        prev = self.rec._in_autocast
        self.rec._in_autocast = torch.is_autocast_enabled(self.rec.device_type)
        try:
            return func(*args, **(kwargs or {}))
        finally:
            self.rec._in_autocast = prev
