"""Structure-aware mutations of `.ofb` blobs and of whole shards, for the decoders' fuzz tests and benchmark.

A mutation parses the blob (magic, header JSON, parts), changes what a hostile writer would change — header
values set to boundary numbers or wrong types, index lists repeated or extended, keys dropped, groups duplicated,
kinds, codecs and dtypes swapped, shapes enlarged, parts replaced by zstd frames that declare other sizes (RLE
frames: a gigabyte in 32 KB), parts corrupted, swapped or truncated, the length fields of the container bent —
and packs it again. Everything is drawn from one `random.Random(seed)`, so a (seed, blob) pair is a fixed input.
"""

from __future__ import annotations

import copy
import json
import random
import struct

MAGIC = b"OFB2"
ZSTD_MAGIC = 0xFD2FB528
BOUNDARY = [0, 1, -1, 2, 3, 7, 8, 11, 22, 98, 255, 256, 257, 65535, 65536, 1 << 20, (1 << 28) + 1, (1 << 31) - 1,
            1 << 31, 1 << 32, 1 << 40, 1 << 63, 10**30, 0.5, -0.0, True, False, None, "", "x", "<f4", [], {}, [0],
            [-1], [1 << 31]]
DTYPES = ["<f4", "<i4", "<u4", "|u1", "<f8", "|b1", "<U1", "|V4", ">f4", "|O", "(2,)<f4", "<c8", "<M8[s]", "f4", 5,
          None, [["a", "<f4"]], {"names": ["a"], "formats": ["<f4"]}]
MAX_LIST = 200_000  # a mutated list holds at most this many items
KINDS = ["raster", "voxel_planes", "voxel_table", "raw", "nope", 3, None]
CODECS = ["zeros", "bits", "palette", "sparse", "ids", "idmap", "ratio", "nope", None, 1]


def rle_frame(size: int, byte: int = 0) -> bytes:
    """A valid zstd frame that declares and inflates to `size` bytes of `byte`: 4 bytes per 128 KiB."""
    out = [struct.pack("<IB", ZSTD_MAGIC, 0xE0), struct.pack("<Q", size)]
    left, block = size, 1 << 17
    while True:
        n = min(block, left)
        left -= n
        out.append(((1 if left == 0 else 0) | (1 << 1) | (n << 3)).to_bytes(3, "little") + bytes([byte]))
        if left == 0:
            return b"".join(out)


def declaring_frame(size: int) -> bytes:
    """A zstd frame header that declares `size` bytes, followed by junk (not a valid frame)."""
    return struct.pack("<IB", ZSTD_MAGIC, 0xE0) + struct.pack("<Q", size) + b"\x01\x00\x00junk"


def split(blob: bytes) -> tuple[dict, list[bytes]] | None:
    """(header, parts) of a well-formed blob, or None."""
    if blob[:4] != MAGIC or len(blob) < 8:
        return None
    (hlen,) = struct.unpack_from("<I", blob, 4)
    try:
        header = json.loads(blob[8 : 8 + hlen])
    except ValueError:
        return None
    sizes = header.get("parts") if isinstance(header, dict) else None
    if not isinstance(sizes, list) or not all(isinstance(n, int) and n >= 0 for n in sizes):
        return None
    parts, pos = [], 8 + hlen
    for n in sizes:
        parts.append(blob[pos : pos + n])
        pos += n
    return header, parts


def pack(header: dict, parts: list[bytes], sizes: list | None = None) -> bytes:
    """A blob of `header` and `parts`; `sizes` (default: the parts' lengths) is what the header claims."""
    head = json.dumps({**header, "parts": [len(p) for p in parts] if sizes is None else sizes},
                      separators=(",", ":")).encode()
    return b"".join([MAGIC, struct.pack("<I", len(head)), head, *parts])


def _nodes(obj, path=()):
    """(path, value) of every node of a JSON value below its root."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield (*path, k), v
            yield from _nodes(v, (*path, k))
    elif isinstance(obj, list) and len(obj) <= 64:  # (long lists: the list itself is a node, not each item)
        for i, v in enumerate(obj):
            yield (*path, i), v
            yield from _nodes(v, (*path, i))


def _set(obj, path, value) -> None:
    for k in path[:-1]:
        obj = obj[k]
    obj[path[-1]] = value


def _delete(obj, path) -> None:
    for k in path[:-1]:
        obj = obj[k]
    del obj[path[-1]]


class Mutator:
    """Mutations of blobs, deterministic in `seed`."""

    def __init__(self, seed: int):
        self.rng = random.Random(seed)

    # -- header mutations ---------------------------------------------------------------------------------------

    def _leaf(self, header: dict) -> str:
        nodes = [(p, v) for p, v in _nodes(header) if p[0] != "parts"]
        if not nodes:
            return "no-op"
        path, value = self.rng.choice(nodes)
        r = self.rng
        choices = list(BOUNDARY)
        if isinstance(value, int) and not isinstance(value, bool):
            choices += [value + 1, value - 1, value * 2, value * 1000, -value, value + (1 << 20)]
        if path[-1] == "dtype" or (len(path) >= 2 and path[-2] in ("coords", "feats") and path[-1] == 0):
            choices = DTYPES
        elif path[-1] == "kind":
            choices = KINDS
        elif path[-1] == "codec":
            choices = CODECS
        new = r.choice(choices)
        _set(header, path, copy.deepcopy(new))
        return f"set {'/'.join(map(str, path))}={str(new)[:30]}"

    def _list(self, header: dict) -> str:
        lists = [(p, v) for p, v in _nodes(header) if isinstance(v, list) and p[0] != "parts"]
        if not lists:
            return "no-op"
        path, value = self.rng.choice(lists)
        r = self.rng
        how = r.choice(["repeat", "repeat_item", "extend", "reverse", "truncate", "shuffle", "dup_first"])
        n = r.choice([2, 3, 10, 100, 1000, 20000])
        n = max(1, min(n, MAX_LIST // max(1, len(value))))  # (mutants stay under the 1 MiB header limit, mostly)
        if how == "repeat":
            new = value * n
        elif how == "repeat_item":
            new = [value[0] if value else 0] * n
        elif how == "extend":
            new = value + [r.choice([0, 1, 2, 97, 98, 1 << 16, -1]) for _ in range(r.choice([1, 2, 50]))]
        elif how == "reverse":
            new = value[::-1]
        elif how == "truncate":
            new = value[: r.randrange(len(value) + 1)]
        elif how == "shuffle":
            new = list(value)
            r.shuffle(new)
        else:
            new = ([value[0]] + value) if value else [0]
        _set(header, path, new)
        return f"{how} {'/'.join(map(str, path))} x{n}"

    def _drop(self, header: dict) -> str:
        nodes = [p for p, _ in _nodes(header) if isinstance(p[-1], str)]
        if not nodes:
            return "no-op"
        path = self.rng.choice(nodes)
        _delete(header, path)
        return f"drop {'/'.join(map(str, path))}"

    def _groups(self, header: dict) -> str:
        groups = header.get("groups")
        if not isinstance(groups, list) or not groups:
            return self._leaf(header)
        r = self.rng
        how = r.choice(["dup", "dup_many", "swap_field", "merge_rows", "all_rows"])
        g = r.randrange(len(groups))
        if how == "dup":
            groups.append(copy.deepcopy(groups[g]))
        elif how == "dup_many":
            groups.extend(copy.deepcopy(groups[g]) for _ in range(r.choice([10, 200])))
        elif how == "swap_field" and len(groups) > 1:
            h = r.randrange(len(groups))
            keys = [k for k in groups[g] if k in groups[h]]
            k = r.choice(keys)
            groups[g][k] = copy.deepcopy(groups[h][k])
        elif how == "merge_rows" and isinstance(groups[g], dict):
            groups[g]["rows"] = sum((x.get("rows", []) for x in groups if isinstance(x, dict)), [])
        elif isinstance(groups[g], dict):
            shape = header.get("shape")
            shape = shape if isinstance(shape, list) and shape else [8]
            c = shape[0] if header.get("channel_axis") == 0 else shape[-1]
            groups[g]["rows"] = list(range(c if isinstance(c, int) and 0 <= c < 4096 else 8))
        return f"groups {how} {g}"

    def _shape(self, header: dict) -> str:
        r = self.rng
        if "shape" in header and isinstance(header["shape"], list):
            shape = header["shape"]
            how = r.choice(["grow", "shrink", "axis", "huge", "ndim", "channels"])
            if how == "grow" and shape:
                i = r.randrange(len(shape))
                shape[i] = shape[i] * r.choice([2, 3, 4, 64]) if isinstance(shape[i], int) else 2
            elif how == "shrink" and shape:
                i = r.randrange(len(shape))
                shape[i] = r.choice([0, 1]) if isinstance(shape[i], int) else 0
            elif how == "axis":
                header["channel_axis"] = r.choice([0, -1, None, 1, 2, "0", 0.0, True])
            elif how == "huge":
                header["shape"] = r.choice([[1 << 27, 2], [2, 1 << 14, 1 << 14], [1 << 20, 1], [98, 768, 768],
                                            [16, 256, 256, 2], [1 << 30]])
            elif how == "ndim":
                header["shape"] = shape + [1] * r.choice([1, 10, 70])
            else:
                header["shape"] = [r.choice([1 << 16, 1 << 20, 99, 97])] + shape[1:]
            return f"shape {how}"
        if "t" in header:
            k = r.choice(["t", "h", "w"])
            header[k] = r.choice([1, 2, 12, 1 << 14, 1 << 16, (1 << 16) + 1, 0, -1, 768, 2 * header[k]])
            return f"voxel {k}={header[k]}"
        return self._leaf(header)

    # -- part mutations -----------------------------------------------------------------------------------------

    def _part(self, header: dict, parts: list[bytes]) -> str:
        if not parts:
            parts.append(rle_frame(1 << 20))
            return "add part"
        r = self.rng
        i = r.randrange(len(parts))
        how = r.choice(["bomb", "bomb_huge", "declare", "flip", "truncate", "swap", "empty", "ones", "append"])
        if how == "bomb":
            parts[i] = rle_frame(max(1, len(parts[i])) * r.choice([2, 10, 1000]), r.choice([0, 255]))
        elif how == "bomb_huge":
            parts[i] = rle_frame(r.choice([1 << 28, 1 << 30]), r.choice([0, 255]))
        elif how == "declare":
            parts[i] = declaring_frame(r.choice([0, 1, 1 << 20, 1 << 40, (1 << 64) - 1]))
        elif how == "flip" and parts[i]:
            b = bytearray(parts[i])
            for _ in range(r.choice([1, 3, 20])):
                b[r.randrange(len(b))] ^= 1 << r.randrange(8)
            parts[i] = bytes(b)
        elif how == "truncate":
            parts[i] = parts[i][: r.randrange(len(parts[i]) + 1)]
        elif how == "swap" and len(parts) > 1:
            j = r.randrange(len(parts))
            parts[i], parts[j] = parts[j], parts[i]
        elif how == "empty":
            parts[i] = b""
        elif how == "ones":  # a frame of the part's own declared size, all bits set (every pixel, every id 255)
            from occflow_data.format.blob import frame_content_size

            try:
                parts[i] = rle_frame(frame_content_size(parts[i]), 255)
            except ValueError:
                parts[i] = rle_frame(64, 255)
        else:
            parts.append(parts[i])
        return f"part {how} {i}"

    # -- the container ------------------------------------------------------------------------------------------

    def _container(self, blob: bytes) -> tuple[bytes, str]:
        r = self.rng
        how = r.choice(["hlen", "magic", "trailing", "cut", "nested", "notjson", "bigint"])
        if how == "hlen":
            return blob[:4] + struct.pack("<I", r.choice([0, 1, len(blob), 1 << 20, (1 << 32) - 1])) + blob[8:], how
        if how == "magic":
            return b"OFB1" + blob[4:], how
        if how == "trailing":
            return blob + b"\x00" * r.choice([1, 7, 100]), how
        if how == "cut":
            return blob[: r.randrange(len(blob))], how
        if how == "nested":
            head = ("[" * 100000 + "]" * 100000).encode()
            return MAGIC + struct.pack("<I", len(head)) + head, how
        if how == "bigint":
            head = b'{"kind":"raw","parts":[],"shape":[' + b"9" * 5000 + b'],"dtype":"<f4"}'
            return MAGIC + struct.pack("<I", len(head)) + head, how
        head = b"{not json"
        return MAGIC + struct.pack("<I", len(head)) + head, how

    def mutate(self, blob: bytes) -> tuple[bytes, str]:
        """One mutant of `blob` and what was done to it."""
        r = self.rng
        got = split(blob)
        if got is None or r.random() < 0.08:
            return self._container(blob)
        header, parts = copy.deepcopy(got[0]), list(got[1])
        header.pop("parts", None)
        done = []
        for _ in range(r.choice([1, 1, 1, 2, 3])):
            op = r.choice(["leaf", "leaf", "list", "list", "drop", "groups", "groups", "shape", "part", "part"])
            try:
                done.append(self._part(header, parts) if op == "part" else getattr(self, f"_{op}")(header))
            except (TypeError, KeyError, IndexError, AttributeError, ValueError):  # an earlier op reshaped the header
                done.append(f"{op}: skipped")
        sizes = None
        if r.random() < 0.05:  # sizes that do not add up
            sizes = [len(p) + r.choice([-1, 1, 1000]) for p in parts]
        return pack(header, parts, sizes), "; ".join(done)
