"""hope-train config files: the report's recipes and Table 2's rows as data, shipped in hope_model/configs/.

A config file is JSON (or TOML, by suffix) with TrainConfig's sections. Two keys are resolved here and never reach
TrainConfig: "extends" names another config (packaged name or path, relative to this file) that this one is merged
onto — dicts key by key, other values replaced — and "description" says what the file is. `hope-train --config`
takes a packaged name (`paper-hope-swin`) or a path.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

CONFIG_DIR = Path(__file__).with_name("configs")
META_KEYS = ("extends", "description")


def list_configs() -> list[str]:
    """Names of the packaged configs (file names without the suffix), sorted."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.json"))


def config_path(name_or_path: str | Path, relative_to: Path | None = None) -> Path:
    """The file of a packaged config name, or an existing path (tried relative to `relative_to` first).

    Raises:
        ValueError: a path that exists but is not a regular file (a FIFO would block the read), or neither a file
            nor a packaged name; the message lists the names.
    """
    p = Path(name_or_path)
    candidates = ([relative_to / p] if relative_to is not None and not p.is_absolute() else []) + [p]
    for c in candidates:
        if c.is_file():
            return c
        if c.exists():
            raise ValueError(f"config {str(c)!r}: not a regular file")
    packaged = CONFIG_DIR / f"{name_or_path}.json"
    if packaged.is_file():
        return packaged
    raise ValueError(
        f"config {str(name_or_path)!r} is neither a file nor a packaged config; packaged: {list_configs()}"
    )


MAX_CONFIG_BYTES = 1 << 20  # the packaged configs are ~1 KB
MAX_EXTENDS = 32


def _read(path: Path) -> dict:
    kind = "TOML" if path.suffix == ".toml" else "JSON"
    try:
        if path.stat().st_size > MAX_CONFIG_BYTES:
            raise ValueError(f"{path}: {path.stat().st_size} bytes, more than a config file holds "
                             f"({MAX_CONFIG_BYTES} at most)")
        text = path.read_text(encoding="utf-8")
        d = tomllib.loads(text) if kind == "TOML" else json.loads(text)
    except RecursionError:  # json and tomllib recurse per nesting level
        raise ValueError(f"{path}: not valid {kind}: nested too deeply") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not valid {kind}: not UTF-8 text (byte {e.start})") from None
    except (ValueError, tomllib.TOMLDecodeError) as e:
        if str(e).startswith(str(path)):
            raise
        raise ValueError(f"{path}: not valid {kind}: {e}") from e
    if not isinstance(d, dict):
        raise ValueError(f"{path}: a config file holds one object of TrainConfig sections")
    return d


def merge(base: dict, top: dict) -> dict:
    """`top` merged onto `base`: nested dicts key by key, everything else replaced (neither input is changed)."""
    out = dict(base)
    for k, v in top.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def load_config(name_or_path: str | Path, _seen: tuple[Path, ...] = ()) -> dict:
    """The config's TrainConfig dict with its "extends" chain resolved and the meta keys removed.

    Raises:
        ValueError: unknown name, unreadable file, or an "extends" cycle.
    """
    path = config_path(name_or_path, _seen[-1].parent if _seen else None).resolve()
    if path in _seen:
        raise ValueError(f"{path}: 'extends' loops back to itself ({' -> '.join(p.name for p in _seen + (path,))})")
    if len(_seen) >= MAX_EXTENDS:
        raise ValueError(f"{path}: 'extends' chain longer than {MAX_EXTENDS} files")
    d = _read(path)
    parent = d.get("extends")
    if parent is not None and not isinstance(parent, str):
        raise ValueError(f"{path}: 'extends' is {type(parent).__name__}, not the name or path of a config")
    body = {k: v for k, v in d.items() if k not in META_KEYS}
    if parent is None:
        return body
    return merge(load_config(parent, _seen + (path,)), body)


def describe(name_or_path: str | Path) -> str:
    """The config file's own "description" ('' if none)."""
    return str(_read(config_path(name_or_path)).get("description", ""))
