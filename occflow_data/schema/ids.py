"""Scenario ids as names: the one rule for every place an id becomes a file name, a shard key or a log line.

A scenario id comes from the data, so it may hold anything (`../../x`, an absolute path, control characters).
WOMD's ids are 16 hex digits and pass through unchanged; any other id is made safe the same way everywhere.
"""

from __future__ import annotations

import hashlib
import re
import unicodedata
from collections.abc import Iterable

MAX_ID_CHARS = 256
SAFE_ID = re.compile(r"[A-Za-z0-9_-]{1,100}")
_UNSAFE_RUN = re.compile(r"[^A-Za-z0-9_-]+")
_MARK = "+"  # never in a SAFE_ID, so a made-safe name cannot equal an id that was safe already


def check_scenario_id(scenario_id: object) -> str | None:
    """Why `scenario_id` is not acceptable as an id (None when it is): not a str, empty, too long, control chars."""
    if not isinstance(scenario_id, str):
        return f"scenario id must be a string, got {type(scenario_id).__name__}"
    if not scenario_id:
        return "scenario id is empty"
    if len(scenario_id) > MAX_ID_CHARS:
        return f"scenario id has {len(scenario_id)} characters (at most {MAX_ID_CHARS})"
    bad = next((c for c in scenario_id if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Co", "Cn")), None)
    if bad is not None:
        return f"scenario id {scenario_id!r} holds the control or unassigned character {bad!r}"
    return None


def id_filename(scenario_id: str) -> str:
    """A file-name, tar-key and URL-safe name for `scenario_id`, distinct for distinct ids.

    Ids of 1-100 characters from [A-Za-z0-9_-] are returned unchanged; any other id becomes its safe characters
    (runs of others replaced by "_", at most 48 kept) + "+" + 16 hex digits of its SHA-256. The result never holds
    "/", "\\", "." or a NUL, so it cannot name a parent directory or split a webdataset key.
    """
    if SAFE_ID.fullmatch(scenario_id):
        return scenario_id
    stem = _UNSAFE_RUN.sub("_", scenario_id).strip("_")[:48] or "id"
    digest = hashlib.sha256(scenario_id.encode("utf-8", "surrogatepass")).hexdigest()[:16]
    return f"{stem}{_MARK}{digest}"


def id_for_log(scenario_id: object) -> str:
    """`scenario_id` as one printable line (repr for anything that is not a safe id)."""
    if isinstance(scenario_id, str) and SAFE_ID.fullmatch(scenario_id):
        return scenario_id
    text = repr(scenario_id)
    return text if len(text) <= 120 else text[:117] + "..."


def first_repeat(ids: Iterable[str]) -> tuple[str, int, int] | None:
    """(id, its first position, the position it comes again) for the first id given twice, or None if all differ.

    A dataset holds each scenario once (rasterize keeps the first occurrence): tools that read one check this first.
    """
    first: dict[str, int] = {}
    for i, sid in enumerate(ids):
        if first.setdefault(sid, i) != i:
            return sid, first[sid], i
    return None
