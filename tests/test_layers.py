"""The intended layering, as data, checked over the real import graph (every import statement, parsed with ast,
including the ones inside functions): no import from a lower layer to a higher one, no import circle between
modules, torch in occflow_data only in its torch adapters, hope_model never reading WOMD files.

A unit is a package or top-level module of occflow_data (occflow_data.dataset, occflow_data.errors, ...),
hope_model, or scripts (the demo, maintenance scripts). A unit may import its own modules and units of lower
layers only; units of one layer are independent of each other.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("occflow_data", "hope_model", "scripts")

# Lowest first. The data flows up: WOMD files -> readers -> Scenario -> raster -> dataset -> torch -> the model; the
# format of a stored sample and the shard containers of encoded samples sit below them all, so a plain zarr or
# webdataset reader loads only the format, and a container never sees a raster type.
LAYERS: tuple[tuple[str, ...], ...] = (
    # mechanisms with no knowledge of the data
    ("occflow_data._version", "occflow_data.errors", "occflow_data.atomic", "occflow_data.dataclass_dicts",
     "occflow_data.memory", "occflow_data.parallel"),
    ("occflow_data.urls",),  # local paths and URLs (fsspec) behind one set of file operations, retried
    ("occflow_data.schema",),  # grid presets, channel tables, the sample schema, WOMD type ids
    ("occflow_data.format",),  # the .ofb format: blobs, codecs, members, the zarr codec, the webdataset handler
    ("occflow_data.storage",),  # shard containers (zarr groups, tars) of encoded samples and the readers of shards
    ("occflow_data.scenario",),  # the canonical scene
    # WOMD records -> scenes; scenes -> samples (pure functions) and their compact encoders (on the format)
    ("occflow_data.readers", "occflow_data.raster"),
    ("occflow_data.synth",),  # synthetic scenes written as WOMD records
    # the dataset directory above the shards: names, metadata, manifest, checksums, Dataset, writer, validate, inspect
    ("occflow_data.dataset",),
    ("occflow_data.metrics", "occflow_data.torch_adapters", "occflow_data.jobs"),  # users of the stored samples
    ("occflow_data.viz",),  # pictures of samples and predictions
    ("occflow_data.cli",),  # occflow-data: thin commands over everything below
    ("occflow_data",),  # the package's own façade (occflow_data/__init__.py)
    ("hope_model",),
    ("scripts",),  # the demo and maintenance scripts: run the command-line tools
)
# hope_model's rooms, lowest first, as LAYERS: a room imports its own modules and rooms below it only. What both
# hope-train and hope-predict need sits below them (the device option, DataLoader workers, checkpoints, the model's
# inputs in model/), so inference never imports training; training validates as hope-predict predicts (its
# test-time augmentation).
HOPE_ROOMS: tuple[tuple[str, ...], ...] = (
    ("hope_model.runtime", "hope_model.checkpoint", "hope_model.config_files"),
    ("hope_model.model",),  # the network, its registry and config, what it reads of a sample
    ("hope_model.inference",),  # hope-predict: checkpoints and ensembles on a dataset, test-time augmentation
    ("hope_model.training",),  # hope-train
    ("hope_model.cli",),
    ("hope_model",),  # the package's façade
)
TORCH_MODULES = ("torch", "torchvision", "timm")
TORCH_ALLOWED = ("occflow_data.torch_adapters",)  # within occflow_data; hope_model and scripts sit above it


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Every module `path` imports, resolved to absolute names (`from pkg import mod` counts as pkg.mod)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            subs = {f"{target}.{a.name}" for a in node.names} & known
            out.update(subs or {target})
    return out


def _unit(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "occflow_data" and len(parts) > 1 else parts[0]


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    """module -> the project modules it imports."""
    mods = _modules()
    known = set(mods)
    out = {}
    for name, path in mods.items():
        targets = set()
        for t in _imports(name, path, known):
            while t and t not in known:  # `import a.b.c` of a package path: its deepest project module
                t = t.rpartition(".")[0]
            if t and t != name:
                targets.add(t)
        out[name] = targets
    return out


def _layer_of() -> dict[str, int]:
    return {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def test_every_unit_has_a_layer(graph):
    layer = _layer_of()
    missing = sorted({_unit(m) for m in graph} - set(layer))
    assert not missing, f"units without a layer in LAYERS: {missing}"


def test_no_import_goes_up_or_sideways(graph):
    layer = _layer_of()
    bad = []
    for mod, targets in graph.items():
        for t in targets:
            a, b = _unit(mod), _unit(t)
            if a != b and layer[b] >= layer[a]:
                bad.append(f"{mod} imports {t} ({a} is layer {layer[a]}, {b} layer {layer[b]})")
    assert not bad, "imports against the layering:\n" + "\n".join(sorted(bad))


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, it = work[-1]
            nxt = next(it, None)
            if nxt is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == node:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
                continue
            if nxt not in index:
                index[nxt] = low[nxt] = counter
                counter += 1
                stack.append(nxt)
                on_stack.add(nxt)
                work.append((nxt, iter(sorted(graph.get(nxt, ())))))
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
    return out


def test_no_import_circle_between_modules(graph):
    # A package's __init__ re-exporting its modules is not a circle in the ideas, so edges into an __init__ from
    # inside its own package are left out (a module importing its package's façade would otherwise close one).
    inner = {m: {t for t in ts if not m.startswith(t + ".")} for m, ts in graph.items()}
    assert _cycles(inner) == []


def test_cycle_finder_finds_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_occflow_data_imports_torch_only_in_its_torch_adapters():
    mods = _modules()
    known = set(mods)
    bad = [f"{name} imports {t}" for name, path in mods.items() for t in _imports(name, path, known)
           if t.split(".")[0] in TORCH_MODULES and name.startswith("occflow_data")
           and not name.startswith(TORCH_ALLOWED)]
    assert not bad, bad


def test_the_model_never_reads_womd_files(graph):
    bad = [f"{m} imports {t}" for m, ts in graph.items() if m.startswith("hope_model")
           for t in ts if _unit(t) == "occflow_data.readers"]
    assert not bad, bad


def _hope_room(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if len(parts) > 1 else parts[0]


def test_hope_model_rooms_import_only_rooms_below_them(graph):
    room = {unit: i for i, layer in enumerate(HOPE_ROOMS) for unit in layer}
    mods = [m for m in graph if m.startswith("hope_model")]
    assert sorted({_hope_room(m) for m in mods} - set(room)) == [], "hope_model modules without a room in HOPE_ROOMS"
    bad = [f"{m} imports {t}" for m in mods for t in graph[m] if t.startswith("hope_model")
           and _hope_room(t) != _hope_room(m) and room[_hope_room(t)] >= room[_hope_room(m)]]
    assert not bad, "imports against hope_model's rooms:\n" + "\n".join(sorted(bad))


def test_inference_never_imports_training(graph):
    bad = [f"{m} imports {t}" for m, ts in graph.items() if m.startswith("hope_model.inference")
           for t in ts if t.startswith("hope_model.training")]
    assert not bad, bad


def test_the_format_imports_only_schema_and_mechanisms(graph):
    """The .ofb format sits just above the schema: the zarr codec and the webdataset handler need nothing else."""
    allowed = ("occflow_data.format", "occflow_data.schema", "occflow_data.errors", "occflow_data.memory")
    bad = [f"{m} imports {t}" for m, ts in graph.items() if m.startswith("occflow_data.format")
           for t in ts if not t.startswith(allowed)]
    assert not bad, bad


def test_shard_containers_import_only_the_format_and_mechanisms(graph):
    """The containers take encoded samples: no raster type, no scene, no dataset directory (it sits above them)."""
    allowed = ("occflow_data.storage", "occflow_data.format", "occflow_data.schema", "occflow_data.errors",
               "occflow_data.atomic", "occflow_data.memory")
    bad = [f"{m} imports {t}" for m, ts in graph.items() if m.startswith("occflow_data.storage")
           for t in ts if not t.startswith(allowed)]
    assert not bad, bad


def test_zarr_codec_entry_point_loads_neither_the_rasterizer_nor_opencv_nor_pyarrow():
    """What zarr imports to read an occflow array (the `zarr.codecs` entry point), in a fresh interpreter."""
    import json
    import subprocess
    import sys

    code = ("import json, sys; from importlib.metadata import entry_points; "
            "(ep,) = [e for e in entry_points(group='zarr.codecs') if e.name == 'occflow']; cls = ep.load(); "
            "print(json.dumps([ep.value, cls.__module__, sorted(m for m in sys.modules if m in "
            "('cv2', 'pyarrow', 'torch') or m.startswith(('occflow_data.raster', 'occflow_data.storage', "
            "'occflow_data.readers', 'occflow_data.dataset')))]))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd="/")
    assert proc.returncode == 0, proc.stderr
    value, module, loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    assert value == "occflow_data.format.zarr_codec:OccflowCodec" and module == "occflow_data.format.zarr_codec"
    assert loaded == [], loaded
