"""checksums.json: size and CRC-32C of every file of a dataset directory outside its shards (whose files the
manifest covers), and of that list itself (what validate compares)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ..atomic import write_text_atomic
from ..storage.crc32c import crc32c, file_crc32c
from .names import CHECKSUMS_NAME, SHARDS_DIR


def directory_files(root: Path) -> list[str]:
    """Every file of a dataset directory that checksums.json covers: all but itself, hidden (temporary, lock)
    files and shards/ (each shard's files are in the manifest's shard_files), relative, '/', sorted."""
    root = Path(root)
    out = []
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if (
            rel == CHECKSUMS_NAME
            or rel.split("/", 1)[0] == SHARDS_DIR
            or any(s.startswith(".") for s in rel.split("/"))
        ):
            continue
        if p.is_file() or p.is_symlink():
            out.append(rel)
    return out


def _files_doc(files: list) -> bytes:
    import json

    return json.dumps(files, separators=(",", ":")).encode()


def write_dataset_checksums(root: Path, pending: Mapping[str, bytes] | None = None) -> Path:
    """Write root/checksums.json: [path, size, CRC-32C] of every file directory_files lists, and the CRC-32C of
    that list itself (so a flipped byte in any of them, or in checksums.json, is found by validate).

    `pending`: files (relative path -> bytes) written after checksums.json, listed with those bytes (the rasterize
    merge writes metadata.json last, so a dataset with metadata.json is complete)."""
    import json

    root = Path(root)
    pending = dict(pending or {})
    rels = sorted(set(directory_files(root)) | set(pending), key=lambda rel: Path(rel).parts)  # directory_files' order
    files = [[rel, len(pending[rel]), crc32c(pending[rel])] if rel in pending else [rel, *file_crc32c(root / rel)]
             for rel in rels]
    doc = {"files": files, "crc32c": crc32c(_files_doc(files))}
    text = json.dumps(doc, indent=1)
    path = root / CHECKSUMS_NAME
    if path.is_file() and path.read_text() == text:
        return path  # unchanged: not rewritten
    return write_text_atomic(path, text)


def check_dataset_checksums(root: Path) -> list[str]:
    """Faults of the files checksums.json covers (missing, unlisted, changed), or of checksums.json itself."""
    import json

    root = Path(root)
    try:
        doc = json.loads((root / CHECKSUMS_NAME).read_text())
        files = doc["files"]
        if crc32c(_files_doc(files)) != doc["crc32c"]:
            return [f"{CHECKSUMS_NAME} fails its own CRC-32C (changed)"]
        want = {f[0]: (int(f[1]), int(f[2])) for f in files}
    except FileNotFoundError:
        return [f"dataset has no {CHECKSUMS_NAME}"]
    except (OSError, ValueError, KeyError, TypeError, IndexError) as e:
        return [f"{CHECKSUMS_NAME} is unreadable: {e}"]
    faults = []
    got = set(directory_files(root))
    for rel in sorted(set(want) | got):
        if rel not in got:
            faults.append(f"file {rel} is missing")
        elif rel not in want:
            faults.append(f"file {rel} is not recorded in {CHECKSUMS_NAME}")
        elif (root / rel).is_symlink():
            faults.append(f"file {rel} is a symlink")
        else:
            size, crc = file_crc32c(root / rel)
            if size != want[rel][0]:
                faults.append(f"file {rel} has {size} bytes, {CHECKSUMS_NAME} says {want[rel][0]}")
            elif crc != want[rel][1]:
                faults.append(f"file {rel} fails its CRC-32C (content changed)")
    return faults
